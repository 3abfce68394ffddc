# vbdrake drive reduced: the cart-table robot walks where Meshcat's sliders point it, in real time
# (vbdrake/drive.py). The sliders set the reference velocity within the walking envelope; all at
# zero (the Stop button, the space bar) the robot stops in double support.
description: "walk where you point it: Meshcat sliders set the reference velocity (vbdrake drive reduced)"
duration: 120.0
walking:
  # Track the velocity the footsteps carry over a stride, and weigh the instantaneous CoM
  # velocity less (as the decoupled servo's generator does): eq. 3.14 alone penalizes the sway
  # and cannot walk sideways (a 0.1 m/s vy command walked at 0.012 m/s; with these, 0.092).
  footstep_velocity_weight: 10.0
  velocity_weight: 0.1
robot: !Reduced {}
tasks:
  - !Drive {}
