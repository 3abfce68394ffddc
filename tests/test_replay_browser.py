"""The replay in a real browser: a run's ``replay.html`` opened in headless Chromium, its
screenshots checked with numpy.

``replay.html`` is Meshcat's StaticHtml: the scene, the camera (``frame_walk``) and the
recorded animation, which plays by itself once when the page opens (``set_animation`` with
``play: true``, clamped at its last frame). Chromium's ``--virtual-time-budget=MS`` runs the
page's clock for MS virtual milliseconds before the screenshot, so a short budget shows the
start of the walk and one past the recording's length its last frame. WebGL renders in
software (SwiftShader): the flags ``--use-angle=swiftshader --enable-unsafe-swiftshader``
(the automatic fallback to it is deprecated). A window of 800 x 600 keeps a screenshot to a
few seconds on 2 cores (1280 x 960 takes 10-60 s: every animation frame is rendered).

For each robot, at both times: the page is drawn (not uniform); the robot's own colours are
where the camera projects the robot (the reduced robot: its feet, the footsteps the MPC
places, ``LEFT_RGBA`` blue and ``RIGHT_RGBA`` red of vbdrake/viz/meshcat_walking.py; the
humanoid: its pelvis, the illustration geometry's blue); the robot (every pixel that is not the
background) is inside the frame, off its edges; and the recording plays: the two screenshots
differ where the robot moved, by the displacement the camera projects, and nowhere else. The
humanoid's replay, recorded in the Meshcat the reduced robot's run used before, shows the
humanoid only. The screenshots stay in the test's tmp folder (their paths printed; ``-s``).

Without Chromium (Debian's ``chromium``) the tests skip; CI installs it (.ci/run).
"""

from __future__ import annotations

import csv
import shutil
import subprocess
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest
from matplotlib.colors import rgb_to_hsv
from scipy import ndimage

from vbdrake.viz.meshcat_walking import LEFT_RGBA, MESHCAT_FOV_DEG, RIGHT_RGBA, frame_walk

CHROMIUM = shutil.which("chromium")
pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed: apt-get install chromium"),
]

W, H = 800, 600  # the browser window (the screenshot's size)
FLAGS = [
    "--headless=new", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox",
    "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", f"--window-size={W},{H}",
]
TOP_BAND = 24  # px: Meshcat's "Open Controls" bar along the top right
PELVIS_RGB = (0.16, 0.3, 0.62)  # the humanoid's pelvis (vbdrake/control/humanoid_model.py _BLUE)


# ------------------------------------------------------------------------------- helpers


def screenshot(html: Path, png: Path, budget_ms: int) -> np.ndarray:
    """``html`` in headless Chromium after ``budget_ms`` ms of virtual time, saved to ``png``;
    returns its RGB pixels (H, W, 3) in [0, 1]."""
    profile = png.with_suffix(".profile")
    cmd = [CHROMIUM, *FLAGS, f"--user-data-dir={profile}", f"--screenshot={png}",
           f"--virtual-time-budget={budget_ms}", html.resolve().as_uri()]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    shutil.rmtree(profile, ignore_errors=True)
    assert done.returncode == 0 and png.exists(), (
        f"chromium failed ({done.returncode}): {' '.join(cmd)}\n{done.stderr[-2000:]}")
    print(f"screenshot: {png}")
    img = mpimg.imread(png)[..., :3]
    assert img.shape == (H, W, 3), img.shape
    return img


class _Camera:
    """Stands in for Meshcat to read the camera pose ``frame_walk`` sets."""

    def SetCameraPose(self, camera, target):  # noqa: N802  (Meshcat's name)
        pass


