"""The robot edge: MuJoCo plant with local gravity compensation, the robot core and (later) its UDP runner."""
