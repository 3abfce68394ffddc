# Thesis §5.3-5.4, Fig. 5.7-5.8: planner-noise with the holonomic correction: within
# holonomic_band of the in-place rotation locus the robot faces the landmark and walks
# sideways around it instead of turning in place. The generator also tracks the velocity its
# footsteps carry (footstep_velocity_weight): eq. 5.1's instantaneous term alone penalizes the
# sway, which is along a sideways reference, and the lateral motion barely happened (median
# 0.013 m/s of a 0.06 m/s command). Seeds 1-20, 90 s: 57 in-place rotations and 17 of 20 at
# the goal with it, 83 and 11 of 20 without (planner-noise: 325, 9 of 20).
description: "planner-noise with the holonomic correction (lateral motion near the rotation locus)"
duration: 90.0
seed: 1
initial_com: [0.5, 2.5]
initial_yaw: -1.77  # facing the landmark
robot: !Reduced {}
tasks:
  - !Planner
    landmark: [0.0, 0.0]
    goal: [-3.0, 0.0]
    phi_max: 0.5
    noise_position_std: 0.2
    noise_yaw_std_deg: 10.0
    holonomic: true
    holonomic_band: 0.35
    footstep_velocity_weight: 10.0
