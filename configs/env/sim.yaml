# the MuJoCo simulator, closed loop: the scene is `scene`, actions move the robot
name: sim
