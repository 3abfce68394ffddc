# Thesis ch. 4.5: a strong push on the CoM mid-way; the coupled scheme recovers and converges.
description: "vs-coupled with a lateral push on the CoM (N for 0.1 s) at t = 8.1 s"
duration: 35.0
robot: !Reduced {}
scene:
  posters:
    - {center: [4.0, 0.5, 0.3], yaw: 3.141592653589793, size: 0.3}
perception:
  - !MarkerFeatures {}
tasks:
  - !Servo {scheme: coupled, goal: [2.0, 1.0, 0.0]}
pushes:
  - {t: 8.1, duration: 0.1, force: [0.0, -80.0]}
