# Thesis ch. 6.2, Fig. 6.3: the stereo head of the walking robot reconstructs a flat floor
# with books and boxes while the robot walks 2 m forward (KinectFusion on stereo depth).
description: "Stereo TSDF reconstruction of a floor with books and boxes over a 2 m walk"
duration: 11.6
robot: !Reduced {}
scene:
  terrain: floor-objects
  objects:
    - {position: [1.55, 0.35], size: [0.24, 0.17, 0.035], yaw_deg: 25.0, texture: book_a}
    - {position: [1.8, -0.4], size: [0.3, 0.22, 0.16], yaw_deg: -20.0, texture: box_a}
    - {position: [2.35, 0.05], size: [0.26, 0.19, 0.05], yaw_deg: -40.0, texture: book_b}
    - {position: [2.7, 0.55], size: [0.22, 0.22, 0.12], yaw_deg: 10.0, texture: box_b}
    - {position: [3.1, -0.3], size: [0.28, 0.2, 0.04], yaw_deg: 60.0, texture: book_a}
    - {position: [3.45, 0.3], size: [0.25, 0.25, 0.18], yaw_deg: 35.0, texture: box_a}
    - {position: [3.85, -0.45], size: [0.3, 0.18, 0.1], yaw_deg: -5.0, texture: box_b}
    - {position: [4.1, 0.1], size: [0.24, 0.17, 0.035], yaw_deg: 80.0, texture: book_b}
perception:
  - !StereoTsdf {evaluate: true}
tasks:
  - !Velocity {reference_velocity: [0.2, 0.0, 0.0], stop_time: 10.4}
