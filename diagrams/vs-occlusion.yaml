# Features lost: a panel hides the target from 6 s to 9 s; the robot slows down and stops in
# double support, and resumes servoing when the target is back in view.
description: "vs-coupled with the target hidden by a panel from 6 s to 9 s"
duration: 35.0
robot: !Reduced {}
scene:
  posters:
    - {center: [4.0, 0.5, 0.3], yaw: 3.141592653589793, size: 0.3}
  occlusions:
    - [6.0, 9.0]
perception:
  - !MarkerFeatures {}
tasks:
  - !Servo {scheme: coupled, goal: [2.0, 1.0, 0.0]}
