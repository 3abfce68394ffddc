"""The mission's configuration (issue 15), plain dataclasses that the scenario schema's
``!Mission`` task holds (:class:`vbdrake.scenario.schema.Mission`): the layout (the landmark
pillar, the final pose and its target poster, each with the geometry it implies), the
supervisor's phases (:class:`MissionConfig`, :mod:`vbdrake.mission.supervisor`) and the
localizer's filter (:class:`LocalizerConfig`, :mod:`vbdrake.mission.localizer`).

The landmark is a square pillar with an ArUco marker on each of its four faces, each its own
id (``first_id`` ... ``first_id + 3``), so that the camera going round it always sees one face
within 45 degrees of its normal (a flat poster was lost about 51 degrees off its face) and,
from its corners, two faces at once. Its faces are :class:`~vbdrake.servo.features.
PosterConfig` records (:meth:`Pillar.faces`): the localizer knows each face's pose.
"""

import dataclasses as dc
import math

import numpy as np

from vbdrake.servo.features import MAX_MARKERS, PosterConfig

PILLAR_FACES = 4

@dc.dataclass
class MissionConfig:
    """The mission's phases, the pieces each switches on, timeouts and ramps.

    ``terrain``: the terrain phase is part of the mission (walk ``terrain_velocity``, robot
    frame (vx, vy, yaw rate), until ``terrain_crossed``). ``*_timeout`` (s, ``.inf``: none):
    the longest a phase may last. ``max_acceleration`` (m/s^2) and ``max_yaw_acceleration``
    (rad/s^2): the reference velocity's ramp. ``min_target_pixels``: the target marker's mean
    side (px) for a detection; ``confirm_ticks``: consecutive ticks a perception event must
    be seen; ``converged_error``: the feature error (normalized) below which the servo has
    converged (the servo piece's own threshold).

    The pieces (the generator's piece names): ``plan_pieces``, ``terrain_pieces``,
    ``servo_pieces`` (also on in ``done``), ``stand_piece`` (alone on in ``aborted``, at zero
    reference), ``always_active`` (never switched off) and ``keep_on_abort`` (kept on in
    ``aborted`` when the phase it aborted from had them on: constraint pieces such as the
    footholds, which own the landing heights: switched off on a stair, the next landing would
    aim at z = 0). ``terrain_heading`` (rad, world) ... ``terrain_align_stop``: the terrain
    phase's turn to the stairs' direction (module doc), with the trunk's yaw given.
    ``end_after`` (s): the system ends the simulation this long after the mission is done or
    aborted (a termination event; .inf: never)."""

    terrain: bool = False
    terrain_velocity: list[float] = dc.field(default_factory=lambda: [0.15, 0.0, 0.0])
    plan_timeout: float = math.inf
    terrain_timeout: float = math.inf
    servo_timeout: float = math.inf
    max_acceleration: float = 0.15  # m/s^2, as the planner's reference
    max_yaw_acceleration: float = 0.5  # rad/s^2
    min_target_pixels: float = 20.0  # px
    confirm_ticks: int = 2
    converged_error: float = 0.02
    plan_pieces: list[str] = dc.field(default_factory=lambda: ["vector_field"])
    terrain_pieces: list[str] = dc.field(default_factory=lambda: ["velocity"])
    servo_pieces: list[str] = dc.field(default_factory=lambda: ["visual"])
    stand_piece: str = "velocity"
    always_active: list[str] = dc.field(default_factory=list)
    keep_on_abort: list[str] = dc.field(default_factory=list)
    terrain_heading: float = 0.0  # rad, world: the direction of the stairs
    terrain_turn_gain: float = 1.0  # 1/s
    terrain_max_turn_rate: float = 0.3  # rad/s
    terrain_align_full: float = 0.05  # rad: full speed within this heading error
    terrain_align_stop: float = 0.2  # rad: no forward speed beyond this
    end_after: float = math.inf  # s after done or aborted

    def validate(self) -> None:
        v = self.terrain_velocity
        if len(v) != 3 or not all(math.isfinite(x) for x in v):
            raise ValueError(f"mission.terrain_velocity must be 3 finite numbers, got {v!r}")
        for name in ("plan_timeout", "terrain_timeout", "servo_timeout"):
            x = getattr(self, name)
            if not (x > 0):  # .inf allowed
                raise ValueError(f"mission.{name} must be a positive number (.inf: none), "
                                 f"got {x!r}")
        for name in ("max_acceleration", "max_yaw_acceleration", "converged_error",
                     "terrain_turn_gain", "terrain_max_turn_rate"):
            x = getattr(self, name)
            if not (math.isfinite(x) and x > 0):
                raise ValueError(f"mission.{name} must be a positive number, got {x!r}")
        if not (math.isfinite(self.min_target_pixels) and self.min_target_pixels >= 0):
            raise ValueError(f"mission.min_target_pixels must be a number >= 0, got "
                             f"{self.min_target_pixels!r}")
        if not (math.isfinite(self.terrain_heading)):
            raise ValueError(f"mission.terrain_heading must be a finite angle, got "
                             f"{self.terrain_heading!r}")
        if not (0 <= self.terrain_align_full < self.terrain_align_stop <= math.pi):
            raise ValueError(f"mission.terrain_align_full {self.terrain_align_full} and "
                             f"terrain_align_stop {self.terrain_align_stop} must satisfy "
                             f"0 <= full < stop <= pi")
        if not self.end_after > 0:  # .inf allowed
            raise ValueError(f"mission.end_after must be a positive number (.inf: never), got "
                             f"{self.end_after!r}")
        if self.confirm_ticks < 1:
            raise ValueError(f"mission.confirm_ticks must be >= 1, got {self.confirm_ticks!r}")
        if not self.stand_piece:
            raise ValueError("mission.stand_piece must name the velocity piece")
        for phase in ("plan", "terrain", "servo"):
            if not self.phase_pieces(phase) and (phase != "terrain" or self.terrain):
                raise ValueError(f"mission.{phase}_pieces is empty: the {phase} phase would "
                                 f"walk on nothing")

    def timeout(self, phase: str) -> float:
        return getattr(self, f"{phase}_timeout", math.inf)

    def phase_pieces(self, phase: str) -> tuple:
        """The pieces a phase switches on (besides ``always_active``)."""
        if phase == "aborted":
            return (self.stand_piece,)
        return tuple({"plan": self.plan_pieces, "terrain": self.terrain_pieces,
                      "servo": self.servo_pieces, "done": self.servo_pieces}[phase])

    def piece_names(self) -> tuple:
        """Every piece the supervisor switches, in order of first mention."""
        names = [*self.plan_pieces, *(self.terrain_pieces if self.terrain else ()),
                 *self.servo_pieces, self.stand_piece, *self.always_active,
                 *self.keep_on_abort]
        return tuple(dict.fromkeys(names))

    def phases(self) -> tuple:
        """The mission's phases in order (without ``aborted``)."""
        return ("plan", "terrain", "servo", "done") if self.terrain else ("plan", "servo", "done")



