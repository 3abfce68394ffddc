"""Every input validated where it enters (issue 19, item 4): over every scenario in diagrams/
and every leaf field of its loaded schema (the dataclass tree of the loaded Scenario, lists by
index, the tagged members by their fields), ``vbdrake run NAME --set KEY=VALUE`` with values
drawn to break it (NaN, +-inf, 0, negatives, 1e9, 1e300, wrong types: strings, lists, dicts,
nested ones, booleans where numbers go, YAML that does not parse) either

* exits 2 with exactly one line on stderr that names the key (no traceback), or
* runs: exit 0 (ok) or 1 (the robot fell or a controller failed), within its budget
  (``--no-meshcat``, but for a ``!Drive`` task: its sliders are Meshcat's).

Every run is short (``--set duration=0.2`` before the drawn override) and has a wall-clock
budget (:data:`BUDGET_S`, a subprocess timeout) and a memory budget (:data:`MEMORY_BYTES`,
``RLIMIT_AS``): a run past either is a failure ("never a run past its budget"), as is exit 3
(an internal error: a traceback in traceback.txt).

A drawn input the loader refuses is checked in-process (``vbdrake.cli.main``, stderr captured:
milliseconds); one it accepts is run in a subprocess (seconds). A drawn ``duration`` that
loads is not run past the test's 0.2 s (its bound, 4 h, is the loader's). The default test
draws 60 inputs (derandomized: the same ones every time, about a minute); ``-m slow`` draws
1500 (about 10 min). ``VBDRAKE_FUZZ_EXAMPLES`` / ``VBDRAKE_FUZZ_SLOW_EXAMPLES`` change those
counts, ``VBDRAKE_FUZZ_BUDGET_S`` the budget, ``VBDRAKE_FUZZ_VERBOSE=1`` (with ``-s``) prints
every input and its outcome.
"""

from __future__ import annotations

import contextlib
import dataclasses as dc
import functools
import io
import math
import os
import re
import resource
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from vbdrake import cli
from vbdrake.scenario.schema import Drive
from vbdrake.scenarios import list_scenarios, load_scenario

SCENARIOS = sorted(list_scenarios())
DURATION = 0.2  # s simulated by every run the test makes
BUDGET_S = float(os.environ.get("VBDRAKE_FUZZ_BUDGET_S", 90))  # wall clock of one run
MEMORY_BYTES = int(float(os.environ.get("VBDRAKE_FUZZ_MEMORY_GB", 8)) * 2**30)  # its RLIMIT_AS
LOAD_BUDGET_S = 20  # wall clock of a refusal (loading and validating only)


# ----------------------------------------------------------------------------------------
# The keys: every leaf of the loaded scenario's dataclass tree
# ----------------------------------------------------------------------------------------
def leaves(obj, key: str = ""):
    """(dotted key, value) of every field of ``obj`` and below: a dataclass's fields, a list as
    a whole and its items by index (a tagged member's fields under its index)."""
    if dc.is_dataclass(obj) and not isinstance(obj, type):
        for f in dc.fields(obj):
            k = f"{key}.{f.name}" if key else f.name
            yield k, getattr(obj, f.name)
            yield from leaves(getattr(obj, f.name), k)
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield f"{key}[{i}]", v
            yield from leaves(v, f"{key}[{i}]")


@functools.cache
def scenario_keys(name: str) -> tuple:
    """(key, value) of every field of scenario ``name`` as loaded, ``duration`` first and the
    free texts (name, description) last: the first are the examples hypothesis starts from (a
    drawn duration that loads is not run: the test's own short one is the budget's)."""
    keys = list(leaves(load_scenario(name)))
    last = [kv for kv in keys if kv[0] in ("name", "description")]
    return tuple(sorted((kv for kv in keys if kv not in last), key=lambda kv: kv[0] != "duration")
                 + last)


# ----------------------------------------------------------------------------------------
# The values: drawn by the field's type, as the YAML text ``--set KEY=TEXT`` gets
# ----------------------------------------------------------------------------------------
NAN, INF = math.nan, math.inf
SPECIAL_FLOATS = [NAN, INF, -INF, 0.0, -0.0, -1.0, -1e-9, 1e-9, 1e9, -1e9, 1e300, -1e300,
                  5e-324, 2.0 ** 63]
