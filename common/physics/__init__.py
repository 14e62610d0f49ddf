"""The robots' physics, for every station that drives or models an arm: the MuJoCo plant a station steps
(mujoco_plant.py) and the Pinocchio model a controller computes on (pinocchio_model.py). Import from the modules."""
