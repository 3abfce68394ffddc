# Thesis ch. 6.1: the whole-body inverse-dynamics controller holding the humanoid; a push at 2 s.
description: "humanoid stands 5 s in double support; a 0.1 s push on the pelvis at 2 s"
duration: 5.0
control_period: 0.005
robot: !Humanoid {}
tasks:
  - !Velocity {reference_velocity: [0.0, 0.0, 0.0]}
pushes:
  - {t: 2.0, duration: 0.1, force: [40.0, 0.0]}
