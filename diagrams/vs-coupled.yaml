# Thesis ch. 4.4: visual servoing inside the MPC. Start (0, 0); the desired features are those
# the head camera sees from (2, 1); the robot stops in double support once they are reached.
description: "coupled visual servoing from rendered images: walk to where the desired features were seen"
duration: 30.0
robot: !Reduced {}
scene:
  posters:
    - {center: [4.0, 0.5, 0.3], yaw: 3.141592653589793, size: 0.3}
perception:
  - !MarkerFeatures {}
tasks:
  - !Servo {scheme: coupled, goal: [2.0, 1.0, 0.0]}
