"""Scenario configuration of the rough-terrain walks (thesis Fig. 6.5); no Drake import.

The scene (a board lying across the path, or stairs) and the stereo/TSDF settings are the
reconstruction's (``scenario.reconstruction``: ``scene``, ``objects``, ``stairs``, the camera
and KinectFusion parameters); this holds what the walk adds.
"""

import dataclasses as dc
import math

from vbdrake.locomotion.footholds import FootholdParameters


@dc.dataclass
class RoughTerrainConfig:
    # False: no cameras and no map (``rough-unknown``): the generator walks as on flat ground.
    perception: bool = True
    # The neck tilts the head down so that the stereo pair sees the ground from about 0.3 m
    # ahead of the feet (the cameras' own 32 deg pitch alone starts the view 1 m ahead).
    neck_tilt_deg: float = 25.0
    # The ground the robot is placed on, (x0, x1, y0, y1) in its initial frame: taken as known
    # at the soles' height where the map has nothing (the cameras never see it: it is under
    # and just ahead of the feet at t = 0). The scenes keep obstacles out of it.
    known_start: list[float] = dc.field(default_factory=lambda: [-0.3, 0.45, -0.4, 0.4])
    # The map's extent ahead of the initial CoM (m) and to each side.
    map_length: float = 4.0
    map_half_width: float = 1.0
    footholds: FootholdParameters = dc.field(default_factory=FootholdParameters)
    # m added to every reconstructed height before the generator reads it: a miscalibrated
    # map (negative: the ground comes early), for the early-contact compliance of 6.1.
    map_height_bias: float = 0.0

    def validate(self) -> None:
        if not (-30.0 <= self.neck_tilt_deg <= 45.0):
            raise ValueError(f"rough.neck_tilt_deg must be within the neck's limits "
                             f"[-30, 45] deg, got {self.neck_tilt_deg}")
        if len(self.known_start) != 4 or not (self.known_start[0] < self.known_start[1]
                                              and self.known_start[2] < self.known_start[3]):
            raise ValueError(f"rough.known_start must be (x0, x1, y0, y1) with x0 < x1 and "
                             f"y0 < y1, got {self.known_start}")
        if not (math.isfinite(self.map_height_bias) and abs(self.map_height_bias) < 0.1):
            raise ValueError(f"rough.map_height_bias must be a finite number under 0.1 m, "
                             f"got {self.map_height_bias!r}")
        for name in ("map_length", "map_half_width"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"rough.{name} must be a positive number, got {v!r}")
        self.footholds.validate()
