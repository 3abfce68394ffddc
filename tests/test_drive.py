"""``vbdrake drive``: Meshcat sliders set the reference velocity, the robot tracks it and stops.

The sliders are driven through Meshcat's programmatic API (``SetSliderValue``), the Stop
button through the message a browser sends on a click (``_InjectWebsocketMessage``, as Drake's
own tests do), in short runs that are not paced at real time. The diagram is the one
``build`` of the ``drive-*`` scenarios; the tracking is :func:`vbdrake.drive.drive_segments`:
the mean CoM velocity in the robot frame over whole gait cycles (as
:func:`vbdrake.scenarios.mean_velocity` computes it), from two steps after each command.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator

from vbdrake import drive
from vbdrake.scenario.build import build
from vbdrake.scenarios import trajectory_table

ROOT = Path(__file__).resolve().parent.parent
SLIDERS = [label for _, label, *_ in drive.SLIDERS]
TOLERANCE = 0.10  # of each commanded component


@pytest.fixture(scope="module")
def meshcat():
    return Meshcat()


def click(meshcat, button=drive.STOP_BUTTON):
    """What a browser sends when the button is clicked (or its key pressed)."""
    msgpack = pytest.importorskip("msgpack")
    meshcat._InjectWebsocketMessage(message=msgpack.packb({"type": "button", "name": button}))


def set_sliders(meshcat, v):
    for name, x in zip(SLIDERS, v):
        assert meshcat.SetSliderValue(name, x) == pytest.approx(x)


def drive_run(meshcat, robot: str, plan, duration: float):
    """Build ``drive-<robot>`` and simulate it, setting the sliders to ``v`` at each ``t`` of
    ``plan`` [(t, v)] (None: a click on Stop); returns (scenario, the built diagram, the
    trajectory table with the robot's columns, the generator's state, the root context)."""
    sc = drive.drive_scenario(robot, [f"duration={duration}"])
    rd = build(sc, meshcat)
    simulator = Simulator(rd.diagram)
    context = simulator.get_mutable_context()
    rd.initialize(context)
    set_sliders(meshcat, plan[0][1])  # read by the initialization event
    simulator.Initialize()
    for t, v in plan[1:]:
        simulator.AdvanceTo(t)
        if v is None:
            click(meshcat)
        else:
            set_sliders(meshcat, v)
    simulator.AdvanceTo(duration)
    table = trajectory_table(rd, context)
    n = len(table["t"])
    table.update({k: np.asarray(v)[:n] for k, v in rd.extra_columns(context).items()})
    st = rd.generator.generator_state(rd.generator.GetMyContextFromRoot(context))
    return sc, rd, table, st, context


def check_tracking(segments, commands):
    """Every commanded segment walked at its command, each non-zero component within 10 %,
    each zero one within 10 % of the segment's speed (its yaw rate: of 0.3 rad/s)."""
    walked = [s for s in segments if max(abs(v) for v in s["command"]) > 0]
    assert np.allclose([s["command"] for s in walked], commands)
    for s in walked:
        cmd, mean = np.array(s["command"]), s["mean_velocity"]
        assert mean is not None, f"segment {s['t']} has no whole gait cycle to average over"
        mean = np.array(mean)
        speed = math.hypot(*cmd[:2])
        for i, (c, m) in enumerate(zip(cmd, mean)):
            bound = TOLERANCE * (abs(c) if c != 0 else (speed if i < 2 else 0.3))
            assert abs(m - c) <= bound, (
                f"command {cmd} over {s['window_s']}: component {i} walked at {m:.4f}, "
                f"more than {bound:.4f} off")


def check_stopped(table, st, since: float, speed: float = 1e-3):
    """Standing in double support since ``since`` s, both feet where they landed (the
    generator's; the humanoid's measured soles within 1 mm), the CoM at rest (slower than
    ``speed``), no QP failure."""
    late = table["t"] >= since
    assert set(table["support"][late]) == {"double"}
    for side in ("left", "right"):
        for k in ("x", "y"):
            assert np.ptp(table[f"{side}_{k}"][late]) < 1e-9
            if f"{side}_sole_{k}" in table:
                assert np.ptp(table[f"{side}_sole_{k}"][late]) < 1e-3
    assert math.hypot(table["comd_x"][-1], table["comd_y"][-1]) < speed
    assert st.qp_failures == 0


def test_reduced_robot_walks_where_the_sliders_point_and_stops(meshcat):
    plan = [(0.0, (0.2, 0.0, 0.0)),  # forward
            (5.6, (0.0, 0.1, 0.0)),  # to the left
            (10.4, (0.2, 0.0, 0.2)),  # forward, turning left
            (15.2, (-0.15, 0.0, 0.0)),  # backward
            (20.0, None)]  # Stop: the sliders back to zero
    sc, _, table, st, _ = drive_run(meshcat, "reduced", plan, duration=23.0)
    assert [meshcat.GetSliderValue(n) for n in SLIDERS] == [0.0, 0.0, 0.0]
    segments = drive.drive_segments(table, sc.walking)
    for s in segments:
        print(s)
    check_tracking(segments, [v for _, v in plan if v is not None])
    assert segments[-1]["command"] == [0.0, 0.0, 0.0]
    check_stopped(table, st, since=22.0)


def test_humanoid_walks_where_the_sliders_point_and_stops(meshcat):
    plan = [(0.0, (0.2, 0.0, 0.0)), (5.6, (0.0, 0.0, 0.0))]  # forward, then released
    sc, rd, table, st, context = drive_run(meshcat, "humanoid", plan, duration=9.0)
    segments = drive.drive_segments(table, sc.walking)
    for s in segments:
        print(s)
    check_tracking(segments, [plan[0][1]])
    check_stopped(table, st, since=8.0, speed=0.01)
    assert table["pelvis_z"].min() > 0.5  # no fall
    assert rd.systems["wbc"].counters(context)["failures"] == 0