def project(points, camera, target) -> np.ndarray:
    """Pixel (column, row) of world points in Meshcat's view from ``camera`` towards
    ``target`` (three.js: a 75 degree vertical field of view, z up, the window's aspect)."""
    f = (target - camera) / np.linalg.norm(target - camera)
    r = np.cross(f, [0.0, 0.0, 1.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    q = np.atleast_2d(points) - camera
    depth = q @ f
    t = np.tan(0.5 * np.radians(MESHCAT_FOV_DEG))
    x = (q @ r) / (depth * t * W / H)
    y = (q @ u) / (depth * t)
    return np.column_stack([(x + 1.0) * 0.5 * W, (1.0 - y) * 0.5 * H])


def colour_mask(img, rgb, hue_tol_deg=12.0, min_sat=0.4, min_val=0.2) -> np.ndarray:
    """Pixels of ``rgb``'s hue (lit or shaded: any value above ``min_val``), saturated; thin
    lines (1-2 px: the traces, the axes) removed."""
    hsv = rgb_to_hsv(img)
    h0 = rgb_to_hsv(np.asarray(rgb, float))[0]
    dh = np.abs((hsv[..., 0] - h0 + 0.5) % 1.0 - 0.5) * 360.0
    m = (dh < hue_tol_deg) & (hsv[..., 1] > min_sat) & (hsv[..., 2] > min_val)
    m[:TOP_BAND] = False
    return ndimage.binary_opening(m, np.ones((3, 3)))


def foreground(img, threshold=0.12) -> np.ndarray:
    """What is not the background: the background (Meshcat's vertical gradient and grid) is the
    same along a row, so a pixel far from its row's median colour is drawn; thin lines (the
    grid, the traces, the axes, the contact forces) removed."""
    med = np.median(img, axis=1, keepdims=True)
    m = np.max(np.abs(img - med), axis=-1) > threshold
    m[:TOP_BAND] = False
    return ndimage.binary_opening(m, np.ones((3, 3)))


def largest_blob(mask):
    """(pixel count, centroid (column, row)) of the largest connected region of ``mask``."""
    labels, n = ndimage.label(mask)
    if n == 0:
        return 0, None
    sizes = ndimage.sum(mask, labels, range(1, n + 1))
    k = int(np.argmax(sizes)) + 1
    rows, cols = np.nonzero(labels == k)
    return int(sizes[k - 1]), np.array([cols.mean(), rows.mean()])


def bbox(mask):
    rows, cols = np.nonzero(mask)
    return cols.min(), cols.max(), rows.min(), rows.max()


def assert_drawn(img, name):
    """Not a blank or uniform page: a spread of colours, and the background's gradient."""
    assert img.std() > 0.05, f"{name}: the page is nearly uniform (std {img.std():.3f})"
    levels = np.unique((img * 31).astype(int).reshape(-1, 3), axis=0)
    assert len(levels) > 50, f"{name}: only {len(levels)} colours: nothing rendered"
    top, bottom = img[TOP_BAND:TOP_BAND + 20, :200].mean(), img[-20:, :200].mean()
    assert top > bottom + 0.2, f"{name}: no Meshcat background (top {top:.2f}, bottom {bottom:.2f})"


def assert_in_frame(img, name, margin=4):
    fg = foreground(img)
    assert fg.sum() > 500, f"{name}: hardly anything drawn ({fg.sum()} px)"
    x0, x1, y0, y1 = bbox(fg)
    assert x0 >= margin and x1 < W - margin and y0 >= TOP_BAND + margin and y1 < H - margin, (
        f"{name}: the robot touches the frame's edge: columns {x0}-{x1}, rows {y0}-{y1} "
        f"of {W} x {H}")
    return fg


def assert_moved_only_there(a, b, name, grow=12):
    """The two screenshots differ, and only around where the robot is in either (the boxes
    round its pixels, grown by ``grow`` px: the CoM's stem, the contact forces)."""
    changed = ndimage.binary_opening(np.max(np.abs(a - b), axis=-1) > 0.15, np.ones((2, 2)))
    assert changed.sum() > 300, f"{name}: the screenshots barely differ ({changed.sum()} px)"
    near = np.zeros_like(changed)
    for img in (a, b):
        x0, x1, y0, y1 = bbox(foreground(img))
        near[max(y0 - grow, 0):y1 + grow + 1, max(x0 - grow, 0):x1 + grow + 1] = True
    away = changed & ~near
    assert away.sum() < 0.02 * changed.sum(), (
        f"{name}: {away.sum()} of {changed.sum()} changed pixels are away from the robot")


def read_rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def run_with_meshcat(meshcat, name, overrides, out):
    from vbdrake.scenarios import load_scenario, run_scenario

    scenario = load_scenario(name, overrides)
    metrics = run_scenario(scenario, out, meshcat=meshcat, progress=False, plots=False)
    assert metrics["status"] == "ok", metrics
    camera, target = frame_walk(_Camera(), scenario.commanded_path(),
                                top=2.0 * scenario.walking.com_height)
    return scenario, camera, target


# ------------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def meshcat():
    from pydrake.geometry import Meshcat

    return Meshcat()


@pytest.fixture(scope="module")
def reduced(meshcat, tmp_path_factory):
    """walk-forward for 3 s: screenshots at 300 ms (both feet at their start, the first lift
    is at 0.8 s) and 4 s (the recording's last frame)."""
    out = tmp_path_factory.mktemp("replay_reduced")
    scenario, camera, target = run_with_meshcat(meshcat, "walk-forward", ["duration=3"],
                                                out / "run")
    html = out / "run" / "replay.html"
    return {
        "scenario": scenario, "camera": camera, "target": target,
        "rows": read_rows(out / "run" / "trajectory.csv"),
        "start": screenshot(html, out / "walk_forward_0300ms.png", 300),
        "end": screenshot(html, out / "walk_forward_4000ms.png", 4000),
    }


@pytest.fixture(scope="module")
def humanoid(meshcat, tmp_path_factory):
    """humanoid-walk for 2 s: screenshots at 300 ms and 3 s (the last frame)."""
    out = tmp_path_factory.mktemp("replay_humanoid")
    scenario, camera, target = run_with_meshcat(meshcat, "humanoid-walk", ["duration=2"],
                                                out / "run")
    html = out / "run" / "replay.html"
    return {
        "scenario": scenario, "camera": camera, "target": target,
        "rows": read_rows(out / "run" / "trajectory.csv"),
        "start": screenshot(html, out / "humanoid_walk_0300ms.png", 300),
        "end": screenshot(html, out / "humanoid_walk_3000ms.png", 3000),
    }


# ------------------------------------------------------------------------------- tests


def _feet(row) -> dict:
    """The drawn foot boxes' centres (world) at one trajectory row."""
    return {side: np.array([float(row[f"{side}_x"]), float(row[f"{side}_y"]),
                            float(row[f"{side}_z"]) + 0.005]) for side in ("left", "right")}


def test_reduced_replay_draws_the_robot_and_its_footsteps(reduced):
    """Each foot (left blue, right red) is drawn where the camera projects it, at the start
    and at the end of the walk; the CoM sphere above them."""
    colours = {"left": LEFT_RGBA, "right": RIGHT_RGBA}
    for when, row in (("start", reduced["rows"][0]), ("end", reduced["rows"][-1])):
        img = reduced[when]
        assert_drawn(img, f"walk-forward {when}")
        expected = _feet(row)
        for side, rgba in colours.items():
            n, centre = largest_blob(colour_mask(img, (rgba.r(), rgba.g(), rgba.b())))
            assert n > 150, f"{when}: the {side} foot is not drawn ({n} px of its colour)"
            px = project(expected[side], reduced["camera"], reduced["target"])[0]
            assert np.linalg.norm(centre - px) < 20, (
                f"{when}: the {side} foot is drawn at {centre.round()}, expected near {px.round()}")


def test_reduced_replay_frames_the_robot(reduced):
    """The opening view holds the whole robot, off the window's edges, near the middle."""
    for when in ("start", "end"):
        fg = assert_in_frame(reduced[when], f"walk-forward {when}")
        x0, x1, y0, y1 = bbox(fg)
        assert x1 - x0 > 40 and y1 - y0 > 100, f"{when}: the robot is tiny: {x1 - x0} x {y1 - y0} px"


def test_reduced_replay_plays(reduced):
    """The recording plays: the feet moved forward by what the camera projects, and the two
    screenshots differ only around the robot."""
    a, b = reduced["start"], reduced["end"]
    fa, fb = _feet(reduced["rows"][0]), _feet(reduced["rows"][-1])
    for side, rgba in (("left", LEFT_RGBA), ("right", RIGHT_RGBA)):
        rgb = (rgba.r(), rgba.g(), rgba.b())
        _, ca = largest_blob(colour_mask(a, rgb))
        _, cb = largest_blob(colour_mask(b, rgb))
        pa, pb = project(np.array([fa[side], fb[side]]), reduced["camera"], reduced["target"])
        moved, expected = cb - ca, pb - pa
        assert np.linalg.norm(expected) > 30  # the walk moves the feet visibly
        assert np.linalg.norm(moved - expected) < 0.3 * np.linalg.norm(expected) + 5, (
            f"the {side} foot moved {moved.round()} px in the replay, expected {expected.round()}")
    assert_moved_only_there(a, b, "walk-forward")


def _pelvis(row) -> np.ndarray:
    # the pelvis box's centre is 1 cm under the pelvis frame, over the CoM within a few cm
    return np.array([float(row["com_x"]), float(row["com_y"]), float(row["pelvis_z"]) - 0.01])


def test_humanoid_replay_draws_the_robot(humanoid):
    """The humanoid's blue pelvis (illustration geometry) where the camera projects it, at the
    start and at the end; the whole robot off the window's edges, most of the window's height."""
    for when, row in (("start", humanoid["rows"][0]), ("end", humanoid["rows"][-1])):
        img = humanoid[when]
        assert_drawn(img, f"humanoid-walk {when}")
        n, centre = largest_blob(colour_mask(img, PELVIS_RGB))
        assert n > 500, f"{when}: the pelvis is not drawn ({n} px of its blue)"
        px = project(_pelvis(row), humanoid["camera"], humanoid["target"])[0]
        assert np.linalg.norm(centre - px) < 30, (
            f"{when}: the pelvis is drawn at {centre.round()}, expected near {px.round()}")
        fg = assert_in_frame(img, f"humanoid-walk {when}")
        x0, x1, y0, y1 = bbox(fg)
        assert y1 - y0 > 0.4 * H, f"{when}: the robot is small: {y1 - y0} px high"
        # Only the humanoid: not the reduced robot's red foot that this module's Meshcat drew
        # in the run before (the humanoid's one red, its chest plate, faces away from here).
        n, _ = largest_blob(colour_mask(img, (RIGHT_RGBA.r(), RIGHT_RGBA.g(), RIGHT_RGBA.b())))
        assert n < 50, f"{when}: {n} px of the reduced robot's red foot in the humanoid's replay"


def test_humanoid_replay_plays(humanoid):
    a, b = humanoid["start"], humanoid["end"]
    _, ca = largest_blob(colour_mask(a, PELVIS_RGB))
    _, cb = largest_blob(colour_mask(b, PELVIS_RGB))
    pa, pb = project(np.array([_pelvis(humanoid["rows"][0]), _pelvis(humanoid["rows"][-1])]),
                     humanoid["camera"], humanoid["target"])
    moved, expected = cb - ca, pb - pa
    assert np.linalg.norm(expected) > 10
    assert np.linalg.norm(moved - expected) < 0.4 * np.linalg.norm(expected) + 8, (
        f"the pelvis moved {moved.round()} px in the replay, expected {expected.round()}")
    assert_moved_only_there(a, b, "humanoid-walk", grow=30)
