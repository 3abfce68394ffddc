"""The humanoid's systems and its run (thesis ch. 6.1): the pelvis push and the measured sole
poses of the humanoid station (:func:`vbdrake.stations.MakeHumanoidStation`), Meshcat, and what
a run measures: the trajectory's columns, the footsteps read from the plant, the measured CoP
against the measured support, the metrics."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from pydrake.common.value import Value
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import LeafSystem

from vbdrake.control import humanoid_model as hm


class PelvisPush(LeafSystem):
    """A force (fx, fy) in N, world, on the pelvis as the plant's ExternallyAppliedSpatialForce
    list (the humanoid station's ``applied_force`` input; zero when unconnected)."""

    def __init__(self, plant):
        super().__init__()
        self._body = plant.GetBodyByName(hm.PELVIS).index()
        self._force = self.DeclareVectorInputPort("force", 2)
        self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: Value([ExternallyAppliedSpatialForce()]), self._calc)

    def _calc(self, context, out):
        f = self._force.Eval(context) if self._force.HasValue(context) else np.zeros(2)
        F = ExternallyAppliedSpatialForce()
        F.body_index = self._body
        F.p_BoBq_B = np.zeros(3)
        F.F_Bq_W = SpatialForce(np.zeros(3), np.array([f[0], f[1], 0.0]))
        out.set_value([F])


SOLE_POSE_FIELDS = ("x", "y", "z", "yaw", "roll", "pitch")  # per foot, in SolePoses' output


class SolePoses(LeafSystem):
    """Measured sole poses (x, y, z, yaw, roll, pitch: ``p_WS`` and R_WS = Rz(yaw) Ry(pitch)
    Rx(roll)) of both feet and the pelvis height (13), at the configuration the plant's
    contact results were computed at. A discrete plant with sampled output ports reports the
    contact results of its last step, computed at the configuration that step started from,
    one time step before its state: this system then keeps the poses of the state each
    step starts from (its state, set with each of the plant's steps by an unrestricted update
    that reads the state the plant's step reads), so the measured CoP and the soles under it
    are of the same instant."""

    def __init__(self, plant):
        super().__init__()
        self.plant = plant
        self._ctx = plant.CreateDefaultContext()
        nx = plant.num_positions() + plant.num_velocities()
        self._state_port = self.DeclareVectorInputPort("estimated_state", nx)
        self._frames = [plant.GetFrameByName(hm.SOLE_FRAMES[s]) for s in hm.SIDES]
        self._pelvis = plant.GetFrameByName(hm.PELVIS)
        n = 2 * len(SOLE_POSE_FIELDS) + 1
        if plant.time_step() > 0.0 and plant.has_sampled_output_ports():
            poses = self.DeclareDiscreteState(n)
            self.DeclareInitializationUnrestrictedUpdateEvent(self._update)
            self.DeclarePeriodicUnrestrictedUpdateEvent(plant.time_step(), 0.0, self._update)
            self.DeclareStateOutputPort("sole_poses", poses)
        else:  # the contact results are the current state's
            self.DeclareVectorOutputPort("sole_poses", n, self._calc)

    def _update(self, context, state):
        self._calc(context, state.get_mutable_discrete_state().get_mutable_vector(0))

    def _calc(self, context, out):
        self.plant.SetPositionsAndVelocities(self._ctx, self._state_port.Eval(context))
        vals = []
        for fr in self._frames:
            X = fr.CalcPoseInWorld(self._ctx)
            R = X.rotation().matrix()
            rpy = X.rotation().ToRollPitchYaw()
            vals += [*X.translation(), math.atan2(R[1, 0], R[0, 0]), rpy.roll_angle(),
                     rpy.pitch_angle()]
        vals.append(self._pelvis.CalcPoseInWorld(self._ctx).translation()[2])
        out.SetFromVector(vals)


