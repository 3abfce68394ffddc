# rough-obstacle with the reconstruction switched off: open-loop flat-ground walking.
description: "the rough-obstacle board with perception off: the generator walks as on flat ground (what perception buys)"
kind: rough
duration: 16.0
control_period: 0.005
commands:
  - t: 0.0
    v: [0.2, 0.0, 0.0]
  - t: 13.0
    v: [0.0, 0.0, 0.0]
rough:
  perception: false
  footholds:
    edge_margin: 0.015
walking:
  # The forward reach the MPC may use (HRP-2 steps 0.3 m and more; the default 0.28 m cannot step
  # from the board's safe front to the ground beyond its occlusion shadow).
  reachability_x: [-0.28, -0.2, 0.0, 0.2, 0.32]
reconstruction:
  scene: floor-objects
  objects:
    - position: [1.25, 0.0]
      z: 0.0
      size: [0.50, 1.2, 0.05]
      yaw_deg: 0.0
      texture: book_a