SPECIAL_INTS = [0, -1, 1, 2, 3, 10**9, -10**9, 2**31, 2**63, 10**30]
# YAML texts as a user types them (some not valid YAML, some tagged)
RAW_TEXTS = ["", "abc", "[", "{", "]", "1e9", "-1e9", "1e-9", ".nan", ".inf", "-.inf", "nan",
             "inf", "~", "null", "yes", "no", "0x10", "1_000", "!Bogus {}", "!Humanoid {}",
             "!Reduced {}", "!Velocity {}", "!Drive {}", "[1, [2, [3]]]", "{a: {b: 1}}",
             "'quoted'", "a: b", "- 1", "{{}}", "[,]", "&a 1", "*a", "!!binary aGk=", "1.5.2",
             "--1"]


class Raw(str):
    """A YAML text given as is (not rendered)."""


def yaml_text(value) -> str:
    """``value`` as YAML flow text (what a user types after ``KEY=``)."""
    if isinstance(value, Raw):
        return str(value)
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isnan(value):
            return ".nan"
        if math.isinf(value):
            return ".inf" if value > 0 else "-.inf"
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(yaml_text(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {yaml_text(v)}" for k, v in value.items()) + "}"
    raise TypeError(value)


special_floats = st.sampled_from(SPECIAL_FLOATS)
special_ints = st.sampled_from(SPECIAL_INTS)
any_float = st.one_of(special_floats, st.floats(allow_nan=True, allow_infinity=True),
                      st.floats(-1e3, 1e3))
any_int = st.one_of(special_ints, st.integers(-10**12, 10**12), st.integers())
short_text = st.text(st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=8)
scalars = st.one_of(any_float, any_int, st.booleans(), st.none(), short_text)
nested = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4),
    st.dictionaries(st.sampled_from(["a", "t", "v", "x", "_tag", "center", "radius"]), inner,
                    max_size=3)), max_leaves=8)
wrong_types = st.one_of(
    st.sampled_from(["abc", "", [], [1.0, 2.0], {"a": 1}, [[1.0]], [{"a": [1]}], True, False,
                     None, {}]),
    st.sampled_from(RAW_TEXTS).map(Raw), nested)


def values_for(current) -> st.SearchStrategy:
    """Values to draw for a field whose loaded value is ``current``: mostly of its own kind
    (the boundaries: NaN, inf, 0, negatives, huge), also of any other."""
    if isinstance(current, bool):
        own = st.one_of(st.booleans(), special_floats, special_ints)
    elif isinstance(current, int):
        own = st.one_of(special_ints, any_int, special_floats)
    elif isinstance(current, float):
        own = st.one_of(special_floats, any_float, special_ints)
    elif isinstance(current, str):
        own = st.one_of(short_text, st.sampled_from(["", "bogus", "flat", "stairs", "coupled"]))
    elif isinstance(current, list) and current and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in current):
        n = len(current)
        elems = st.one_of(special_floats, any_float, special_ints)
        own = st.one_of(st.lists(elems, min_size=n, max_size=n),  # each element broken
                        st.builds(lambda v, x: [x] * len(v), st.just(current), special_floats),
                        st.lists(elems, max_size=n + 2))  # another length
    elif isinstance(current, list) or dc.is_dataclass(current):
        own = st.one_of(st.just([]), st.just({}), st.lists(st.just({}), min_size=1, max_size=3),
                        nested)
    else:  # None (an optional number)
        own = st.one_of(special_floats, special_ints)
    return st.one_of(own, own, own, wrong_types)


@st.composite
def inputs(draw, names=tuple(SCENARIOS)):
    """(scenario, key, YAML text)."""
    name = draw(st.sampled_from(names))
    key, current = draw(st.sampled_from(scenario_keys(name)))
    return name, key, yaml_text(draw(values_for(current)))


# ----------------------------------------------------------------------------------------
# The check
# ----------------------------------------------------------------------------------------
def names_the_key(line: str, key: str) -> bool:
    """The error names the key: its last field (``perception[0].camera_period``:
    camera_period; ``initial_com[1]``: initial_com), as a word of the line."""
    field = re.findall(r"[A-Za-z_]\w*", key)[-1]
    return re.search(rf"(?<![A-Za-z0-9_]){re.escape(field)}(?![A-Za-z0-9_])", line) is not None


