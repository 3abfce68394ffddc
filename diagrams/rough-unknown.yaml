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
reconstruction:
  scene: floor-objects
  objects:
    - position: [1.25, 0.0]
      z: 0.0
      size: [0.50, 1.2, 0.05]
      yaw_deg: 0.0
      texture: book_a
