# Thesis ch. 5 on the walking humanoid: planner-field's vector field (Salaris et al. 2010
# synthesis, eq. 5.1) from (0.5, 2.5) to the goal (-3, 0), keeping the landmark at (0, 0) within
# phi_max of the camera axis, walked by the MultibodyPlant humanoid through the whole-body
# controller (the same generator with the vector-field piece; its CoM state estimated from
# the plant). No localization noise.
description: "the planner's vector field walked by the humanoid: goal (-3, 0), landmark (0, 0) in view"
duration: 50.0
control_period: 0.005
initial_com: [0.5, 2.5]
initial_yaw: -1.77  # facing the landmark
robot: !Humanoid {}
tasks:
  - !Planner {landmark: [0.0, 0.0], goal: [-3.0, 0.0], phi_max: 0.5}