@contextlib.contextmanager
def alarm(seconds: float, what: str):
    """Fail (not hang) past ``seconds`` of wall clock (in Python code)."""
    def on_alarm(signum, frame):
        raise TimeoutError(f"{what}: past its budget of {seconds} s")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _limit_memory():
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_BYTES, MEMORY_BYTES))


def argv_for(name: str, key: str, text: str, out, meshcat: bool = False) -> list[str]:
    """``vbdrake run`` with the override; without Meshcat unless ``meshcat`` (a ``!Drive``
    task's sliders are Meshcat's: without it the task is refused at build)."""
    return ["run", name, "--set", f"duration={DURATION}", "--set", f"{key}={text}",
            *([] if meshcat else ["--no-meshcat"]), "--quiet", "--out", str(out)]


def needs_meshcat(scenario) -> bool:
    return any(isinstance(task, Drive) for task in scenario.tasks)


def cli_in_process(argv) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = cli.main(argv)
    return code, err.getvalue()


def cli_subprocess(argv) -> tuple[int | None, str]:
    """(exit code, or None past the budget, and stderr) of ``vbdrake.cli.main(argv)`` in a
    fresh interpreter under the time and memory budgets (its process group killed past
    them)."""
    code = "import sys; from vbdrake.cli import main; sys.exit(main(sys.argv[1:]))"
    with tempfile.TemporaryFile("w+") as err:
        proc = subprocess.Popen([sys.executable, "-c", code, *argv], stdout=subprocess.DEVNULL,
                                stderr=err, text=True, start_new_session=True,
                                preexec_fn=_limit_memory)
        try:
            returncode = proc.wait(timeout=BUDGET_S)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            returncode = None
        err.seek(0)
        return returncode, err.read()


def outcome(name: str, key: str, text: str) -> tuple[str, str]:
    """("refused" | "ran" | a failure's kind, detail) of ``vbdrake run`` with that override."""
    with tempfile.TemporaryDirectory(prefix="vbdrake-fuzz-") as tmp:
        argv = argv_for(name, key, text, Path(tmp) / "run")
        try:
            with alarm(LOAD_BUDGET_S, f"loading {name} with {key}={text}"):
                scenario = load_scenario(name, [f"duration={DURATION}", f"{key}={text}"])
        except ValueError:  # refused: what the command line says, in-process
            with alarm(LOAD_BUDGET_S, f"vbdrake run {name} --set {key}={text}"):
                code, err = cli_in_process(argv)
        except TimeoutError as exc:
            return "past budget", str(exc)
        except Exception as exc:  # noqa: BLE001  (the loader crashed)
            return "crash", f"load_scenario raised {type(exc).__name__}: {exc}"
        else:
            if scenario.duration > DURATION:  # a valid --set duration: the test's is the budget
                return "ran", f"(duration {scenario.duration} accepted; not run)"
            code, err = cli_subprocess(argv_for(name, key, text, Path(tmp) / "run",
                                                meshcat=needs_meshcat(scenario)))
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("WARNING:drake")]
    if code is None:
        return "past budget", (f"past {BUDGET_S:g} s or {MEMORY_BYTES / 2**30:g} GB; "
                               f"stderr: {err[-500:]}")
    if "Traceback" in err:
        return "traceback", err[-2000:]
    if code in (cli.EXIT_OK, cli.EXIT_RUN_FAILED):
        return "ran", f"exit {code}"
    if "past its budget" in err:  # the alarm, raised inside cli.main
        return "past budget", err.strip()
    if code == cli.EXIT_BAD_INPUT:
        if len(lines) != 1 or not lines[0].startswith("vbdrake: "):
            return "not one line", err
        if not names_the_key(lines[0], key):
            return "key not named", lines[0]
        return "refused", lines[0]
    return "crash", f"exit {code}: {err.strip()[-1000:]}"


def check(name: str, key: str, text: str) -> None:
    t0 = time.perf_counter()
    kind, detail = outcome(name, key, text)
    if os.environ.get("VBDRAKE_FUZZ_VERBOSE"):
        print(f"{time.perf_counter() - t0:6.1f} s  {kind:12s} {name} --set {key}={text}  "
              f"{detail[:160]}", file=sys.__stderr__, flush=True)
    assert kind in ("refused", "ran"), f"vbdrake run {name} --set {key}={text}: {kind}: {detail}"


