# Thesis §5.4, Fig. 5.4-5.6: planner-field with localization noise, N(0, 0.2 m) per
# coordinate and N(0, 10 deg) in yaw, white, one draw per MPC sample (seeded by `seed`);
# purely non-holonomic: near the border of the in-place rotation locus the noisy estimate
# flips the field between forward and backward, and the robot turns in place.
description: "planner-field with localization noise 0.2 m / 10 deg (seeded), non-holonomic"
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
