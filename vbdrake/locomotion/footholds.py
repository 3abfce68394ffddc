"""Footholds from a height map (thesis ch. 6.1 and Fig. 6.5): where a foot may land, at what
height and tilt, and how high the swing foot must go on its way there.

The height map is a grid of the ground's height z(x, y) in world, NaN where unknown (a
:class:`~vbdrake.perception.heightmap.HeightGrid`, the TSDF's output). A foothold is safe when
the whole sole, grown by ``edge_margin``, lies on known cells that fit one plane to within
``flat_tolerance`` and that plane is tilted less than ``max_tilt``: no landing half on an edge,
none on unknown ground.

In the pattern generator the safe placements become a constraint set of the position QP
(:class:`FootholdConstraint`): each footstep of the horizon is kept inside a safe box, the
safe interval along its walking direction nearest to its nominal stride and the safe interval
across it, whose corners are checked too (the MPC then moves or shortens the step, within the
reachability polygon, instead of the footstep being moved after the fact); the swing foot's landing height and apex come from the same map
(:class:`FootholdPlanner`, the ``terrain`` of :func:`~vbdrake.locomotion.gait.mpc_tick`).
"""

import dataclasses as dc
import copy
import math

import numpy as np

from vbdrake.parameters import FootGeometry
from vbdrake.perception.heightmap import HeightGrid


@dc.dataclass
class FootholdParameters:
    """Thresholds of the foothold test and of the swing over the terrain."""

    edge_margin: float = 0.02  # m the sole is grown by before it is checked against the map
    sample_spacing: float = 0.02  # m between the sole's sample points (the map's cell)
    flat_tolerance: float = 0.012  # m, max distance of the sole's cells to their plane
    max_tilt: float = 0.15  # rad of the fitted plane
    search: float = 0.30  # m searched along the walking direction, each way
    search_step: float = 0.01  # m between the offsets searched
    swing_clearance: float = 0.06  # m of the sole above the highest cell it passes over
    swing_corridor_margin: float = 0.03  # m around the sole's path checked for obstacles
    # s: the swing foot rises for this long before it moves forward, and is over its landing
    # this long before it lands (it goes up and comes down nearly vertically).
    horizontal_delay: float = 0.1
    horizontal_early: float = 0.1

    def validate(self) -> None:
        """Raise ValueError (one line: the key ``footholds.*`` and its allowed range) for a
        value that cannot run or is past the budgets (the sole's samples, the offsets
        searched)."""
        from vbdrake import validation as v

        v.nonnegative("footholds.edge_margin", self.edge_margin, 0.2, unit="m")
        v.number("footholds.sample_spacing", self.sample_spacing, 0.001, 0.1, unit="m")
        v.positive("footholds.flat_tolerance", self.flat_tolerance, 1.0, unit="m")
        v.positive("footholds.max_tilt", self.max_tilt, 0.5 * math.pi, hi_open=True, unit="rad")
        v.positive("footholds.search", self.search, 2.0, unit="m")
        v.number("footholds.search_step", self.search_step, 0.001, self.search,
                 unit="m (at most footholds.search)")
        v.positive("footholds.swing_clearance", self.swing_clearance, 1.0, unit="m")
        v.positive("footholds.swing_corridor_margin", self.swing_corridor_margin, 1.0, unit="m")
        v.positive("footholds.horizontal_delay", self.horizontal_delay, 10.0, unit="s")
        v.positive("footholds.horizontal_early", self.horizontal_early, 10.0, unit="s")


@dc.dataclass
class Foothold:
    """The ground under a sole: height at its centre, tilt of the fitted plane (roll about the
    sole's x, pitch about its y), the largest distance of a cell to that plane, the fraction of
    unknown cells, and the verdict."""

    z: float
    roll: float
    pitch: float
    spread: float
    unknown: float
    safe: bool
    reason: str