@dc.dataclass
class LocalizerConfig:
    """The landmark localizer's measurement model and filter.

    ``process_noise`` (m/sqrt(s), m/sqrt(s), rad/sqrt(s)): the random walk of the constant-
    position model, which is how the filter lets the robot walk (0.1 m/sqrt(s): 3 cm in a
    0.1 s period against the 2 cm a 0.2 m/s walk covers). ``measurement_floor`` (m, m, rad):
    standard deviations added to each measurement's (the model errors the corner noise does
    not cover: a poster misplaced, the camera's mount). ``gate``: an innovation whose
    Mahalanobis distance exceeds it is an outlier (4: p = 0.1 % for three degrees of
    freedom); ``reset_after`` outliers in a row restart the filter from the measurement.
    ``max_age`` (s): without an accepted measurement for longer, the estimate is not valid.
    ``max_residual_px``: a detection whose planar model leaves a larger RMS reprojection error
    is refused before the filter (a misdetection, a corner order the model cannot explain)."""

    refine: bool = True
    pixel_sigma: float = 0.5  # px
    measurement_floor: list[float] = dc.field(default_factory=lambda: [0.01, 0.01, 0.01])
    process_noise: list[float] = dc.field(default_factory=lambda: [0.1, 0.1, 0.1])
    gate: float = 4.0
    reset_after: int = 5
    max_age: float = 1.0
    max_residual_px: float = 3.0

    def validate(self) -> None:
        for name in ("pixel_sigma", "gate", "max_age", "max_residual_px"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"localizer.{name} must be a positive number, got {v!r}")
        for name in ("measurement_floor", "process_noise"):
            v = getattr(self, name)
            if len(v) != 3 or not all(math.isfinite(x) and x >= 0 for x in v):
                raise ValueError(f"localizer.{name} must be 3 numbers >= 0, got {v!r}")
        if self.reset_after < 1:
            raise ValueError(f"localizer.reset_after must be >= 1, got {self.reset_after!r}")




