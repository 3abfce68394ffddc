# The pattern generator walking the MultibodyPlant humanoid: 0.2 m/s for 3 m, a turn, a stop.
description: "humanoid walks 0.2 m/s forward for 3 m (15 s), turns at 0.2 rad/s for 4 s, then stops"
duration: 22.0
control_period: 0.005
robot: !Humanoid {}
tasks:
  - !Velocity
    commands:
      - {t: 0.0, v: [0.2, 0.0, 0.0]}
      - {t: 15.0, v: [0.15, 0.0, 0.2]}
      - {t: 19.0, v: [0.0, 0.0, 0.0]}
