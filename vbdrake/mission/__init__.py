"""The whole thesis as one mission: the supervisor that switches the walking tasks
(:mod:`vbdrake.mission.supervisor`) and the robot's pose from the landmark in the image
(:mod:`vbdrake.mission.localizer`)."""
