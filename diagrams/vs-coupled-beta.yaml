# Thesis ch. 4.5, Fig. 4.3: vs-coupled with the visual weight beta 5 times higher (thesis: 0.001
# then 0.005, relative to its jerk and ZMP weights). Here beta = 0.5 against vs-coupled's 0.1,
# the other weights unchanged.
description: "vs-coupled with the visual weight 5x higher (Fig. 4.3)"
kind: servo
duration: 30.0
reference_velocity: [0.0, 0.0, 0.0]
servo:
  scheme: coupled
  goal: [2.0, 1.0, 0.0]
  visual_weight: 0.5
