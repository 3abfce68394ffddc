# Herdt 2010b: velocity tracking with a yaw rate; the orientation QP turns trunk and feet.
description: "0.2 m/s forward with a 0.2 rad/s yaw rate for 10 s, then stop"
duration: 12.0
robot: !Reduced {}
tasks:
  - !Velocity {reference_velocity: [0.2, 0.0, 0.2], stop_time: 10.0}
