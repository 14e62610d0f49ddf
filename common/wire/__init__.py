"""What goes over the network and how it is received: packets, the frame around them, keys, the socket.

* ``codec``: the state and command packets, msgpack-encoded;
* ``envelope``: the authenticated frame around every packet (sender, session, keyed MAC);
* ``replay_window``: the sliding replay window over sequence numbers;
* ``keyfile``: pre-shared keys, stored in a file only its owner may read;
* ``receiver``: the receive path both nodes share (frame, session, replay window, drop reasons);
* ``udp_endpoint``: the non-blocking UDP socket with a fixed peer, and its kernel receive stamps;
* ``shared_config``: what the two nodes of a session must agree on, as the digest in every frame.
"""
