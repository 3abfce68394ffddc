# Thesis ch. 4.5: a goal that needs a turn; Theta^0 (eq. 4.17) from the target's pose (PnP).
description: "coupled visual servoing to a goal seen with the robot turned by -0.3 rad"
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
    goal: [2.0, 0.6, -0.3]
    # The velocity-to-zero term while servoing (damping_weight). The turn is not
    # what takes the time: the trunk is at -0.3 rad within 1.6 s and stays there (the yaw QP on
    # Theta^0 from PnP). The approach is: with the default 0.04 the robot walked in place 4-5 cm
    # short of the goal from 18 s on (the damping's price for the wider steps a sideways shift
    # needs outweighs the small visual gradient there), the error under the threshold only at
    # an extreme of the sway at 29.1 s, converged at 30.5 s (run for 40 s), 9.9 cm off at 30 s.
    # Measured (30 s): 0.03 converged at 26.7 s (2.2 cm / 0.006 rad), 0.02 at 19.9 s
    # (2.0 cm / 0.001 rad, 23 steps); 0.0 falls at 3 s (the first steps' QPs infeasible).
    damping_weight: 0.02
