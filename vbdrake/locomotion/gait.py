"""The walking pattern generator's state and logic, with no Drake system around it.

:class:`GeneratorState` is plain data (it lives in the LeafSystem's abstract state and is
deep-copied by Drake); :func:`mpc_tick` advances it at a sample time with the
:class:`~vbdrake.locomotion.mpc.HerdtMpc` workspace; :func:`evaluate` gives every reference
at any time between two samples (jerk held piecewise constant).
"""

from __future__ import annotations

import copy
import dataclasses as dc
import math
from collections.abc import Sequence

import numpy as np

from vbdrake.locomotion.mpc import HerdtMpc, MpcSolution
from vbdrake.locomotion.timing import LEFT, RIGHT, GaitSchedule, other_side
from vbdrake.parameters import WalkingParameters

EPS = 1e-9


class History(Sequence):
    """An append-only sequence whose copy costs the same however long it grows.

    The generator's state is copied at every tick (Drake clones an abstract state by deep copy,
    and the update works on a copy), and a run's history (every footstep placed, every solve
    time) grows with its length: as a list, the per-tick cost grew with the run and the whole
    run with its square. Here the items are kept in frozen chunks (tuples, shared by every
    copy: nothing changes them) and a short tail (copied); a deep copy copies the tail only.
    Items must not be changed in place once appended (a :class:`Footstep` is frozen);
    :meth:`replace` swaps one, copying its chunk if it is frozen already.
    """

    CHUNK = 16

    __slots__ = ("_chunks", "_tail", "_frozen")

    def __init__(self, items=()):
        self._chunks = ()  # tuples of CHUNK items each
        self._frozen = 0  # items in the chunks
        self._tail = list(items)
        self._spill()

    def _spill(self):
        while len(self._tail) >= 2 * self.CHUNK:  # keep at least CHUNK items in the tail
            self._chunks = self._chunks + (tuple(self._tail[:self.CHUNK]),)
            self._frozen += self.CHUNK
            del self._tail[:self.CHUNK]

    def append(self, item) -> None:
        self._tail.append(item)
        self._spill()

    def __len__(self) -> int:
        return self._frozen + len(self._tail)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        n = len(self)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError("History index out of range")
        if i >= self._frozen:
            return self._tail[i - self._frozen]
        return self._chunks[i // self.CHUNK][i % self.CHUNK]

    def __iter__(self):
        for chunk in self._chunks:
            yield from chunk
        yield from self._tail

    def __reversed__(self):
        yield from reversed(self._tail)
        for chunk in reversed(self._chunks):
            yield from reversed(chunk)

    def replace(self, i: int, item) -> None:
        """Put ``item`` at index ``i`` (negative from the end)."""
        n = len(self)
        i = i + n if i < 0 else i
        if i >= self._frozen:
            self._tail[i - self._frozen] = item
            return
        c, k = divmod(i, self.CHUNK)
        chunk = list(self._chunks[c])
        chunk[k] = item
        self._chunks = self._chunks[:c] + (tuple(chunk),) + self._chunks[c + 1:]

    def __eq__(self, other) -> bool:
        return isinstance(other, Sequence) and len(self) == len(other) and all(
            a == b for a, b in zip(self, other))

    def __repr__(self) -> str:
        return f"History({list(self)!r})"

    def __deepcopy__(self, memo):
        out = History.__new__(History)
        out._chunks, out._frozen = self._chunks, self._frozen  # immutable: shared
        out._tail = copy.deepcopy(self._tail, memo)
        return out

    def __reduce__(self):  # pickling (a campaign's worker sends metrics, not states; still)
        return History, (list(self),)


@dc.dataclass(frozen=True)
class Footstep:
    """One foot placement: where a foot landed (or stood at t = 0) and when it lifted."""

    side: str
    x: float
    y: float
    yaw: float
    t_land: float
    t_lift: float = math.nan
    z: float = 0.0
    roll: float = 0.0  # the sole's tilt on the ground it landed on (about its x, then y)
    pitch: float = 0.0

    def __deepcopy__(self, memo):  # frozen, its fields numbers and a str: shared, not copied
        return self


@dc.dataclass
class FootstepPlan:
    """The typed value of the generator's ``footsteps`` port."""

    placed: list  # Footstep history, the two initial feet first
    planned: list  # future Footstep targets of the current horizon (t_lift = planned lift)
    swing: tuple | None = None  # (side, t_lift, t_land, lift pose (x, y, yaw), landing target)


def quintic(p0, v0, a0, pf, duration):
    """Coefficients (6, k) of the quintic from (p0, v0, a0) to (pf, 0, 0) in ``duration``."""
    p0, v0, a0, pf = (np.atleast_1d(np.asarray(v, float)) for v in (p0, v0, a0, pf))
    T = max(duration, 1e-6)
    h = pf - p0 - v0 * T - 0.5 * a0 * T * T
    # The end conditions (position pf, zero velocity and acceleration at T) fix c3, c4, c5.
    M = np.array([[T**3, T**4, T**5], [3 * T**2, 4 * T**3, 5 * T**4], [6 * T, 12 * T**2, 20 * T**3]])
    rhs = np.vstack([h, -v0 - a0 * T, -a0])
    c345 = np.linalg.solve(M, rhs)
    return np.vstack([p0, v0, 0.5 * a0, c345])


def eval_poly(coef, tau):
    """Value, first and second derivative of sum_i coef[i] tau^i (coef (6, k))."""
    tau = max(tau, 0.0)
    t2 = tau * tau
    t3 = t2 * tau
    r = np.array([[1.0, tau, t2, t3, t3 * tau, t3 * t2],  # one product for all three
                  [0.0, 1.0, 2 * tau, 3 * t2, 4 * t3, 5 * t3 * tau],
                  [0.0, 0.0, 2.0, 6 * tau, 12 * t2, 20 * t3]]) @ coef
    return r[0], r[1], r[2]


def swing_height(tau: float, duration: float, apex: float):
    """Apex-normalized 64 s^3 (1-s)^3 lift profile: zero velocity and acceleration at both ends."""
    s = min(max(tau / duration, 0.0), 1.0)
    z = apex * 64 * s**3 * (1 - s) ** 3
    dz = apex * 64 * (3 * s**2 * (1 - s) ** 3 - 3 * s**3 * (1 - s) ** 2) / duration
    ddz = apex * 64 * (6 * s * (1 - s) ** 3 - 18 * s**2 * (1 - s) ** 2 + 6 * s**3 * (1 - s)) / duration**2
    return z, dz, ddz


def smoothstep(u: float):
    """10u^3 - 15u^4 + 6u^5 on [0, 1] and its first two derivatives (zero at both ends)."""
    u = min(max(u, 0.0), 1.0)
    return (u**3 * (10 - 15 * u + 6 * u * u), 30 * u * u * (1 - u) ** 2,
            60 * u * (1 - u) * (1 - 2 * u))


SWING_RISE = 0.35  # fraction of the swing spent rising to the apex (and descending from it)


def terrain_swing_height(tau: float, duration: float, z_start: float, z_land: float,
                         apex: float, rise: float = SWING_RISE):
    """Swing height over terrain: up from ``z_start`` to ``apex`` in the first ``rise`` of the
    swing, level, down to ``z_land`` in the last ``rise``; C2, at rest at both ends. The foot
    is high before it has moved far forward and stays high until it is over its landing."""
    s = min(max(tau / duration, 0.0), 1.0)
    T = rise * duration
    if s <= 0.5:
        f, df, ddf = smoothstep(tau / T)
        return z_start + (apex - z_start) * f, (apex - z_start) * df / T, (apex - z_start) * ddf / T**2
    f, df, ddf = smoothstep((duration - tau) / T)
    return z_land + (apex - z_land) * f, -(apex - z_land) * df / T, (apex - z_land) * ddf / T**2


@dc.dataclass
class SwingPlan:
    side: str
    t_lift: float
    t_land: float
    start: tuple  # (x, y, yaw) at lift-off
    target: tuple  # (x, y, yaw) landing target
    t_poly: float  # time the polynomial starts
    coef: np.ndarray  # (6, 3) quintic for (x, y, yaw)
    frozen: bool = False
    z_start: float = 0.0  # ground height at lift-off
    z_land: float = 0.0  # ground height at the landing target
    tilt_start: tuple = (0.0, 0.0)  # (roll, pitch) of the ground at lift-off and at landing
    tilt_land: tuple = (0.0, 0.0)
    apex: float | None = None  # sole height to pass at (terrain); None: flat, step_height
    # Over terrain the foot moves forward only between (t_lift + delay, t_land - early): it
    # rises before it moves towards an obstacle and is over its landing before it descends.
    horizontal_delay: float = 0.0
    horizontal_early: float = 0.0

    def window(self) -> tuple[float, float]:
        """(start, end) of the horizontal motion."""
        return self.t_lift + self.horizontal_delay, self.t_land - self.horizontal_early

    def horizontal(self, t: float):
        """(x, y, yaw) of the quintic and its two derivatives at t (at rest outside it)."""
        t1 = self.window()[1]
        p, v, a = eval_poly(self.coef, min(t, t1) - self.t_poly)
        if t >= t1 or t < self.t_poly:
            v, a = np.zeros(3), np.zeros(3)
        return p, v, a

    def evaluate(self, t: float, apex: float):
        p, v, a = self.horizontal(t)
        duration = self.t_land - self.t_lift
        if self.apex is None:
            z, dz, ddz = swing_height(t - self.t_lift, duration, apex)
            z += self.z_start
        else:
            z, dz, ddz = terrain_swing_height(t - self.t_lift, duration, self.z_start,
                                              self.z_land, self.apex)
        return p, v, a, (z, dz, ddz)


@dc.dataclass
class GeneratorState:
    schedule: GaitSchedule
    feet: dict  # side -> (x, y, yaw) on the ground
    plan_t0: float
    c_hat_x: np.ndarray
    c_hat_y: np.ndarray
    theta_hat: np.ndarray
    jerk_x: np.ndarray  # the full horizon of the last good plan (for the fallback)
    jerk_y: np.ndarray
    yaw_jerk: np.ndarray
    swing: SwingPlan | None = None
    planned: list = dc.field(default_factory=list)
    placed: History = dc.field(default_factory=History)  # every Footstep, the initial feet first
    solves: int = 0
    qp_failures: int = 0
    solve_ms: History = dc.field(default_factory=History)
    last_status: str = ""
    # What the generator's pieces remember (piece name -> its memory: the servo's Theta^0 and
    # convergence, ...), and since when each piece is active (name -> t, None while off).
    memory: dict = dc.field(default_factory=dict)
    active_since: dict = dc.field(default_factory=dict)
    relaxed_ticks: History = dc.field(default_factory=History)  # ticks solved without the soft sets
    last_weights: dict = dc.field(default_factory=dict)  # the pieces' term weights of the last tick
    heights: dict = dc.field(default_factory=lambda: {"left": 0.0, "right": 0.0})  # ground z
    tilts: dict = dc.field(default_factory=lambda: {"left": (0.0, 0.0), "right": (0.0, 0.0)})
    # The support height the CoM height is relative to (thesis ch. 6: the cart-table model
    # on the support foot): a smooth ramp (z_from, z_to, t_start, duration) begun at each
    # landing towards the new support foot's ground height.
    support_z: tuple = (0.0, 0.0, 0.0, 1.0)


def support_height(st: GeneratorState, t: float):
    """The support height at t, and its first two time derivatives."""
    z0, z1, t0, dur = st.support_z
    f, df, ddf = smoothstep((t - t0) / dur)
    return z0 + (z1 - z0) * f, (z1 - z0) * df / dur, (z1 - z0) * ddf / dur**2


def initial_state(params: WalkingParameters, com_xy=(0.0, 0.0), yaw: float = 0.0) -> GeneratorState:
    """Standing in double support, the CoM over the middle of the feet (a consistent start)."""
    half = 0.5 * params.foot.lateral_separation
    c, s = math.cos(yaw), math.sin(yaw)
    x0, y0 = com_xy
    feet = {LEFT: (x0 - s * half, y0 + c * half, yaw), RIGHT: (x0 + s * half, y0 - c * half, yaw)}
    N = params.horizon
    placed = History(Footstep(side, *feet[side], t_land=0.0) for side in (LEFT, RIGHT))
    return GeneratorState(GaitSchedule(params), feet, 0.0, np.array([x0, 0.0, 0.0]),
                          np.array([y0, 0.0, 0.0]), np.array([yaw, 0.0, 0.0]), np.zeros(N),
                          np.zeros(N), np.zeros(N), placed=placed)


def plan_state_at(st: GeneratorState, t: float):
    """(c_hat_x, c_hat_y, theta_hat) of the current plan at t (first jerk held)."""
    dt = t - st.plan_t0
    # This runs at every output evaluation: integrate_jerk on plain floats.
    return (_integrate_jerk(st.c_hat_x, st.jerk_x[0], dt),
            _integrate_jerk(st.c_hat_y, st.jerk_y[0], dt),
            _integrate_jerk(st.theta_hat, st.yaw_jerk[0], dt))


def _integrate_jerk(state, jerk, dt: float) -> np.ndarray:
    """cart_table.integrate_jerk of a (3,) state, its formulas on plain floats."""
    c, cd, cdd = np.asarray(state, dtype=float).tolist()
    j = float(jerk)
    return np.array([c + cd * dt + cdd * dt * dt / 2.0 + j * dt**3 / 6.0,
                     cd + cdd * dt + j * dt * dt / 2.0, cdd + j * dt])


def mpc_tick(st: GeneratorState, mpc: HerdtMpc, t: float, reference_velocity, measured=None,
             yaw_target=None, extras=None, walk: bool | None = None,
             lateral_hint: float | None = None, terrain=None, weights=None, flags=None,
             inactive=frozenset()) -> MpcSolution | None:
    """Advance the generator to the sample time t and solve the MPC from there.

    ``walk``: walk (True) or stop in double support (False); None (the default) walks while
    the reference velocity is non-zero. The visual servo walks with a zero velocity reference.
    ``lateral_hint``: the sign of the intended lateral motion when the reference does not
    show it (the servo's first-order direction); it picks the first swing foot.
    ``measured``: ((x, y), (xd, yd)), the measured CoM position and velocity (closed loop),
    or None to continue the plan. The initial acceleration is the one the ZMP applied now
    implies, c_ddot = (g / c_z)(c - z) (eq. 3.5): the ZMP stays continuous from tick to tick
    and a push shows up where it physically acts, in the CoM position and velocity.
    ``terrain``: None (flat ground at z = 0) or a
    :class:`~vbdrake.locomotion.footholds.FootholdPlanner`-like object with
    ``landing(side, pose) -> (z, roll, pitch)`` (the ground's height and tilt at a landing
    target (x, y, yaw)), ``swing_apex(side, start, z_start, target) -> z`` (the height the
    sole passes at, fixed at lift-off), and ``horizontal_delay`` and ``horizontal_early`` (s:
    the swing's forward motion starts that late and ends that early).
    """
    p = mpc.params
    ref = np.asarray(reference_velocity, float)
    if not np.all(np.isfinite(ref)) or ref.shape != (3,):
        raise ValueError(f"reference_velocity must be 3 finite numbers, got {ref!r}")
    cx, cy, th = plan_state_at(st, t)
    if measured is not None:
        pos, vel = np.asarray(measured[0], float), np.asarray(measured[1], float)
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))):
            raise ValueError(f"measured CoM state must be finite, got {pos!r}, {vel!r}")
        h_g = p.com_height / p.gravity
        z = np.array([cx[0] - h_g * cx[2], cy[0] - h_g * cy[2]])  # the ZMP applied now
        acc = (pos - z) / h_g
        cx = np.array([pos[0], vel[0], acc[0]])
        cy = np.array([pos[1], vel[1], acc[1]])

    # Land the swing foot whose time has come.
    if st.swing is not None and t >= st.swing.t_land - EPS:
        side = st.swing.side
        st.feet[side] = tuple(float(v) for v in st.swing.target)
        st.heights[side] = float(st.swing.z_land)
        st.tilts[side] = tuple(float(v) for v in st.swing.tilt_land)
        st.placed.append(Footstep(side, *st.feet[side], t_land=st.swing.t_land,
                                  z=st.heights[side], roll=st.tilts[side][0],
                                  pitch=st.tilts[side][1]))
        z_now = support_height(st, t)[0]
        st.support_z = (z_now, st.heights[side], t, p.double_support + p.single_support)
        st.swing = None

    stop = (float(np.max(np.abs(ref))) < p.stop_velocity_threshold) if walk is None else not walk
    lat = ref[1] if lateral_hint is None else lateral_hint
    start_side = RIGHT if (lat > 1e-6 or (abs(lat) <= 1e-6 and ref[2] > 1e-6)) else LEFT
    st.schedule.update(t, stop, start_side)

    # Lift the swing foot at the start of a single support.
    phase, support_side, _, _ = st.schedule.phase_at(t)
    if phase == "single" and st.swing is None:
        side = other_side(support_side)
        c = st.schedule.cycle_at(t)
        for k in range(len(st.placed) - 1, -1, -1):  # that foot's last placement lifts now
            if st.placed[k].side == side:
                st.placed.replace(k, dc.replace(st.placed[k], t_lift=t))
                break
        start = st.feet[side]
        z0 = st.heights[side]
        apex, delay, early = None, 0.0, 0.0
        if terrain is not None:  # over the ground to the last plan's landing of this foot
            guess = next(((f.x, f.y, f.yaw) for f in st.planned if f.side == side), start)
            apex = terrain.swing_apex(side, start, z0, guess)
            delay, early = terrain.horizontal_delay, terrain.horizontal_early
        st.swing = SwingPlan(side, t, st.schedule.t_land(c), start, start, t + delay,
                             quintic(start, np.zeros(3), np.zeros(3), start, 1.0),
                             z_start=z0, z_land=z0, apex=apex, horizontal_delay=delay,
                             horizontal_early=early, tilt_start=st.tilts[side],
                             tilt_land=st.tilts[side])

    horizon = st.schedule.horizon(t, mpc.n_footsteps)
    sol = mpc.solve(t, cx, cy, th, st.feet, horizon, ref, yaw_target, extras, weights, flags,
                    inactive)
    st.solves += 1
    if sol.relaxed:
        st.relaxed_ticks.append(float(t))
    st.solve_ms.append(sol.solve_ms)
    st.last_status = sol.status
    if sol.success:
        st.jerk_x, st.jerk_y, st.yaw_jerk = sol.jerk_x, sol.jerk_y, sol.yaw_jerk
        st.planned = [Footstep(side, x, y, yaw, t_land=tl, t_lift=tf)
                      for side, x, y, yaw, tf, tl in sol.footsteps]
    else:
        # Flagged fallback: keep the last good plan, shifted by one sample.
        st.qp_failures += 1
        st.jerk_x = np.r_[st.jerk_x[1:], 0.0]
        st.jerk_y = np.r_[st.jerk_y[1:], 0.0]
        st.yaw_jerk = np.r_[st.yaw_jerk[1:], 0.0]
    st.plan_t0, st.c_hat_x, st.c_hat_y, st.theta_hat = t, cx, cy, th

    # Retarget the swing foot unless its landing is frozen.
    sw = st.swing
    if sw is not None and st.planned and st.planned[0].side == sw.side:
        if t < sw.t_land - p.landing_freeze + EPS and sol.success:
            target = (st.planned[0].x, st.planned[0].y, st.planned[0].yaw)
            pos, vel, acc = sw.horizontal(t)
            if t <= sw.t_lift + EPS:
                pos, vel, acc = np.array(sw.start, float), np.zeros(3), np.zeros(3)
            z_land, tilt = sw.z_land, sw.tilt_land
            if terrain is not None:
                z_land, *tilt = terrain.landing(sw.side, target)
            t0, t1 = sw.window()
            t0 = max(t, t0)
            st.swing = dc.replace(sw, target=target, t_poly=t0, z_land=z_land, tilt_land=tuple(tilt),
                                  coef=quintic(pos, vel, acc, np.array(target), t1 - t0))
    return sol


