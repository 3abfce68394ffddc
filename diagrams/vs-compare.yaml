# Thesis ch. 4.5, Fig. 4.7-4.9: coupled against decoupled on the same set-up, 3 m straight ahead.
# The coupled scheme as eq. 4.17 writes it (jerks, ZMP centring and the visual term, no velocity
# term: straight ahead it needs none); the decoupled one with the gain that converged fastest
# (servo.decoupled_gain). Same camera, detector, threshold, speed limits and pattern generator.
description: "coupled vs decoupled visual servoing, 3 m straight ahead, run side by side"
kind: servo
duration: 30.0
reference_velocity: [0.0, 0.0, 0.0]
servo:
  scheme: compare
  goal: [3.0, 0.0, 0.0]
  poster_center: [5.0, 0.0, 0.3]
  damping_weight: 0.0
