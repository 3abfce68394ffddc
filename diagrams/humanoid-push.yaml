# Walking humanoid pushed sideways on the pelvis mid single support; the MPC re-plans the steps.
description: "humanoid walks 0.2 m/s; a lateral push on the pelvis (N for 0.1 s) at t = 5.1 s"
duration: 12.0
control_period: 0.005
robot: !Humanoid {}
tasks:
  - !Velocity {reference_velocity: [0.2, 0.0, 0.0], stop_time: 10.5}
pushes:
  - {t: 5.1, duration: 0.1, force: [0.0, 60.0]}
