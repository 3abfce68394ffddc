"""Footholds on a height map, the swing over terrain and the generator's footstep choice."""

import math

import numpy as np
import pytest

from vbdrake.locomotion.constraints import FootstepReachabilityConstraint, ZmpSupportConstraint
from vbdrake.locomotion.footholds import (
    FootholdConstraint,
    FootholdEvaluator,
    FootholdParameters,
    FootholdPlanner,
    nearest_run,
    safe_runs,
)
from vbdrake.locomotion.gait import (
    evaluate,
    initial_state,
    mpc_tick,
    smoothstep,
    support_height,
    terrain_swing_height,
)
from vbdrake.locomotion.mpc import HerdtMpc
from vbdrake.parameters import FootGeometry, WalkingParameters
from vbdrake.perception.heightmap import HeightGrid

FOOT = FootGeometry()


def board_grid(x0=1.0, depth=0.5, height=0.05, unknown_from=None, cell=0.02):
    g = HeightGrid.flat((-0.6, 3.5), (-1.0, 1.0), cell)
    X, _ = np.meshgrid(g.x, g.y)
    z = g.z.copy()
    z[(X >= x0) & (X <= x0 + depth)] = height
    if unknown_from is not None:
        z[X >= unknown_from] = np.nan
    return HeightGrid(g.x, g.y, z)


def test_height_grid_takes_the_nearest_cell_and_is_unknown_off_the_grid():
    g = HeightGrid(np.array([0.0, 0.1, 0.2]), np.array([0.0, 0.1]),
                   np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]))
    assert g.heights(0.04, 0.0) == 1.0
    assert g.heights(0.06, 0.09) == 5.0
    assert np.isnan(g.heights(0.5, 0.0)) and np.isnan(g.heights(0.0, -0.2))
    with pytest.raises(ValueError):
        HeightGrid(np.arange(3), np.arange(2), np.zeros((3, 2)))


def test_flat_ground_is_safe_at_its_height():
    fh = FootholdEvaluator().foothold(HeightGrid.flat((-1, 1), (-1, 1), z=0.07), 0.1, -0.2, 0.4)
    assert fh.safe and fh.z == pytest.approx(0.07) and fh.spread == pytest.approx(0.0, abs=1e-12)
    assert fh.roll == pytest.approx(0.0, abs=1e-12) and fh.pitch == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("slope_x, slope_y", [(0.05, 0.0), (0.0, -0.08), (0.06, 0.04)])
def test_a_plane_gives_its_tilt_and_the_height_at_the_sole_centre(slope_x, slope_y):
    g = HeightGrid.flat((-1, 1), (-1, 1), 0.01)
    X, Y = np.meshgrid(g.x, g.y)
    g = HeightGrid(g.x, g.y, 0.02 + slope_x * X + slope_y * Y)
    x, y = 0.105, -0.055  # on cell centres: nearest-cell lookup is then exact
    fh = FootholdEvaluator(params=FootholdParameters(sample_spacing=0.01)).foothold(g, x, y, 0.0)
    assert fh.z == pytest.approx(0.02 + slope_x * x + slope_y * y, abs=1e-9)
    assert fh.pitch == pytest.approx(-math.atan(slope_x), abs=1e-9)  # toe up: negative pitch
    assert fh.roll == pytest.approx(math.atan(slope_y), abs=1e-9)
    assert fh.safe


def test_a_sole_across_an_edge_or_on_unknown_ground_is_unsafe():
    ev = FootholdEvaluator()
    g = board_grid(unknown_from=2.0)
    on_edge = ev.foothold(g, 1.0, 0.0, 0.0)
    assert not on_edge.safe and "edge" in on_edge.reason
    unknown = ev.foothold(g, 2.0, 0.0, 0.0)
    assert not unknown.safe and unknown.unknown > 0
    on_board = ev.foothold(g, 1.25, 0.0, 0.0)
    assert on_board.safe and on_board.z == pytest.approx(0.05)