def sole_samples(foot: FootGeometry, margin: float, spacing: float) -> np.ndarray:
    """Sample points (k, 2) on the sole grown by ``margin``, in the sole frame, edges included."""
    a = 0.5 * foot.length + margin
    b = 0.5 * foot.width + margin
    nx = max(2, int(math.ceil(2 * a / spacing)) + 1)
    ny = max(2, int(math.ceil(2 * b / spacing)) + 1)
    X, Y = np.meshgrid(np.linspace(-a, a, nx), np.linspace(-b, b, ny))
    return np.column_stack([X.ravel(), Y.ravel()])


class FootholdEvaluator:
    """The foothold test of one foot size, vectorized over many candidate placements."""

    def __init__(self, foot: FootGeometry | None = None, params: FootholdParameters | None = None):
        self.foot = foot or FootGeometry()
        self.params = params or FootholdParameters()
        self.params.validate()
        self.local = sole_samples(self.foot, self.params.edge_margin, self.params.sample_spacing)

    def evaluate(self, grid: HeightGrid, x, y, yaw) -> list[Foothold]:
        """Footholds of soles centred at (x, y) (arrays of the same shape) facing ``yaw``."""
        x, y, yaw = np.broadcast_arrays(*(np.atleast_1d(np.asarray(v, float)) for v in (x, y, yaw)))
        c, s = np.cos(yaw), np.sin(yaw)
        lx, ly = self.local[:, 0], self.local[:, 1]
        px = x[:, None] + c[:, None] * lx - s[:, None] * ly
        py = y[:, None] + s[:, None] * lx + c[:, None] * ly
        h, cx, cy = grid.lookup(px, py)  # (n, k): the cells under the sample points
        known = np.isfinite(h)
        unknown = 1.0 - known.mean(axis=1)
        # Least squares z = c0 + c1 u + c2 v over the known cells' centres, (u, v) in the
        # sole frame (exact for a planar map), one 3x3 system per placement.
        du, dv = cx - x[:, None], cy - y[:, None]
        u = c[:, None] * du + s[:, None] * dv
        v = -s[:, None] * du + c[:, None] * dv
        w = known.astype(float)
        u, v = u * w, v * w
        hz = np.where(known, h, 0.0)
        # Normal equations: sums over the known cells of [1, u, v]^T [1, u, v] and of h [1, u, v].
        su, sv = u.sum(1), v.sum(1)
        DtD = np.empty((len(x), 3, 3))
        DtD[:, 0, 0] = w.sum(1)
        DtD[:, 0, 1] = DtD[:, 1, 0] = su
        DtD[:, 0, 2] = DtD[:, 2, 0] = sv
        DtD[:, 1, 1] = (u * u).sum(1)
        DtD[:, 1, 2] = DtD[:, 2, 1] = (u * v).sum(1)
        DtD[:, 2, 2] = (v * v).sum(1)
        DtD += 1e-12 * np.eye(3)
        rhs = np.stack([hz.sum(1), (hz * u).sum(1), (hz * v).sum(1)], axis=1)
        coef = np.linalg.solve(DtD, rhs[:, :, None])[:, :, 0]
        fit = coef[:, :1] * w + coef[:, 1:2] * u + coef[:, 2:3] * v
        spread = np.abs(hz - fit).max(axis=1)  # zero on the unknown cells
        p = self.params
        out = []
        for n in range(len(x)):
            if unknown[n] > 0:
                out.append(Foothold(math.nan, math.nan, math.nan, math.nan, float(unknown[n]),
                                    False, f"{100 * unknown[n]:.0f} % of the sole unknown"))
                continue
            pitch = -math.atan(coef[n, 1])  # z rising forward: toe up, a negative pitch about y
            roll = math.atan(coef[n, 2])
            tilt = math.hypot(math.atan(coef[n, 1]), math.atan(coef[n, 2]))
            if spread[n] > p.flat_tolerance:
                safe, reason = False, f"not flat: {1e3 * spread[n]:.0f} mm off a plane (an edge)"
            elif tilt > p.max_tilt:
                safe, reason = False, f"tilted {tilt:.2f} rad"
            else:
                safe, reason = True, "ok"
            out.append(Foothold(float(coef[n, 0]), roll, pitch, float(spread[n]), 0.0, safe, reason))
        return out

    def foothold(self, grid: HeightGrid, x: float, y: float, yaw: float) -> Foothold:
        return self.evaluate(grid, x, y, yaw)[0]

    def safe_offsets(self, grid: HeightGrid, x: float, y: float, yaw: float,
                     direction: np.ndarray | None = None):
        """Offsets s (m) along ``direction`` (the sole's x axis by default) searched around
        (x, y), and which of them are safe: (s (n,), safe (n,) bool)."""
        p = self.params
        d = np.array([math.cos(yaw), math.sin(yaw)]) if direction is None else np.asarray(direction)
        s = np.arange(-p.search, p.search + 1e-9, p.search_step)
        fh = self.evaluate(grid, x + s * d[0], y + s * d[1], np.full_like(s, yaw))
        return s, np.array([f.safe for f in fh])

    def swing_apex(self, grid: HeightGrid, start, target, z_start: float, z_land: float) -> float:
        """Height the sole must pass at: ``swing_clearance`` above the highest known cell
        under the sole (grown by the corridor margin) along the straight path from ``start``
        to ``target`` ((x, y, yaw) each), and above both ends."""
        p = self.params
        a = 0.5 * self.foot.length + p.swing_corridor_margin
        b = 0.5 * self.foot.width + p.swing_corridor_margin
        X, Y = np.meshgrid(np.arange(-a, a + 1e-9, p.sample_spacing),
                           np.arange(-b, b + 1e-9, p.sample_spacing))
        lx, ly = X.ravel(), Y.ravel()
        start, target = np.asarray(start, float), np.asarray(target, float)
        dist = float(np.hypot(*(target[:2] - start[:2])))
        lam = np.linspace(0.0, 1.0, max(2, int(math.ceil(dist / p.sample_spacing)) + 1))
        pose = start[None, :] + lam[:, None] * (target - start)[None, :]
        c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
        px = pose[:, :1] + c[:, None] * lx - s[:, None] * ly
        py = pose[:, 1:2] + s[:, None] * lx + c[:, None] * ly
        h = grid.heights(px, py)
        top = float(np.nanmax(h)) if np.any(np.isfinite(h)) else -math.inf
        return max(top, z_start, z_land) + p.swing_clearance


