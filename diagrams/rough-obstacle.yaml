# The humanoid walks over a 5 cm board lying across its path, from its stereo reconstruction.
description: "walk 0.2 m/s over a 5 cm high, 0.50 m deep board across the path (stereo -> TSDF -> footholds -> MPC -> WBC)"
kind: rough
duration: 16.0
control_period: 0.005
commands:
  - t: 0.0
    v: [0.2, 0.0, 0.0]
  - t: 13.0
    v: [0.0, 0.0, 0.0]
reconstruction:
  scene: floor-objects
  camera_period: 0.2
  objects:
    - position: [1.25, 0.0]
      z: 0.0
      size: [0.50, 1.2, 0.05]
      yaw_deg: 0.0
      texture: book_a