@dc.dataclass
class Pillar:
    """The landmark: a square pillar standing on the floor at ``center`` (x, y), ``width`` m
    wide and ``height`` m tall, its first face's outward normal along ``yaw``; on each face a
    column of marker posters (the face's width, the marker ``marker_fraction`` of it), one
    centred at each of ``marker_rows`` (m above the floor). The marker of row r on the face
    at ``yaw`` + k pi/2 has the id ``first_id`` + k + 4 r.

    Two rows because the head camera pitches with the gait (about +-4.5 deg walking, more in
    the first steps): a low marker stays in the top of the view from afar, a high one in the
    bottom of it up close, so the pillar is seen over a wider range of distances than one
    marker allows."""

    center: list[float] = dc.field(default_factory=lambda: [3.3, -1.2])
    yaw: float = 0.0
    width: float = 0.4
    height: float = 0.95
    marker_rows: list[float] = dc.field(default_factory=lambda: [0.3, 0.7])
    marker_fraction: float = 0.75
    first_id: int = 1
    thickness: float = 0.01  # m of each face's poster board

    def validate(self) -> None:
        if len(self.center) != 2 or not all(math.isfinite(x) for x in self.center):
            raise ValueError(f"landmark.center must be (x, y), got {self.center!r}")
        for name in ("width", "height", "thickness"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"landmark.{name} must be a positive number, got {v!r}")
        if not (0.2 < self.marker_fraction < 1.0):
            raise ValueError(f"landmark.marker_fraction must be in (0.2, 1): the marker needs "
                             f"a white border, got {self.marker_fraction!r}")
        rows = sorted(self.marker_rows)
        if not rows or len(rows) * PILLAR_FACES > MAX_MARKERS:
            raise ValueError(f"landmark.marker_rows: 1 to {MAX_MARKERS // PILLAR_FACES} rows of "
                             f"markers, got {self.marker_rows!r}")
        half = 0.5 * self.width
        if any(not math.isfinite(z) for z in rows) or rows[0] < half or rows[-1] > self.height - half:
            raise ValueError(f"landmark.marker_rows {self.marker_rows} put a marker ({self.width} m "
                             f"square) off the pillar (0 to {self.height} m)")
        if any(b - a < self.width - 1e-9 for a, b in zip(rows[:-1], rows[1:])):
            raise ValueError(f"landmark.marker_rows {self.marker_rows} must be at least the width "
                             f"{self.width} m apart (the posters would overlap)")
        if not (0 <= self.first_id and self.first_id + len(rows) * PILLAR_FACES <= 50):
            raise ValueError(f"landmark.first_id must leave {len(rows) * PILLAR_FACES} ids of the "
                             f"4x4_50 dictionary, got {self.first_id!r}")

    @property
    def ids(self) -> tuple[int, ...]:
        return tuple(self.first_id + k for k in range(PILLAR_FACES * len(self.marker_rows)))

    @property
    def marker_size(self) -> float:
        return self.width * self.marker_fraction

    def faces(self) -> list[PosterConfig]:
        """Every marker's poster (row by row, face by face: the order of :attr:`ids`), each
        ``thickness / 2`` outside the pillar's side."""
        out = []
        for r, z in enumerate(self.marker_rows):
            for k in range(PILLAR_FACES):
                yaw = self.yaw + 0.5 * math.pi * k
                n = np.array([math.cos(yaw), math.sin(yaw)])
                c = (np.asarray(self.center, float)
                     + (0.5 * self.width + 0.5 * self.thickness) * n)
                out.append(PosterConfig(
                    center=[float(c[0]), float(c[1]), float(z)],
                    yaw=float(math.remainder(yaw, 2 * math.pi)), size=self.width,
                    marker_fraction=self.marker_fraction,
                    marker_id=self.first_id + k + PILLAR_FACES * r, thickness=self.thickness))
        return out

    @property
    def center_W(self) -> np.ndarray:
        """The middle of the markers on the pillar's axis (x, y, mean row height)."""
        return np.array([self.center[0], self.center[1], float(np.mean(self.marker_rows))])


@dc.dataclass
class MissionTarget:
    """The final pose and the target poster the visual servo brings the robot to.

    ``pose`` (x, y, yaw) of the feet's mid-point at the end; empty: on the stairs' axis,
    ``past_top`` m beyond the top riser, facing along the stairs. The poster (``size`` m,
    marker ``marker_id``) stands ``distance`` m ahead of the final pose along its yaw,
    facing it, its centre ``center_z`` m above the ground under it; the desired features are
    those of the image rendered with the robot standing at the final pose."""

    pose: list[float] = dc.field(default_factory=list)
    past_top: float = 0.6
    distance: float = 1.8
    size: float = 0.3
    center_z: float = 0.15
    marker_id: int = 0

    def validate(self) -> None:
        if self.pose and (len(self.pose) != 3 or not all(math.isfinite(x) for x in self.pose)):
            raise ValueError(f"target.pose must be empty or (x, y, yaw), got {self.pose!r}")
        for name in ("distance", "size", "center_z"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"target.{name} must be a positive number, got {v!r}")
        if not (math.isfinite(self.past_top) and self.past_top >= 0):
            raise ValueError(f"target.past_top must be a number >= 0, got {self.past_top!r}")
        if not (0 <= self.marker_id < 50):
            raise ValueError(f"target.marker_id must be an id of the 4x4_50 dictionary, got "
                             f"{self.marker_id!r}")