def safe_runs(s: np.ndarray, safe: np.ndarray) -> list[tuple[float, float]]:
    """The maximal intervals [s_lo, s_hi] of consecutive safe offsets."""
    runs, start = [], None
    for k, ok in enumerate(safe):
        if ok and start is None:
            start = k
        if (not ok or k == len(safe) - 1) and start is not None:
            end = k if ok else k - 1
            runs.append((float(s[start]), float(s[end])))
            start = None
    return runs


def _distance(run, target: float) -> float:
    lo, hi = run
    return 0.0 if lo <= target <= hi else min(abs(lo - target), abs(hi - target))


def nearest_run(runs, target: float = 0.0, allowed=(-math.inf, math.inf)):
    """The run (clipped to ``allowed``) nearest to ``target``; None if none meets ``allowed``."""
    best, best_d = None, math.inf
    for lo, hi in runs:
        lo, hi = max(lo, allowed[0]), min(hi, allowed[1])
        if lo > hi:
            continue
        d = _distance((lo, hi), target)
        if d < best_d:
            best, best_d = (lo, hi), d
    return best


@dc.dataclass
class FootholdRow:
    """One footstep's constraint: lo <= d . (x_j, y_j) <= hi, and why."""

    index: int  # footstep of the horizon
    t_land: float
    direction: tuple
    lo: float
    hi: float
    reason: str