def add_humanoid_meshcat(builder, station_system, meshcat, contacts: bool = True) -> None:
    """The robot and the scene (illustration geometry) of a humanoid station and, with
    ``contacts``, the contact forces, in Meshcat."""
    from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role
    from pydrake.multibody.meshcat import ContactVisualizer, ContactVisualizerParams

    query = station_system.GetOutputPort("query_object")
    MeshcatVisualizer.AddToBuilder(builder, query, meshcat,
                                   MeshcatVisualizerParams(role=Role.kIllustration))
    if contacts:
        ContactVisualizer.AddToBuilder(builder, station_system.GetOutputPort("contact_results"),
                                       query, meshcat,
                                       ContactVisualizerParams(newtons_per_meter=600.0))


def humanoid_columns(loggers, context) -> dict:
    """The humanoid's columns of trajectory.csv: measured CoP, pelvis height, normal forces,
    sole poses, and the CoM height (measured and reference)."""
    s = loggers["soles"].FindLog(context).data()
    fn = loggers["fn"].FindLog(context).data()
    zmp = loggers["zmp"].FindLog(context).data()
    cols = {"cop_x": zmp[0], "cop_y": zmp[1], "pelvis_z": s[-1], "fn_left": fn[0],
            "fn_right": fn[1]}
    n = len(SOLE_POSE_FIELDS)
    for i, side in enumerate(hm.SIDES):
        for j, k in enumerate(SOLE_POSE_FIELDS):
            cols[f"{side}_sole_{k}"] = s[n * i + j]
    cols["com_z"] = loggers["com"].FindLog(context).data()[2]
    cols["com_ref_z"] = loggers["com_ref"].FindLog(context).data()[2]
    return cols


