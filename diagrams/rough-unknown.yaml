# rough-obstacle with the reconstruction switched off: open-loop flat-ground walking.
description: "the rough-obstacle board with perception off: the generator walks as on flat ground (what perception buys)"
duration: 16.0
control_period: 0.005
walking:
  # The forward reach the MPC may use (HRP-2 steps 0.3 m and more; the default 0.28 m cannot step
  # from the board's safe front to the ground beyond its occlusion shadow).
  reachability_x: [-0.28, -0.2, 0.0, 0.2, 0.32]
robot: !Humanoid
  # The neck tilts the head down so that the stereo pair sees the ground from about 0.3 m
  # ahead of the feet (the cameras' own 32 deg pitch alone starts the view 1 m ahead).
  neck_tilt_deg: 25.0
scene:
  terrain: floor-objects
  objects:
    - {position: [1.25, 0.0], z: 0.0, size: [0.5, 1.2, 0.05], yaw_deg: 0.0, texture: book_a}
tasks:
  - !Velocity {commands: [{t: 0.0, v: [0.2, 0.0, 0.0]}, {t: 13.0, v: [0.0, 0.0, 0.0]}]}