# ----------------------------------------------------------------------------------------
# The tests
# ----------------------------------------------------------------------------------------
COMMON = dict(derandomize=True, deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@settings(max_examples=int(os.environ.get("VBDRAKE_FUZZ_EXAMPLES", 60)), **COMMON)
@given(inputs())
# found by this test: a robot that never sees the marker crashed in its features plot
# (IndexError, exit 3); it runs now
@example(("vs-coupled", "initial_com[0]", "-367.70297309094326"))
# after main's one camera model: the target not visible from the goal was refused without
# naming the camera's key; it names robot.camera's fields now
@example(("vs-coupled", "robot.camera.width", "32"))
# a !Drive task reads Meshcat's sliders: run with Meshcat, it runs (without: refused at build)
@example(("walk-forward", "tasks[0]", "!Drive {}"))
def test_every_input_is_refused_in_one_line_or_runs(case):
    check(*case)


@pytest.mark.slow
@settings(max_examples=int(os.environ.get("VBDRAKE_FUZZ_SLOW_EXAMPLES", 1500)), **COMMON)
@given(inputs())
def test_every_input_is_refused_in_one_line_or_runs_many(case):
    check(*case)


# The inputs the fuzzing found that crashed (exit 3: an internal error, its traceback in
# traceback.txt), ran past the budget (60 s for 0.2 s simulated) or were refused without
# naming the key, before every field was bounded where it enters. Each is refused now, in one
# line naming the key, before anything is built (in-process: milliseconds).
FOUND = [
    # crashed in validate (TypeError, OverflowError) or silently built a block from a scalar
    ("walk-forward", "control_period", "5e-324"),  # OverflowError: round(inf)
    ("walk-forward", "walking.sampling_period", "5e-324"),  # OverflowError
    ("walk-forward", "walking.initial_double_support", ".inf"),  # OverflowError
    ("walk-forward", "tasks[0]", "5"),  # TypeError: object of type 'int' has no len()
    ("walk-forward", "tasks[0]", "null"),  # TypeError
    ("walk-forward", "tasks", "['abc']"),  # TypeError: must be real number, not str
    ("walk-forward", "perception", "{bogus: 1}"),  # TypeError
    ("reconstruct-floor", "perception[0]", "null"),  # TypeError
    ("walk-forward", "robot", "5"),  # ran as Reduced(closed_loop=5)
    ("walk-forward", "perception", "[5]"),  # MarkerFeatures(camera_period=5): unnamed error
    # crashed in the run (exit 3)
    ("walk-forward", "walking.horizon", "1000000000"),  # MemoryError 7.45 GiB
    ("walk-forward", "walking.reachability_x", "[0.0, 0.0, 0.0, 0.0, 0.0]"),  # QhullError
    ("humanoid-push", "walking.reachability_y", "[1e9, 1e9, 1e9, 1e9, 1e9]"),  # QhullError
    ("walk-forward", "walking.reachability_x", "[1.0, 2.0]"),  # numpy: shapes differ
    ("walk-forward", "control_period", "1000000000.0"),  # com_state is not finite
    ("planner-noise", "seed", "-1"),  # numpy: expected non-negative integer
    ("planner-field", "tasks[0].grid_resolution", "1000000000"),  # MemoryError 7.45 GiB
    ("planner-obstacles", "tasks[0].roadmap_spacing", "1e-09"),  # MemoryError 67 GiB
    ("vs-coupled", "scene.posters[0].marker_id", "50"),  # OpenCV: id < bytesList.rows
    ("vs-coupled", "scene.posters[0].marker_fraction", "1e-09"),  # OpenCV assertion
    ("vs-coupled", "scene.posters[0].marker_fraction", "1000000000.0"),  # OpenCV
    ("reconstruct-stairs", "perception[0].travel", "1000000000.0"),  # MemoryError 14 PiB
    ("reconstruct-stairs", "perception[0].max_depth", "1000000000.0"),  # MemoryError
    ("reconstruct-stairs", "robot.camera.mount_z", "1000000000.0"),  # MemoryError (was
    # perception[0].camera_height; the camera is the robot's now)
    ("reconstruct-stairs", "perception[0].voxel_size", "0.0001"),  # MemoryError 29.7 TiB
    ("reconstruct-stairs", "perception[0].heightmap_cell", "1e-09"),  # MemoryError 31.9 GiB
    ("reconstruct-stairs", "robot.camera.width", "100000"),  # MemoryError (perception[0].width)
    ("reconstruct-stairs", "robot.camera.height", "1000000000"),  # MemoryError (.height)
    ("reconstruct-stairs", "perception[0].block_size", "3"),  # OpenCV: SADWindowSize 5..255
    ("reconstruct-stairs", "perception[0].bilateral_diameter", "1000000000"),  # OpenCV OOM
    ("reconstruct-stairs", "robot.camera.pitch", "-0.39269908169872414"),  # ZeroDivisionError
    # (perception[0].camera_pitch_deg=-22.5: the view's lower edge on the horizon)
    ("reconstruct-stairs", "scene.stairs.rise", "1000000000.0"),  # MemoryError 288 PiB
    ("reconstruct-stairs", "scene.objects[0].size", "[1e9, 1e9, 1e9]"),  # MemoryError
    ("rough-stairs", "perception[0].map_length", "1000000000.0"),  # MemoryError 8 PiB
    ("rough-stairs", "perception[0].map_half_width", "1000000000.0"),  # MemoryError
    ("rough-stairs", "constraints[0].search", "1000000000.0"),  # MemoryError 1.46 TiB
    ("rough-stairs", "constraints[0].sample_spacing", "1e-09"),  # MemoryError 295 PiB
    # ran past the budget
    ("walk-forward", "control_period", "1e-06"),
    ("humanoid-stand", "robot.plant_time_step", "1e-09"),
    ("humanoid-stand", "robot.controller_period", "1e-09"),
    ("vs-coupled", "perception[0].camera_period", "1e-05"),
    ("reconstruct-stairs", "perception[0].camera_period", "1e-09"),
    ("planner-field", "tasks[0].grid_resolution", "5000"),
    ("planner-obstacles", "tasks[0].roadmap_spacing", "0.001"),
    ("rough-stairs", "constraints[0].search_step", "1e-09"),
    ("reconstruct-stairs", "scene.stairs.count", "100000"),
    # refused (exit 2), but the line did not name the key
    ("reconstruct-stairs", "perception[0].voxel_size", "1e-09"),  # array is too big
    ("reconstruct-stairs", "robot.camera.width", "1000000000"),  # std::vector max_size()
    ("planner-field", "tasks[0].landmark[0]", "1000000000.0"),  # planner grid must contain
    ("walk-forward", "walking.sampling_period", "1000000000.0"),  # duration 0.7 s is not...
    ("walk-forward", "walking.zmp_margin_x", "1000000000.0"),  # walking ZMP margins leave...
]


@pytest.mark.parametrize("name, key, text", FOUND)
def test_the_inputs_found_are_refused_in_one_line_naming_the_key(name, key, text):
    with pytest.raises(ValueError):
        load_scenario(name, [f"duration={DURATION}", f"{key}={text}"])
    kind, detail = outcome(name, key, text)
    assert kind == "refused", f"{name} --set {key}={text}: {kind}: {detail}"


def test_the_keys_reach_every_kind_of_field():
    """The walk of the loaded schema reaches the tagged members' fields, list items by index
    and the nested blocks, in every scenario."""
    keys = {name: dict(scenario_keys(name)) for name in SCENARIOS}
    assert "perception[0].voxel_size" in keys["rough-stairs"]
    assert "constraints[0].known_start[3]" in keys["rough-stairs"]
    assert "tasks[0].grid_resolution" in keys["planner-field"]
    assert "scene.obstacles[1].radius" in keys["planner-obstacles"]
    assert "scene.posters[0].center[2]" in keys["vs-coupled"]
    assert "robot.plant_time_step" in keys["humanoid-walk"]
    assert "walking.foot.width" in keys["walk-forward"]
    assert "robot.camera.pitch" in keys["reconstruct-stairs"]
    assert "tasks[0].vx[1]" in keys["drive-reduced"]
    assert "tasks[0].period" in keys["drive-humanoid"]
    assert all(len(k) > 60 for k in keys.values())
