# Thesis §5.4, Fig. 5.3: the pattern generator follows the planner's vector field (Salaris et
# al. 2010 synthesis, eq. 5.1) from (0.5, 2.5) to the goal (-3, 0), keeping the landmark at
# (0, 0) within phi_max of the camera axis; no localization noise.
description: "vector field to the goal (-3, 0) keeping the landmark (0, 0) in view, no noise"
duration: 50.0
initial_com: [0.5, 2.5]
initial_yaw: -1.77  # facing the landmark
robot: !Reduced {}
tasks:
  - !Planner {landmark: [0.0, 0.0], goal: [-3.0, 0.0], phi_max: 0.5}
