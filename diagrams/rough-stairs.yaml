# The humanoid walks up three steps of 8 cm rise, from its stereo reconstruction.
description: "walk 0.2 m/s up three 8 cm steps of 0.35 m run onto a landing (stereo -> TSDF -> footholds -> MPC -> WBC)"
duration: 18.0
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
  terrain: stairs
  stairs:
    count: 3
    rise: 0.08
    run: 0.35
    start: 1.2
    width: 1.4
    top_run: 1.6
perception:
  - !StereoTsdf
    heightmap_cell: 0.01  # m (voxels are 8 mm)
    camera_period: 0.2
tasks:
  - !Velocity {commands: [{t: 0.0, v: [0.2, 0.0, 0.0]}, {t: 15.0, v: [0.0, 0.0, 0.0]}]}
constraints:
  - !Footholds
    edge_margin: 0.015  # m, the sole's clearance from an edge
    sample_spacing: 0.01  # m, the map's cell
