# Thesis ch. 3: Herdt's MPC tracking 0.2 m/s forward for 10 s, then stopping in double support.
description: "0.2 m/s forward for 10 s, then stop in double support (reduced cart-table robot)"
duration: 12.0
robot: !Reduced {}
tasks:
  - !Velocity {reference_velocity: [0.2, 0.0, 0.0], stop_time: 10.0}
