# Dune et al. 2010 (thesis ch. 4.2): IBVS velocity with sway compensation as the reference of
# the velocity-tracking pattern generator; the same set-up as vs-coupled (goal (2, 1)).
# The goal is 1 m to the side, and eq. 3.14's instantaneous velocity term cannot walk sideways
# (it penalizes the sway, which is along a lateral reference: 0.012 m/s of a 0.1 m/s
# reference; this run ended 24 cm short with it). Here the generator also tracks the velocity
# its footsteps carry over a stride (FootstepVelocityTerm, weight 10, the instantaneous term
# 0.1), and lambda is 0.75: 15 steps, 2.0 cm (lambda 0.5: 17 steps; 1.0 oscillates sideways
# about the goal and has not converged in 30 s). vs-compare keeps eq. 3.14 alone.
description: "decoupled visual servoing (Dune et al.) on the vs-coupled set-up"
duration: 30.0
robot: !Reduced {}
scene:
  posters:
    - {center: [4.0, 0.5, 0.3], yaw: 3.141592653589793, size: 0.3}
perception:
  - !MarkerFeatures {}
tasks:
  - !Servo
    scheme: decoupled
    goal: [2.0, 1.0, 0.0]
    decoupled_gain: 0.75
    decoupled_footstep_velocity_weight: 10.0
    decoupled_velocity_weight: 0.1
