"""What a control law is made of: the controller plugins, the observer, references and trajectories,
and the mode protocol of tele-operation.

* ``controller``: the controller plugins' interface, capabilities and registry (entry points);
* ``mode``: the tele-operated / autonomous mode protocol of a master-slave pair, as transition tables;
* ``observer``: the torque observer's interface;
* ``reference``: task-space references x_ref(t) (a point, a circle);
* ``trajectory``: minimum-jerk (quintic) segments and the blend weight of a replay's start.
"""