@dc.dataclass
class References:
    com: np.ndarray  # (9,) position (z at com_height), velocity, acceleration
    zmp: np.ndarray  # (2,)
    yaw: np.ndarray  # (3,) trunk yaw, rate, acceleration
    phase: str
    support_side: str | None
    time_in_phase: float
    phase_duration: float
    feet: dict  # side -> (x, y, z, yaw)
    swing: tuple | None  # (side, pos (4), vel (4), acc (4)) with [x, y, z, yaw]
    tilts: dict | None = None  # side -> (roll, pitch) of the sole: its ground's, or turning
    # from the lift-off ground's to the landing ground's over the middle of the swing


def evaluate(st: GeneratorState, params: WalkingParameters, t: float) -> References:
    """All references at time t >= plan_t0 (between two samples)."""
    cx, cy, th = plan_state_at(st, t)
    h = params.com_height
    zs, dzs, ddzs = support_height(st, t)
    com = np.array([cx[0], cy[0], h + zs, cx[1], cy[1], dzs, cx[2], cy[2], ddzs])
    zmp = np.array([cx[0] - h / params.gravity * cx[2], cy[0] - h / params.gravity * cy[2]])
    phase, side, tau, dur = st.schedule.phase_at(t)
    feet = {s: (f[0], f[1], st.heights[s], f[2]) for s, f in st.feet.items()}
    tilts = dict(st.tilts)
    swing = None
    if st.swing is not None and t < st.swing.t_land + EPS:
        sw = st.swing
        p, v, a, (z, dz, ddz) = sw.evaluate(t, params.step_height)
        feet[sw.side] = (p[0], p[1], z, p[2])
        if sw.tilt_start != sw.tilt_land:
            f = smoothstep(((t - sw.t_lift) / (sw.t_land - sw.t_lift) - 0.2) / 0.6)[0]
            tilts[sw.side] = tuple(a0 + f * (a1 - a0) for a0, a1 in zip(sw.tilt_start, sw.tilt_land))
        swing = (sw.side, np.array([p[0], p[1], z, p[2]]), np.array([v[0], v[1], dz, v[2]]),
                 np.array([a[0], a[1], ddz, a[2]]))
    elif phase == "single":
        # The lift-off instant itself, read before that sample's update has made the swing
        # plan (Drake evaluates outputs at t_k before the event at t_k): the foot is at rest.
        other = "right" if side == "left" else "left"
        f = feet[other]
        swing = (other, np.array(f, float), np.zeros(4), np.zeros(4))
    return References(com, zmp, np.asarray(th, float), phase, side, tau, dur, feet, swing, tilts)