class FootholdPlanner:
    """The terrain of the pattern generator: the current height map, the previous plan's
    footsteps (the references the safe intervals are searched around), the safe intervals of
    this tick (:class:`FootholdConstraint` reads them) and the landing heights and swing apexes
    (:func:`~vbdrake.locomotion.gait.mpc_tick` asks for them).

    ``reachability``: (forward min, forward max) of a step along the walking direction, so
    that the interval chosen is one the footstep can reach from the foot before it.
    """

    def __init__(self, evaluator: FootholdEvaluator, reachability=(-0.28, 0.28),
                 lateral_separation: float = 0.2):
        self.evaluator = evaluator
        self.reach = tuple(reachability)
        self.lateral_separation = lateral_separation
        self.overshoot = 0.08  # m beyond the planned target checked by the swing apex
        self.hysteresis = 0.03  # m an interval must be nearer by to replace the last one
        self.lateral_search = 0.10  # m each side searched for the lateral safe run
        self.horizontal_delay = evaluator.params.horizontal_delay
        self.horizontal_early = evaluator.params.horizontal_early
        self.grid: HeightGrid | None = None
        self.references: dict = {}  # round(t_land, 6) -> (x, y, yaw) of the previous plan
        self.rows: list[FootholdRow] = []
        self.landings: list[dict] = []  # every landing height decided: for the metrics

    def for_tick(self, grid: HeightGrid | None, planned) -> "FootholdPlanner":
        """The planner of one tick: this one's settings with the tick's map and the previous
        plan's footsteps (a new object; this one is left as it is)."""
        tick = copy.copy(self)
        tick.grid = grid
        tick.references = {round(f.t_land, 6): (f.x, f.y, f.yaw) for f in planned}
        tick.rows, tick.landings = [], []
        return tick

    # -- the constraint set's rows -------------------------------------------------------
    def constraint_rows(self, pb) -> list[FootholdRow]:
        """Per footstep of the horizon, a safe interval along its direction: the one nearest
        to its nominal placement (the foot before it plus the commanded stride) among those
        reachable from the foot before it, keeping the previous plan's interval unless
        another is nearer by more than ``hysteresis``; with none reachable, the step is held
        level with the foot before it (it does not step into unknown or unsafe ground)."""
        self.rows = []
        if self.grid is None:
            return self.rows
        prev = np.array(pb.feet[pb.schedule.support0][:2], float)
        stride = float(pb.reference_velocity[0]) * pb.params.step_period
        for j, landing in enumerate(pb.schedule.landings):
            yaw = float(pb.landing_yaws[j])
            d = np.array([math.cos(yaw), math.sin(yaw)])
            sign = 1.0 if landing.side == "left" else -1.0
            lateral = np.array([-math.sin(yaw), math.cos(yaw)]) * sign * self.lateral_separation
            nominal = prev + lateral + stride * d
            ref = self.references.get(round(landing.t_land, 6))
            r = np.array(ref[:2], float) if ref is not None else nominal
            s_prev = float(d @ (prev - r))  # the foot before, in offsets s along d from r
            s_nom = float(d @ (nominal - r))
            allowed = (s_prev + self.reach[0], s_prev + self.reach[1])
            n = np.array([-d[1], d[0]])  # the lateral direction
            # Along the reference line first; with nothing safe on it, along lines shifted
            # sideways by up to lateral_search (a hazard beside the path).
            for shift in self._shifts():
                rs = r + shift * n
                s, safe = self.evaluator.safe_offsets(self.grid, rs[0], rs[1], yaw, d)
                runs = safe_runs(s, safe)
                run = nearest_run(runs, s_nom, allowed)
                if run is not None:
                    break
            kept = nearest_run([q for q in runs if q[0] <= 0.0 <= q[1]], s_nom, allowed)
            if kept is not None and run is not None and kept != run:
                if _distance(kept, s_nom) <= _distance(run, s_nom) + self.hysteresis:
                    run = kept
            if run is not None:
                r = rs  # the offsets are measured from the line that has the run
            if run is None:
                lo = hi = s_prev
                lat = (0.0, 0.0)
                reason = "no safe foothold within reach: level with the previous foot"
            else:
                (lo, hi), reason = run, "safe interval"
                q = r + min(max(s_nom, lo), hi) * d
                lo, hi, lat = self._safe_box(q, yaw, d, n, (lo - d @ (q - r), hi - d @ (q - r)))
                lo, hi = lo + d @ (q - r), hi + d @ (q - r)
            q = r + min(max(s_nom, lo), hi) * d  # where this step most likely goes
            base = float(d @ r)
            self.rows.append(FootholdRow(j, landing.t_land, (float(d[0]), float(d[1])),
                                         base + lo, base + hi, reason))
            c = float(n @ q)
            self.rows.append(FootholdRow(j, landing.t_land, (float(n[0]), float(n[1])),
                                         c + lat[0], c + lat[1], reason + " (lateral)"))
            prev = q
        return self.rows

    def _shifts(self):
        step = self.evaluator.params.search_step * 2
        k = int(round(self.lateral_search / step))
        return [0.0] + [sg * i * step for i in range(1, k + 1) for sg in (1.0, -1.0)]

    def _safe_box(self, q, yaw, d, n, along):
        """The lateral safe run through q (within ``lateral_search``), then the box
        ``along`` x lateral (offsets from q) shrunk towards q until its four corners are safe
        footholds too: (along lo, along hi, (lateral lo, lateral hi))."""
        s, safe = self.evaluator.safe_offsets(self.grid, q[0], q[1], yaw, n)
        keep = np.abs(s) <= self.lateral_search + 1e-9
        lat = nearest_run(safe_runs(s[keep], safe[keep]), 0.0) or (0.0, 0.0)
        a = np.array(along, float)
        b = np.array(lat, float)
        for _ in range(5):
            corners = [q + u * d + v * n for u in a for v in b]
            xs, ys = np.array(corners).T
            if all(f.safe for f in self.evaluator.evaluate(self.grid, xs, ys, np.full(4, yaw))):
                return float(a[0]), float(a[1]), (float(b[0]), float(b[1]))
            a, b = 0.5 * a, 0.5 * b
        return 0.0, 0.0, (0.0, 0.0)

    # -- heights for the gait ------------------------------------------------------------
    def landing(self, side: str, pose) -> tuple[float, float, float]:
        """(z, roll, pitch) of the ground at a landing target: the fitted plane's height at
        the sole centre and its tilt; with a foothold that is not safe, the highest known
        cell under the sole, level."""
        x, y, yaw = (float(v) for v in pose)
        if self.grid is None:
            return 0.0, 0.0, 0.0
        fh = self.evaluator.foothold(self.grid, x, y, yaw)
        z, roll, pitch = fh.z, fh.roll, fh.pitch
        if not fh.safe:
            roll = pitch = 0.0
        if not math.isfinite(z):
            local = self.evaluator.local
            c, s = math.cos(yaw), math.sin(yaw)
            h = self.grid.heights(x + c * local[:, 0] - s * local[:, 1],
                                  y + s * local[:, 0] + c * local[:, 1])
            z = float(np.nanmax(h)) if np.any(np.isfinite(h)) else 0.0
        self.landings.append({"side": side, "x": x, "y": y, "yaw": yaw, "z": z,
                              "safe": fh.safe, "reason": fh.reason, "roll": roll,
                              "pitch": pitch})
        return z, roll, pitch

    def swing_apex(self, side: str, start, z_start: float, target) -> float:
        """Fixed at lift-off: above everything the sole passes over from ``start`` to the
        planned ``target`` and ``overshoot`` beyond it (the target still moves a little
        during the swing)."""
        if self.grid is None:
            return z_start + self.evaluator.params.swing_clearance
        start = np.asarray(start, float)
        target = np.asarray(target, float)
        d = np.array([math.cos(target[2]), math.sin(target[2])])
        far = np.array([*(target[:2] + self.overshoot * d), target[2]])
        return self.evaluator.swing_apex(self.grid, start, far, z_start, z_start)


class FootholdConstraint:
    """Each footstep of the horizon inside its safe box: an interval along its walking
    direction and one across it (the rows of the :class:`FootholdPlanner` in
    ``extras["footholds"]``); no rows without a planner or a map."""

    name = "footholds"

    def matrices(self, pb):
        planner = pb.extras.get("footholds")
        rows = [] if planner is None else planner.constraint_rows(pb)
        A = np.zeros((len(rows), pb.n))
        lb, ub = np.zeros(len(rows)), np.zeros(len(rows))
        for k, r in enumerate(rows):
            A[k, pb.fx.start + r.index] = r.direction[0]
            A[k, pb.fy.start + r.index] = r.direction[1]
            lb[k], ub[k] = r.lo, r.hi
        return A, lb, ub
