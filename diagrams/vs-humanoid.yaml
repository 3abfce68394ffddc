# Thesis ch. 4 on the walking humanoid: coupled visual servoing with the MultibodyPlant humanoid,
# the whole-body controller and an RgbdSensor on its head (left camera frame). Start (0, 0); the
# desired features are those the head camera sees with the humanoid standing at the goal.
# Slower than the reduced robot (the humanoid walks at 0.2 m/s in humanoid-walk).
description: "coupled visual servoing on the walking humanoid (head camera, whole-body control)"
kind: servo
duration: 24.0
control_period: 0.005
reference_velocity: [0.0, 0.0, 0.0]
servo:
  scheme: coupled
  robot: humanoid
  goal: [1.2, 0.4, 0.0]
  poster_center: [3.2, 0.2, 0.3]
  vx_max: 0.2
  vy_max: 0.45  # the humanoid's measured sway velocity peaks at 0.36 m/s
