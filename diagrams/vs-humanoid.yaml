# Thesis ch. 4 on the walking humanoid: coupled visual servoing with the MultibodyPlant humanoid,
# the whole-body controller and an RgbdSensor on its head (left camera frame). Start (0, 0); the
# desired features are those the head camera sees with the humanoid standing at the goal.
# Slower than the reduced robot (the humanoid walks at 0.2 m/s in humanoid-walk).
description: "coupled visual servoing on the walking humanoid (head camera, whole-body control)"
duration: 24.0
control_period: 0.005
robot: !Humanoid {}
scene:
  posters:
    # The poster stands on the floor (centre 0.15 m up, its side 0.3 m). At 0.3 m its marker's
    # top edge was 22 px under the top of the image at the start (the image constraints' 20 px
    # margin nearly used up), and the head, pitching up by about 8 deg in the first steps
    # beyond the trunk-fixed model camera that those constraints see (the FeatureStabilizer),
    # took it out of the image from 1.65 to 1.75 s.
    - {center: [3.2, 0.2, 0.15], yaw: 3.141592653589793, size: 0.3}
perception:
  - !MarkerFeatures {}
tasks:
  - !Servo
    scheme: coupled
    goal: [1.2, 0.4, 0.0]
    vx_max: 0.2
    vy_max: 0.45  # the humanoid's measured sway velocity peaks at 0.36 m/s
    # The velocity-to-zero term while servoing (damping_weight). At the reduced
    # robot's 0.04 the humanoid, whose ZMP bounds are active at most samples, walked in place
    # from 10 s on with its CoM sway centred 8 cm right of the goal: the QP's predicted mean
    # feature error stayed at -0.02..-0.05 in u, the velocity term's gradient as large as the
    # visual one's (the sums of |gradient| over the lateral jerks: 0.004-0.018 against
    # 0.005-0.045); the error dipped under the threshold at the sway's left extreme, the robot
    # stopped 4 cm off, resumed, twice. With the poster as above and the 1.6 s ramp, 0.04
    # converges (13 steps) but ends 5.7 cm / 0.018 rad off: at 2.2 m from a 0.225 m marker a
    # yaw of 0.015 rad and a lateral offset of 3 cm nearly cancel in the features, so the pose
    # they stop at spreads by centimetres with the weights (below: 0.7 to 4.8 cm, all with the
    # feature error under 0.01). Measured (24 s, poster as above, ramp 3.2 s): 0.02 ends
    # 4.8 cm / 0.015 rad off, 0.03 ends 0.7 cm / 0.003 rad off (12 steps), 0.0 has 5 QP
    # failures and loses the marker; with the 1.6 s ramp 0.02 loses it too.
    damping_weight: 0.03
    ramp: 3.2  # s: the visual weight rises over two steps (at 1.6 s the first steps lurch)
