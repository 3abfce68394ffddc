"""``vbdrake drive [reduced|humanoid]``: walk the robot where you point it, in real time.

Three Meshcat sliders set the reference velocity (vx, vy, yaw rate, in the robot frame) within
the walking envelope (:data:`vbdrake.scenario.schema.DRIVE_ENVELOPE`: vx -0.15..0.3 m/s, vy
-0.1..0.1 m/s, yaw rate -0.3..0.3 rad/s); the robot walks that way while they are off zero and
stops in double support when they are all back at zero. The **Stop** button sets them to zero;
**End the run** ends the simulation there (the run's files are written as at the end of its
duration; Ctrl-C instead interrupts it, and an interrupted run keeps no trajectory). The
keyboard moves the sliders by one step a key press (the Meshcat page must have the focus):

======================  ======================
W / S                   vx up / down (forward / backward)
A / D                   vy up / down (to the left / to the right)
Q / E                   yaw rate up / down (turn left / turn right)
space                   Stop: every slider back to zero
Escape                  End the run
======================  ======================

It is the project's one build (:func:`vbdrake.scenario.build.build`) on the scenarios
``diagrams/drive-reduced.yaml`` and ``diagrams/drive-humanoid.yaml``, whose task is ``!Drive``
(:class:`vbdrake.scenario.schema.Drive`): the velocity task (the velocity piece in the
generator) with its reference source, the commands, replaced by
:class:`MeshcatVelocityCommand` (:meth:`DriveTask.reference_source`). ``vbdrake drive`` runs it
with :func:`vbdrake.scenarios.run_scenario`, the Simulator's target realtime rate 1, for
``--duration`` simulated seconds (or until the robot falls, or End the run), and leaves the run's
folder (``runs/drive-<robot>``: trajectory.csv with the commands as ``ref_*``, metrics.json
with ``drive_segments``, the plots, replay.html).

``drive_segments`` (:func:`drive_segments`): each stretch of one constant command, with the
mean CoM velocity in the robot frame over whole gait cycles (two steps) from two steps after
the command began (:func:`vbdrake.scenarios.mean_velocity`), where the stretch is long enough.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem

from vbdrake.scenario.components import VelocityTask
from vbdrake.scenario.schema import DRIVE_ENVELOPE

# The sliders: (schema field, label in Meshcat, step, decrement key, increment key). The
# step is what one key press moves a slider by; a value set in code is rounded to it.
SLIDERS = (
    ("vx", "vx m/s (W/S)", 0.025, "KeyS", "KeyW"),
    ("vy", "vy m/s (A/D)", 0.025, "KeyD", "KeyA"),
    ("yaw_rate", "yaw rate rad/s (Q/E)", 0.05, "KeyE", "KeyQ"),
)
STOP_BUTTON = "Stop (space)"
STOP_KEY = "Space"
END_BUTTON = "End the run (Esc)"
END_KEY = "Escape"
ROBOTS = ("reduced", "humanoid")


class MeshcatVelocityCommand(LeafSystem):
    """The reference velocity (vx, vy, yaw rate) from three Meshcat sliders.

    .. pydrake_system::

        name: MeshcatVelocityCommand
        output_ports: [reference_velocity]

    Every ``period`` s (and at initialization) a discrete update reads the sliders into the
    state, clipped to ``limits`` ({"vx": (min, max), "vy": ..., "yaw_rate": ...}); the output
    is that state (it depends on nothing else: no feedthrough). A click of the Stop button
    since the last update (the click counts are state too) sets the sliders and the command to
    zero; a click of End the run makes that update end the simulation (a termination event:
    ``Simulator.AdvanceTo`` returns, its reason ``kReachedTerminationCondition``).
    Constructing it adds the sliders (at zero) and the buttons to ``meshcat``, replacing any of
    the same names (a second run in one Meshcat).
    """

    def __init__(self, meshcat, period: float = 0.05, limits: dict | None = None):
        super().__init__()
        limits = dict(DRIVE_ENVELOPE if limits is None else limits)
        self.meshcat = meshcat
        self.names = []
        self.limits = []
        for key, label, step, dec, inc in SLIDERS:
            lo, hi = (float(x) for x in limits[key])
            meshcat.DeleteSlider(label, strict=False)
            meshcat.AddSlider(label, lo, hi, step, 0.0, decrement_keycode=dec,
                              increment_keycode=inc)
            self.names.append(label)
            self.limits.append((lo, hi))
        for button, key in ((STOP_BUTTON, STOP_KEY), (END_BUTTON, END_KEY)):
            meshcat.DeleteButton(button, strict=False)
            meshcat.AddButton(button, key)
        self._command = self.DeclareDiscreteState(np.zeros(3))
        self._clicks = self.DeclareDiscreteState(np.zeros(2))  # Stop, End clicks seen
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareStateOutputPort("reference_velocity", self._command)

    def read(self) -> np.ndarray:
        """The sliders' values, clipped to the limits."""
        return np.array([min(max(self.meshcat.GetSliderValue(n), lo), hi)
                         for n, (lo, hi) in zip(self.names, self.limits)])

    def stop(self) -> None:
        """Every slider to zero (what the Stop button does)."""
        for name in self.names:
            self.meshcat.SetSliderValue(name, 0.0)

    def clicks(self) -> np.ndarray:
        """The buttons' click counts: Stop, End the run."""
        return np.array([self.meshcat.GetButtonClicks(STOP_BUTTON),
                         self.meshcat.GetButtonClicks(END_BUTTON)], float)

    def _initialize(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._clicks).SetFromVector(self.clicks())
        discrete_state.get_mutable_vector(self._command).SetFromVector(self.read())

    def _update(self, context, discrete_state):
        clicks = self.clicks()
        seen = context.get_discrete_state(self._clicks).get_value()
        if clicks[0] != seen[0]:
            self.stop()
        discrete_state.get_mutable_vector(self._clicks).SetFromVector(clicks)
        discrete_state.get_mutable_vector(self._command).SetFromVector(self.read())
        if clicks[1] != seen[1]:
            return EventStatus.ReachedTermination(self, "ended from Meshcat")
        return EventStatus.Succeeded()


