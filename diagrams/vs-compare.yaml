# Thesis ch. 4.5, Fig. 4.7-4.9: coupled against decoupled on the same set-up, 3 m straight ahead.
# The coupled scheme as eq. 4.17 writes it (jerks, ZMP centring and the visual term, no velocity
# term: straight ahead it needs none); the decoupled one with the gain that converged fastest
# (servo.decoupled_gain). Same camera, detector, threshold, speed limits and pattern generator.
#
# damping_weight 0 here, 0.04 in vs-coupled (the default): no one value serves both. The
# damping slows the approach into a first-order lag; here, coupled steps to converge with
# 0 / 0.02 / 0.04: 14 / 16 / 23 (the decoupled scheme: 21). vs-coupled, whose goal is 1 m to
# the side, needs it in its first steps: with 0.02 or 0 it falls at 4.8 s or 3 s (the visual
# term pulls the CoM sideways while the first step must sway it the other way, and the QPs
# there become infeasible); straight ahead that conflict does not arise.
#
# The decoupled scheme's generator is eq. 3.14 as the thesis has it. With the footstep velocity
# term too (servo.decoupled_footstep_velocity_weight=10, decoupled_velocity_weight=0.1, as in
# vs-decoupled) it takes 28 / 28 / 20 steps with lambda 0.75 / 1.0 / 1.5: the coupled scheme
# still converges in fewer.
description: "coupled vs decoupled visual servoing, 3 m straight ahead, run side by side"
duration: 30.0
robot: !Reduced {}
scene:
  posters:
    - {center: [5.0, 0.0, 0.3], yaw: 3.141592653589793, size: 0.3}
perception:
  - !MarkerFeatures {}
tasks:
  - !Servo {scheme: compare, goal: [3.0, 0.0, 0.0], damping_weight: 0.0}