def test_safe_interval_on_a_board_is_the_board_less_the_sole_and_its_margins():
    p = FootholdParameters()
    ev = FootholdEvaluator(params=p)
    x0, depth = 1.0, 0.5
    s, safe = ev.safe_offsets(board_grid(x0, depth), 1.25, 0.0, 0.0)
    runs = safe_runs(s, safe)
    on_board = nearest_run(runs, 0.0)
    half = FOOT.length / 2 + p.edge_margin
    # The sole centre may go from the back edge + half to the front edge - half, to within
    # one map cell (the lookup's resolution) and one search step.
    tol = 0.02 + p.search_step
    assert 1.25 + on_board[0] == pytest.approx(x0 + half, abs=tol)
    assert 1.25 + on_board[1] == pytest.approx(x0 + depth - half, abs=tol)


def test_runs_and_the_nearest_reachable_one():
    s = np.arange(0.0, 1.0, 0.1)
    safe = np.array([1, 1, 0, 0, 1, 1, 1, 0, 1, 1], bool)
    runs = safe_runs(s, safe)
    assert [tuple(round(v, 6) for v in r) for r in runs] == [(0.0, 0.1), (0.4, 0.6), (0.8, 0.9)]
    assert nearest_run(runs, 0.3) == pytest.approx((0.4, 0.6))
    assert nearest_run(runs, 0.3, allowed=(-1.0, 0.15)) == pytest.approx((0.0, 0.1))
    assert nearest_run(runs, 0.3, allowed=(0.65, 0.7)) is None


def test_swing_apex_clears_the_highest_cell_on_the_way():
    p = FootholdParameters()
    ev = FootholdEvaluator(params=p)
    g = board_grid(1.0, 0.5, 0.05)
    assert ev.swing_apex(g, (0.5, 0.0, 0.0), (0.7, 0.0, 0.0), 0.0, 0.0) == pytest.approx(p.swing_clearance)
    assert ev.swing_apex(g, (0.85, 0.0, 0.0), (1.2, 0.0, 0.0), 0.0, 0.05) == pytest.approx(0.05 + p.swing_clearance)