def measured_footsteps(table, threshold: float = 30.0):
    """Landings and lift-offs read from the plant: a foot is in contact when its normal force
    exceeds ``threshold``; its placement is the sole pose over the contact."""
    steps = []
    t = table["t"]
    for side in hm.SIDES:
        fn = table[f"fn_{side}"]
        on = fn > threshold
        i = 0
        n = len(t)
        while i < n:
            if on[i]:
                j = i
                while j < n and on[j]:
                    j += 1
                mid = min((i + j) // 2, n - 1)
                steps.append({"side": side, "x": table[f"{side}_sole_x"][mid],
                              "y": table[f"{side}_sole_y"][mid],
                              "yaw": table[f"{side}_sole_yaw"][mid],
                              "t_land": 0.0 if i == 0 else t[i],
                              "t_lift": t[j] if j < n else math.nan,
                              "slip": float(np.max(np.hypot(
                                  table[f"{side}_sole_x"][i:j] - table[f"{side}_sole_x"][mid],
                                  table[f"{side}_sole_y"][i:j] - table[f"{side}_sole_y"][mid])))})
                i = j
            else:
                i += 1
    return sorted(steps, key=lambda s: (s["t_land"], s["side"]))


def write_measured_footsteps(out, table) -> None:
    import csv

    with open(Path(out) / "footsteps.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["side", "x", "y", "yaw", "t_land", "t_lift"])
        for s in measured_footsteps(table):
            w.writerow([s["side"], f"{s['x']:.6f}", f"{s['y']:.6f}", f"{s['yaw']:.6f}",
                        f"{s['t_land']:.4f}", "" if math.isnan(s["t_lift"]) else f"{s['t_lift']:.4f}"])


def sole_contact_footprint(pose, foot) -> np.ndarray:
    """Where a sole touches flat ground, in world xy, ccw (4, 2): below the centres of its four
    corner spheres, ``p_WS + R_WS (cx, cy, r)`` (``pose`` is the sole's x, y, z, yaw, roll,
    pitch as in SOLE_POSE_FIELDS). Flat, this is the sole rectangle
    (support.sole_polygon); tilted by an angle theta the spheres roll, each point moving
    about r sin(theta) out on the lowered side (r = SOLE_CONTACT_RADIUS), so the plant's
    contact points, and a CoP on a sole's edge, can lie outside the flat rectangle."""
    from pydrake.math import RollPitchYaw, RotationMatrix

    x, y, z, yaw, roll, pitch = pose
    R_WS = RotationMatrix(RollPitchYaw(roll, pitch, yaw)).matrix()
    p_SC = np.column_stack([foot.corners(), np.full(4, hm.SOLE_CONTACT_RADIUS)])  # centres
    return (p_SC @ R_WS.T)[:, :2] + np.array([x, y])


def cop_margins(table, foot, threshold: float = 30.0) -> np.ndarray:
    """Signed distance of the measured CoP to the measured support polygon (the contact
    footprints of the soles in contact, by their normal force: sole_contact_footprint), per
    tick; NaN with no foot in contact. The CoP is the contact points' mean weighted by their
    normal forces, and with the spheres on flat ground (a floor, a tread) the contact points are
    the footprints' corners, so the CoP cannot leave that polygon: 0 is a CoP on its edge (the
    foot tipping over it). A contact off those corners (a sphere on a tread's edge, the shell
    in a stub) can put it outside."""
    from vbdrake.geometry import convex_hull
    from vbdrake.locomotion.support import signed_distance_to_polygon

    out = np.full(len(table["t"]), math.nan)
    for i in range(len(out)):
        polys = [sole_contact_footprint([table[f"{s}_sole_{k}"][i] for k in SOLE_POSE_FIELDS],
                                        foot)
                 for s in hm.SIDES if table[f"fn_{s}"][i] > threshold]
        if not polys or not np.isfinite(table["cop_x"][i]):
            continue
        poly = polys[0] if len(polys) == 1 else convex_hull(np.vstack(polys))
        out[i] = signed_distance_to_polygon((table["cop_x"][i], table["cop_y"][i]), poly)
    return out


def humanoid_metrics(scenario, table, context, built) -> dict:
    wbc = built.systems["wbc"]
    counts = wbc.counters(context)
    other = built.loggers["other"].FindLog(context).data()[0]
    fell = bool(np.any(table["pelvis_z"] < 0.5) or np.any(other > 0))
    com = np.column_stack([table["com_x"], table["com_y"]])
    ref = np.column_stack([table["com_ref_x"], table["com_ref_y"]])
    steps = measured_footsteps(table)
    u = built.loggers["u"].FindLog(context).data()
    u_max = built.systems["plant"].GetEffortUpperLimits()
    tick = np.array(wbc.tick_ms) if wbc.tick_ms else np.array([math.nan])
    margins = cop_margins(table, scenario.walking.foot)
    extra = {}
    if scenario.pushes:
        # Recovered: no fall, no controller failure, the walk back on the command (the
        # reduced model's ZMP-margin criterion does not apply to a measured CoP).
        from vbdrake.scenario.build import mean_velocity

        p = scenario.walking
        last = max(q.t + q.duration for q in scenario.pushes)
        a = last + 2 * p.step_period
        after = mean_velocity(table, a, a + 4 * p.step_period)
        cmd = np.array(scenario.command_schedule()[0][1])
        extra["velocity_after_push"] = after
        extra["push_recovered"] = bool(
            not fell and counts["failures"] == 0 and np.all(np.isfinite(after))
            and abs(after[0] - cmd[0]) <= 0.1 * max(abs(cmd[0]), 0.05) and abs(after[1] - cmd[1]) <= 0.05)
    return extra | {
        "cop_margin_min_m": float(np.nanmin(margins)) if np.any(np.isfinite(margins)) else math.nan,
        "fell": fell,
        "distance_m": float(np.hypot(*(com[-1] - com[0]))),
        "com_tracking_rms_m": float(np.sqrt(np.mean(np.sum((com - ref) ** 2, axis=1)))),
        "foot_slip_max_m": float(max((s["slip"] for s in steps), default=0.0)),
        "torque_ratio_max": float(np.max(np.abs(u) / u_max[:, None])),
        "steps": len(steps) - 2,
        "wbc_tick_ms": {"median": float(np.median(tick)), "p95": float(np.percentile(tick, 95))},
        "wbc_solve_ms_median": float(np.median(wbc.solve_ms)) if wbc.solve_ms else math.nan,
        "wbc_failures": counts["failures"],
        "early_contacts": counts["early_contacts"],
    }
