# vbdrake drive humanoid: the MultibodyPlant humanoid, held by the whole-body controller, walks
# where Meshcat's sliders point it (vbdrake/drive.py). The sliders set the reference velocity
# within the walking envelope; all at zero (the Stop button, the space bar) the robot stops in
# double support.
description: "the humanoid walks where you point it: Meshcat sliders set the reference velocity (vbdrake drive humanoid)"
duration: 120.0
walking:
  # Track the velocity the footsteps carry over a stride, and weigh the instantaneous CoM
  # velocity less (as the decoupled servo's generator does): eq. 3.14 alone penalizes the sway
  # and cannot walk sideways (a 0.1 m/s vy command walked at about 0 m/s; with these, 0.106).
  # The price on this robot: walking straight ahead at 0.2 m/s it drifts to the right at
  # about 0.014 m/s (0.0001 m/s with the default weights).
  footstep_velocity_weight: 10.0
  velocity_weight: 0.1
robot: !Humanoid {}
tasks:
  - !Drive {}