def test_terrain_swing_profile_is_c2_at_rest_at_both_ends_and_level_at_the_apex():
    D, z0, z1, apex = 0.7, 0.0, 0.08, 0.14
    taus = np.linspace(0.0, D, 7001)
    z, dz, ddz = np.array([terrain_swing_height(t, D, z0, z1, apex) for t in taus]).T
    assert z[0] == pytest.approx(z0) and z[-1] == pytest.approx(z1)
    assert dz[0] == pytest.approx(0.0) and dz[-1] == pytest.approx(0.0, abs=1e-12)
    assert ddz[0] == pytest.approx(0.0) and ddz[-1] == pytest.approx(0.0, abs=1e-12)
    assert np.max(z) == pytest.approx(apex) and z[len(z) // 2] == pytest.approx(apex)
    h = taus[1] - taus[0]
    assert np.max(np.abs(np.gradient(z, h) - dz)) < 1e-3  # dz is the derivative of z
    assert np.max(np.abs(np.gradient(dz, h) - ddz)) < 0.1  # ddz of dz, no jump anywhere
    assert smoothstep(0.5)[0] == pytest.approx(0.5)


def walk_over(grid, seconds=12.0, v=0.2):
    """The generator's decisions on a known map, open loop (no plant)."""
    p = WalkingParameters()
    planner = FootholdPlanner(FootholdEvaluator(p.foot), (min(p.reachability_x), max(p.reachability_x)),
                              p.foot.lateral_separation)
    mpc = HerdtMpc(p, constraint_sets=[ZmpSupportConstraint(), FootstepReachabilityConstraint(),
                                       FootholdConstraint()])
    st = initial_state(p)
    T = p.sampling_period
    for k in range(int(round(seconds / T))):
        tick = planner.for_tick(grid, st.planned)
        mpc_tick(st, mpc, k * T, [v, 0.0, 0.0], None, None, {"footholds": tick},
                 terrain=tick)
    return st, p, planner


def test_generator_steps_onto_and_off_a_board_never_on_an_edge():
    grid = board_grid(1.0, 0.5, 0.05)
    st, p, planner = walk_over(grid, 14.0)
    ev = FootholdEvaluator(p.foot)
    landed = [f for f in st.placed if f.t_land > 0]
    assert st.qp_failures == 0
    for f in landed:  # every landing safe, at the map's height there
        fh = ev.foothold(grid, f.x, f.y, f.yaw)
        assert fh.safe, (f, fh.reason)
        assert f.z == pytest.approx(fh.z, abs=1e-9)
    assert any(f.z == pytest.approx(0.05) for f in landed)  # it stood on the board
    assert max(f.x for f in landed) > 1.5 + FOOT.length / 2  # and went past it
    # The CoM height reference follows the support foot: com_height above the board there.
    t_board = next(f.t_land for f in landed if f.z > 0.04)
    r = evaluate(st, p, st.plan_t0)
    assert np.isfinite(r.com[2])
    z_end = support_height(st, t_board + p.step_period)[0]
    assert z_end == pytest.approx(0.05, abs=1e-9) or z_end == pytest.approx(0.0, abs=1e-9)


def test_generator_stops_at_the_edge_of_the_known_map():
    grid = board_grid(1.0, 0.5, 0.0, unknown_from=1.2)  # flat, unknown from x = 1.2
    st, p, _ = walk_over(grid, 12.0)
    ev = FootholdEvaluator(p.foot)
    assert st.qp_failures == 0
    for f in st.placed:
        assert ev.foothold(grid, f.x, f.y, f.yaw).safe
    assert max(f.x for f in st.placed) < 1.2 - FOOT.length / 2  # never onto unknown cells


def test_landings_on_a_slope_take_its_height_and_tilt():
    g = HeightGrid.flat((-0.6, 3.5), (-1.0, 1.0), 0.01)
    X, _ = np.meshgrid(g.x, g.y)
    slope = 0.05
    grid = HeightGrid(g.x, g.y, slope * np.maximum(X - 0.6, 0.0))  # flat, then up 5 %
    st, p, _ = walk_over(grid, 8.0)
    on_slope = [f for f in st.placed if f.t_land > 0 and f.x - p.foot.length / 2 > 0.65]
    assert len(on_slope) >= 2 and st.qp_failures == 0
    for f in on_slope:
        assert f.z == pytest.approx(slope * (f.x - 0.6), abs=0.006)  # the map's cells: 1 cm
        assert f.pitch == pytest.approx(-math.atan(slope), abs=0.01)  # toe up
        assert abs(f.roll) < 0.01
    r = evaluate(st, p, st.plan_t0)  # the references carry the stance sole's tilt
    for side in ("left", "right"):
        last = [f for f in st.placed if f.side == side][-1]
        if st.swing is None or st.swing.side != side:
            assert r.tilts[side] == pytest.approx((last.roll, last.pitch))


def test_fill_unknown_fills_only_unknown_cells_inside_the_polygon():
    g = HeightGrid.flat((0.0, 1.0), (0.0, 1.0), 0.1, z=np.nan)
    g.z[5, 5] = 0.3  # a known cell inside stays as it is
    square = np.array([[0.72, 0.72], [0.28, 0.72], [0.28, 0.28], [0.72, 0.28]])  # ccw
    f = g.fill_unknown(square, 0.1)
    X, Y = np.meshgrid(g.x, g.y)
    inside = (X > 0.28) & (X < 0.72) & (Y > 0.28) & (Y < 0.72)
    assert np.all(f.z[inside & ~((X == g.x[5]) & (Y == g.y[5]))] == 0.1)
    assert f.z[5, 5] == 0.3
    assert np.all(np.isnan(f.z[~inside]))
    assert np.isnan(g.z[3, 3])  # the original is unchanged


def test_a_hazard_beside_the_path_moves_the_feet_sideways_off_its_edge():
    g = HeightGrid.flat((-0.6, 3.5), (-1.0, 1.0), 0.01)
    X, Y = np.meshgrid(g.x, g.y)
    z = np.where((X > 0.8) & (X < 2.5) & (Y > 0.16), 0.10, 0.0)  # a 10 cm ledge on the left
    grid = HeightGrid(g.x, g.y, z)
    st, p, _ = walk_over(grid, 12.0)
    ev = FootholdEvaluator(p.foot)
    assert st.qp_failures == 0
    landed = [f for f in st.placed if f.t_land > 0]
    for f in landed:
        assert ev.foothold(grid, f.x, f.y, f.yaw).safe, f
    # The left foot's nominal place (0.1 m left of the path) has the ledge's edge under its
    # sole; it walked past the ledge's start beside it, on the floor.
    beside = [f for f in landed if f.side == "left" and 0.9 < f.x < 2.4]
    assert beside and all(f.z == pytest.approx(0.0, abs=1e-9) for f in beside)
    assert max(f.x for f in landed) > 2.0
