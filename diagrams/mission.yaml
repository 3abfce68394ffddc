# The whole thesis as one mission (issue 15), on the MultibodyPlant humanoid, from rendered
# pixels. Plan (ch. 5): from (0.2, 0.1) the planner's vector field (holonomic correction on)
# takes the robot to (1.8, 0), 1.2 m before the stairs, keeping the landmark -- a pillar with
# two ArUco markers on each face, at (3.3, -1.2) beside the stairs -- in its head camera's
# view; the robot's pose comes from those markers (PnP on every marker seen, filtered), not
# from the truth.
# Terrain (ch. 6): it turns to the stairs and walks up three 8 cm steps on the footholds of the
# stereo TSDF that runs the whole mission. Servo (ch. 4): on the landing the coupled visual
# servo brings it to (4.3, 0, 0), the poster 1.8 m ahead; the desired features are those of the
# image rendered with the robot standing there. The MissionSupervisor switches the phases on
# the planner's arrival, both feet on the top, the target detected and the servo converged;
# the run ends 4 s after the mission is done (or aborted on a phase's timeout).
description: "the whole thesis: plan with the landmark in view, climb what the cameras see, servo to the target"
duration: 120.0
control_period: 0.005
initial_com: [0.2, 0.1]
initial_yaw: -0.397  # facing the landmark
walking:
  # The forward reach on the stairs (rough-stairs': HRP-2 steps 0.3 m and more).
  reachability_x: [-0.28, -0.2, 0.0, 0.2, 0.32]
robot: !Humanoid {}
scene:
  terrain: stairs
  stairs: {count: 3, rise: 0.08, run: 0.35, start: 3.0, width: 1.4, top_run: 2.7}
tasks:
  - !Mission
    landmark: {center: [3.3, -1.2]}
    approach: 1.2  # the planner's goal: on the stairs' axis, 1.2 m before the first riser
    target: {past_top: 0.6, distance: 1.8}
    planner: {phi_max: 0.3, holonomic: true}
    supervisor:
      terrain_velocity: [0.2, 0.0, 0.0]
      plan_timeout: 60.0
      terrain_timeout: 45.0
      servo_timeout: 45.0
      end_after: 4.0
