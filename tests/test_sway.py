"""The least CoM path of a straight walk (vbdrake.locomotion.sway).

Oracles: the LIPM ZMP equation recomputed from the returned CoM samples against the support
of each phase; the limit in which the ZMP may sit on the walking line (the path is then the
line itself); the ordering of bounds (a narrower ZMP region cannot give a shorter path); and
the Herdt MPC's own straight walk, which satisfies the same constraints and so cannot have a
shorter CoM path than the bound.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import pytest

from vbdrake.locomotion.sway import (minimum_com_path, minimum_com_path_on_footsteps,
                                     narrowest_stance)
from vbdrake.parameters import FootGeometry, WalkingParameters
from vbdrake.planning.experiment import polyline_length
from vbdrake.scenarios import load_scenario, run_scenario
from vbdrake.locomotion.support import convex_hull, signed_distance_to_polygon, sole_polygon
from vbdrake.viz.plots import read_footsteps, read_trajectory

P = WalkingParameters()


def test_the_returned_walk_keeps_the_zmp_in_its_support():
    b = minimum_com_path(P, 0.2)
    L = 0.2 * P.step_period
    hx = 0.5 * P.foot.length - P.zmp_margin_x
    hy = 0.5 * P.foot.width - P.zmp_margin_y
    w = narrowest_stance(P)
    assert w == pytest.approx(0.2)
    feet = [np.array([0.0, -w / 2]), np.array([L, w / 2]), np.array([2 * L, -w / 2])]
    n_ss, n_step = round(P.single_support / 0.01), round(P.step_period / 0.01)
    tol = 1e-6
    for k, z in enumerate(b.zmp):
        step, phase = divmod(k, n_step)
        if phase < n_ss:
            assert np.all(np.abs(z - feet[step]) <= [hx + tol, hy + tol]), (k, z)
        else:  # between the two soles (their hull is a hexagon inside this box)
            lo = np.minimum(feet[step], feet[step + 1]) - [hx + tol, hy + tol]
            hi = np.maximum(feet[step], feet[step + 1]) + [hx + tol, hy + tol]
            assert np.all((lo <= z) & (z <= hi)), (k, z)
    # the CoM sways towards each support: right of the line in the first single support
    assert b.com[n_ss // 2, 1] < -0.01 and b.com[n_step + n_ss // 2, 1] > 0.01
    assert b.path_per_stride == pytest.approx(polyline_length(np.vstack([b.com, b.com[0] + [2 * L, 0]])))


def test_a_zmp_free_to_sit_on_the_line_gives_the_line_itself():
    # soles so wide that each covers the walking line: the CoM may go straight (ratio 1)
    wide = dc.replace(P, foot=FootGeometry(length=0.6, width=0.6), zmp_margin_x=0.0,
                      zmp_margin_y=0.0)
    b = minimum_com_path(wide, 0.2)
    assert b.ratio == pytest.approx(1.0, abs=1e-6)
    assert b.sway_peak_to_peak < 1e-4


def test_less_room_for_the_zmp_or_a_slower_walk_means_a_longer_path():
    ratios = [minimum_com_path(dc.replace(P, zmp_margin_y=m), 0.2).ratio
              for m in (0.01, 0.02, 0.04)]
    assert ratios[0] < ratios[1] < ratios[2]
    by_speed = [minimum_com_path(P, v).ratio for v in (0.3, 0.25, 0.2)]
    assert 1.0 < by_speed[0] < by_speed[1] < by_speed[2]
    # stepping in place, the CoM still crosses between the feet every step
    assert minimum_com_path(P, 1e-3).path_per_stride > 2 * 0.9 * minimum_com_path(P, 0.2).sway_peak_to_peak


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    d = tmp_path_factory.mktemp("walk")
    sc = load_scenario("walk-forward", ["duration=12", "stop_time=12"])
    run_scenario(sc, d, progress=False, plots=False)
    return read_trajectory(d / "trajectory.csv"), read_footsteps(d / "footsteps.csv")


def test_the_walking_mpc_is_not_shorter_than_the_bound(walk):
    tr, _ = walk
    t = np.asarray(tr["t"])
    # four whole strides of steady walking, from a lift-off of the gait's clock
    t0 = P.initial_double_support + 3 * P.step_period
    sel = (t >= t0) & (t <= t0 + 4 * 2 * P.step_period)
    xy = np.column_stack([tr["com_x"], tr["com_y"]])[sel]
    raw = polyline_length(xy)
    progress = abs(xy[-1, 0] - xy[0, 0])
    speed = progress / (t[sel][-1] - t[sel][0])
    assert speed == pytest.approx(0.2, rel=0.05)
    bound = minimum_com_path(P, speed)
    assert raw / progress >= bound.ratio


def test_on_a_runs_footsteps_the_least_path_keeps_the_zmp_in_their_supports(walk):
    tr, steps = walk
    fs = np.column_stack([steps["x"], steps["y"], steps["yaw"], steps["t_land"], steps["t_lift"]])
    c0 = [tr["com_x"][0], tr["com_y"][0]]
    dt, t_end = 0.01, 8.0
    least, com = minimum_com_path_on_footsteps(P, fs, c0, t_end, dt)
    assert com.shape == (round(t_end / dt) + 1, 2)
    np.testing.assert_allclose(com[0], c0)
    assert least == pytest.approx(polyline_length(com))
    ext = np.vstack([com[0], com, com[-1]])  # at rest at both ends
    zmp = com - (ext[2:] - 2 * ext[1:-1] + ext[:-2]) / dt ** 2 / (P.gravity / P.com_height)
    shrunk = FootGeometry(length=P.foot.length - 2 * P.zmp_margin_x,
                          width=P.foot.width - 2 * P.zmp_margin_y)
    for k, z in enumerate(zmp):
        t = k * dt
        down = [f for f in fs if f[3] <= t + 1e-9 and not f[4] <= t + 1e-9]
        hull = convex_hull(np.vstack([sole_polygon(f[0], f[1], f[2], shrunk) for f in down]))
        assert signed_distance_to_polygon(z, hull) >= -1e-8, (t, z)
    # the MPC walked the same footsteps with its ZMP in the same supports: not shorter
    t = np.asarray(tr["t"])
    sel = t <= t_end + 1e-9
    assert polyline_length(np.column_stack([tr["com_x"], tr["com_y"]])[sel]) >= least
