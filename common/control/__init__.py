"""What the cloud's control law is made of: the controller plugins, the observer, the reference.

* ``controller``: the controller plugins' interface, capabilities and registry (entry points);
* ``observer``: the torque observer's interface;
* ``reference``: task-space references x_ref(t) (a point, a circle).
"""
