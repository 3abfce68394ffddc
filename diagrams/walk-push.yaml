# Thesis ch. 3 (Wieber 2006): the MPC rejects a lateral push on the CoM and walks on.
description: "0.2 m/s forward; a lateral push on the CoM (N for 0.1 s) at t = 5 s, mid single support"
duration: 12.0
robot: !Reduced {}
tasks:
  - !Velocity {reference_velocity: [0.2, 0.0, 0.0], stop_time: 10.0}
pushes:
  - {t: 5.1, duration: 0.1, force: [0.0, 100.0]}