class DriveTask(VelocityTask):
    """The ``!Drive`` task: the velocity task with its reference source replaced by
    :class:`MeshcatVelocityCommand` on the run's Meshcat; its metrics ``drive_segments``."""

    def reference_source(self, asm):
        if asm.meshcat is None:
            raise ValueError("a !Drive task reads the reference velocity from Meshcat sliders: "
                             "run it with Meshcat (vbdrake drive, or vbdrake run without "
                             "--no-meshcat)")
        cfg = self.config
        return MeshcatVelocityCommand(asm.meshcat, period=cfg.period,
                                      limits={"vx": cfg.vx, "vy": cfg.vy,
                                              "yaw_rate": cfg.yaw_rate})

    def view_path(self, asm):
        """The start and 1.5 m ahead of it: where the replay's camera looks first."""
        sc = self.scenario
        x, y = sc.initial_com
        yaw = sc.initial_yaw
        return np.array([[x, y], [x + 1.5 * math.cos(yaw), y + 1.5 * math.sin(yaw)]])

    def metrics(self, asm, table, context):
        return {"drive_segments": drive_segments(table, self.scenario.walking)}


def drive_segments(table, params) -> list[dict]:
    """The run's stretches of one constant command (the ``ref_vx``, ``ref_vy``, ``ref_wz``
    columns), in order: ``t`` [start, end) s, ``command`` (vx, vy, yaw rate) and, for a
    non-zero command, ``mean_velocity`` (vx, vy, yaw rate; :func:`vbdrake.scenarios.
    mean_velocity`) over ``window_s``: whole gait cycles (two steps) from two steps after the
    command began (after the initial double support too when the robot started from standing:
    the first command, or one after a zero command); None where the stretch has no whole cycle
    past that."""
    from vbdrake.scenario.build import mean_velocity

    t = np.asarray(table["t"], float)
    ref = np.column_stack([table["ref_vx"], table["ref_vy"], table["ref_wz"]])
    if len(t) == 0:
        return []
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    change = np.nonzero(np.any(np.diff(ref, axis=0) != 0.0, axis=1))[0] + 1
    starts = [0, *change.tolist()]
    ends = [*change.tolist(), len(t)]
    out = []
    sway = 2 * params.step_period
    for k, (i0, i1) in enumerate(zip(starts, ends)):
        cmd = ref[i0]
        t0, t1 = float(t[i0]), float(t[i1 - 1] + dt)
        seg = {"t": [t0, t1], "command": [float(v) for v in cmd], "window_s": None,
               "mean_velocity": None}
        if np.max(np.abs(cmd)) > params.stop_velocity_threshold:
            from_standing = k == 0 or np.max(np.abs(ref[starts[k - 1]])) <= \
                params.stop_velocity_threshold
            a = t0 + 2 * params.step_period + (params.initial_double_support
                                               if from_standing else 0.0)
            n = math.floor((t1 - a) / sway + 1e-9)
            if n >= 1:
                seg["window_s"] = [a, a + n * sway]
                seg["mean_velocity"] = mean_velocity(table, a, a + n * sway)
        out.append(seg)
    return out


def drive_scenario(robot: str = "reduced", overrides=()):
    """The scenario ``vbdrake drive ROBOT`` runs: ``diagrams/drive-ROBOT.yaml`` with the
    ``KEY=VALUE`` overrides."""
    from vbdrake.scenarios import load_scenario

    if robot not in ROBOTS:
        raise ValueError(f"vbdrake drive: the robot is one of {', '.join(ROBOTS)}, got {robot!r}")
    return load_scenario(f"drive-{robot}", list(overrides))


def key_help() -> str:
    """The keys, one line."""
    return ("keys (with the Meshcat page focused): W/S vx, A/D vy, Q/E yaw rate, space stop, "
            "Esc end the run; or drag the sliders")