def test_sliders_hold_the_envelope_stop_zeroes_them_end_ends(meshcat):
    cmd = drive.MeshcatVelocityCommand(meshcat, period=0.05)
    assert cmd.num_input_ports() == 0 and cmd.num_output_ports() == 1
    context = cmd.CreateDefaultContext()
    simulator = Simulator(cmd, context)
    set_sliders(meshcat, (0.1, -0.05, 0.1))
    simulator.Initialize()
    out = cmd.get_output_port()
    assert out.Eval(context) == pytest.approx([0.1, -0.05, 0.1])
    for name, big in zip(SLIDERS, (1.0, 1.0, 1.0)):  # the envelope's maximum
        meshcat.SetSliderValue(name, big)
        meshcat.SetSliderValue(name, -big)
    simulator.AdvanceTo(0.06)
    assert out.Eval(context) == pytest.approx([-0.15, -0.1, -0.3])
    click(meshcat)
    simulator.AdvanceTo(0.11)
    assert out.Eval(context) == pytest.approx([0.0, 0.0, 0.0])
    assert [meshcat.GetSliderValue(n) for n in SLIDERS] == [0.0, 0.0, 0.0]
    set_sliders(meshcat, (0.3, 0.0, 0.0))  # the button is read once per click
    simulator.AdvanceTo(0.16)
    assert out.Eval(context) == pytest.approx([0.3, 0.0, 0.0])
    click(meshcat, drive.END_BUTTON)  # the next update ends the simulation
    status = simulator.AdvanceTo(10.0)
    assert status.reason() == status.ReturnReason.kReachedTerminationCondition
    assert context.get_time() == pytest.approx(0.2)


def test_drive_needs_meshcat():
    sc = drive.drive_scenario("reduced", ["duration=1"])
    with pytest.raises(ValueError, match="Meshcat"):
        build(sc, None)
    with pytest.raises(ValueError, match="one of reduced, humanoid"):
        drive.drive_scenario("wheelchair")
    with pytest.raises(ValueError, match="walking envelope"):
        drive.drive_scenario("reduced", ["tasks[0].vx=[-0.15,0.5]"])


def test_vbdrake_drive_runs_in_real_time(tmp_path):
    out = tmp_path / "drive"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    proc = subprocess.run([sys.executable, "-m", "vbdrake.cli", "drive", "reduced",
                           "--duration", "1.5", "--out", str(out), "--quiet"],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path, env=env)
    assert proc.returncode == 0, proc.stderr
    assert "Meshcat: http" in proc.stdout
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "ok" and metrics["sim_time_s"] == pytest.approx(1.5, abs=0.01)
    assert metrics["wall_s"] >= 1.4  # paced at real time
    assert metrics["steps"] == 0  # the sliders at zero: the robot stands
    assert metrics["drive_segments"][0]["command"] == [0.0, 0.0, 0.0]
    assert (out / "replay.html").is_file()


def browser_click(ws_url: str, button: str) -> None:
    """Click ``button`` as a browser does: a websocket message to Meshcat's server (a minimal
    RFC 6455 client; Meshcat's own methods may only be called from its owner's thread)."""
    import base64
    import socket
    import struct
    import time
    import urllib.parse

    msgpack = pytest.importorskip("msgpack")
    url = urllib.parse.urlparse(ws_url)
    payload = msgpack.packb({"type": "button", "name": button})
    with socket.create_connection((url.hostname, url.port), timeout=10) as sock:
        key = base64.b64encode(os.urandom(16)).decode()
        sock.sendall((f"GET {url.path or '/'} HTTP/1.1\r\nHost: {url.netloc}\r\n"
                      f"Upgrade: websocket\r\nConnection: Upgrade\r\n"
                      f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
        head = b""
        while b"\r\n\r\n" not in head:
            head += sock.recv(4096)
        assert b" 101 " in head.split(b"\r\n")[0], head[:200]
        mask = os.urandom(4)
        assert len(payload) < 126
        frame = bytes([0x82, 0x80 | len(payload)]) + mask + bytes(
            b ^ mask[i % 4] for i, b in enumerate(payload))
        sock.sendall(frame)
        time.sleep(0.2)  # let the server read it before the connection goes
        sock.sendall(bytes([0x88, 0x80]) + os.urandom(4))  # close


def test_end_the_run_button_ends_a_real_time_run_with_its_files(meshcat, tmp_path):
    import threading

    from vbdrake.scenarios import run_scenario

    done = threading.Event()
    errors = []
    ws_url = meshcat.ws_url()

    def keep_clicking():  # every 0.5 s of wall time: the first click after the start ends it
        try:
            while not done.wait(0.5):
                browser_click(ws_url, drive.END_BUTTON)
        except BaseException as exc:  # noqa: BLE001  (reported by the test)
            errors.append(exc)

    clicker = threading.Thread(target=keep_clicking, daemon=True)
    clicker.start()
    try:
        sc = drive.drive_scenario("reduced", ["duration=60"])
        metrics = run_scenario(sc, tmp_path / "run", meshcat=meshcat, realtime=True,
                               progress=False, plots=False)
    finally:
        done.set()
        clicker.join(10.0)
    assert not errors, errors
    assert metrics["status"] == "ok" and metrics["sim_time_s"] < 5.0, metrics["sim_time_s"]
    assert (tmp_path / "run" / "trajectory.csv").is_file()
    assert (tmp_path / "run" / "replay.html").is_file()
