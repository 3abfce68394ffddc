# Thesis §5.1-5.2 (Hayet et al. 2012): two obstacles block the direct optimal path of
# planner-field; the global planner (roadmap outside the obstacles and the landmark's
# shadows, recursive subdivision) gives sub-goals q^s that the vector field drives to in turn.
description: "global planner with two obstacles: sub-goals driven to in turn by the vector field"
duration: 90.0
initial_com: [0.5, 2.5]
initial_yaw: -1.77  # facing the landmark
robot: !Reduced {}
scene:
  obstacles:
    - {center: [0.0, 1.65], radius: 0.2}
    - {center: [-1.8, 0.75], radius: 0.2}
tasks:
  - !Planner {landmark: [0.0, 0.0], goal: [-3.0, 0.0], phi_max: 0.5}
