# Thesis ch. 6.2, Fig. 6.4: stairs ahead (count, rise, run and start are --set-able), with a
# few objects, reconstructed by the stereo head while the robot walks 2 m toward them.
description: "Stereo TSDF reconstruction of stairs with objects over a 2 m walk"
duration: 11.6
robot: !Reduced {}
scene:
  terrain: stairs
  objects:
    - {position: [1.7, 0.4], size: [0.24, 0.17, 0.035], yaw_deg: 25.0, texture: book_a}
    - {position: [2.1, -0.45], size: [0.3, 0.22, 0.16], yaw_deg: -20.0, texture: box_a}
    - {position: [2.9, 0.4], z: 0.1, size: [0.22, 0.2, 0.1], yaw_deg: 15.0, texture: box_b}
    - {position: [3.2, -0.35], z: 0.2, size: [0.26, 0.19, 0.05], yaw_deg: -30.0, texture: book_b}
  stairs: {count: 3, rise: 0.1, run: 0.3, start: 2.6, width: 1.4}
perception:
  - !StereoTsdf {evaluate: true}
tasks:
  - !Velocity {reference_velocity: [0.2, 0.0, 0.0], stop_time: 10.4}
