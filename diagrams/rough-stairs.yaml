# The humanoid walks up three steps of 8 cm rise, from its stereo reconstruction.
description: "walk 0.2 m/s up three 8 cm steps of 0.35 m run onto a landing (stereo -> TSDF -> footholds -> MPC -> WBC)"
kind: rough
duration: 18.0
control_period: 0.005
commands:
  - t: 0.0
    v: [0.2, 0.0, 0.0]
  - t: 15.0
    v: [0.0, 0.0, 0.0]
reconstruction:
  scene: stairs
  camera_period: 0.2
  stairs:
    count: 3
    rise: 0.08
    run: 0.35
    start: 1.2
    width: 1.4
    top_run: 1.6
