"""What a running node is made of besides its core: the loop's timing, its end, and what it writes.

* ``scheduler``: the fixed-rate scheduler of the real-time nodes;
* ``realtime``: real-time scheduling of the node processes, where the OS allows it;
* ``shutdown``: clean shutdown on SIGINT and SIGTERM;
* ``histogram``: a fixed-size histogram of non-negative integers;
* ``records``: what a node did in one control cycle, as typed records (the run log's schema);
* ``runlog``: the run log, one ``.npy`` file per field, written in bounded memory;
* ``recorder``: the one recorder, writing the cycles' records into the run log;
* ``status``: a node's ``status.json``, a few live numbers once a second;
* ``summary``: run summaries computed from a run log;
* ``node_report``: the figures the robot's and the cloud's summaries share.
"""
