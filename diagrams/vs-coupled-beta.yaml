# Thesis ch. 4.5, Fig. 4.3: vs-coupled with the visual weight beta 5 times higher (thesis: 0.001
# then 0.005, relative to its jerk and ZMP weights). Here beta = 0.5 against vs-coupled's 0.1,
# the other weights unchanged.
#
# With that weight the optimum puts the ZMP on the edge of the soles at every sample and the
# footsteps at the edge of their reach; the plant, holding the ZMP over its 5 ms step, ends
# each tick a few mm/s off the plan, and from 0.7 s no plan satisfies the first sample's ZMP
# bound (0.5-8 mm short): the robot fell. So the ZMP constraints are tightened by 1.2 cm from
# the second sample on (servo.zmp_tightening; the first sample keeps the whole margin-shrunk
# sole, and a tick infeasible with the tightening is solved without it), and the instantaneous
# lateral velocity bound, which in the first step conflicts with the sway the lateral goal
# needs, is left out (the forward mean bound stays).
description: "vs-coupled with the visual weight 5x higher (Fig. 4.3)"
duration: 30.0
robot: !Reduced {}
scene:
  posters:
    - {center: [4.0, 0.5, 0.3], yaw: 3.141592653589793, size: 0.3}
perception:
  - !MarkerFeatures {}
tasks:
  - !Servo
    scheme: coupled
    goal: [2.0, 1.0, 0.0]
    visual_weight: 0.5
    zmp_tightening: 0.012
    vy_max: .inf
