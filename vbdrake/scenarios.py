"""Scenarios: typed YAML files in ``diagrams/``, the diagram they build, and their run.

A scenario is a :class:`Scenario` dataclass loaded with ``pydrake.common.yaml``; ``--set``
overrides reach any field by its dotted path. :func:`run_scenario` builds the diagram, runs
it in a ``Simulator`` and writes, into one folder: ``metrics.json``, ``trajectory.csv``,
``footsteps.csv``, plots, ``replay.html``, ``diagram.dot`` and ``diagram.svg``. The folder is
replaced as a whole when the run ends, or not at all, and its metrics.json always has the
run's ``status`` (see :func:`run_scenario`).
"""

import contextlib
import csv
import glob
import json
import math
import os
import shutil
import time
import traceback
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump, yaml_dump_typed, yaml_load, yaml_load_typed
from pydrake.systems.analysis import Simulator

from vbdrake import resources
from vbdrake.scenario.build import (  # noqa: F401 (the diagram's helpers, used here and by users)
    STATUSES,
    BuiltDiagram,
    worst_status,
    mean_velocity,
    push_schedule,
    standard_loggers,
    zoh_source,
)
from vbdrake.scenario.load import (
    ShapeError,
    check_path,
    check_shapes,
    describe,
    field_type,
    key_part,
    normalize_tags,
    resolve_key,
    set_path,
    validate,
)
from vbdrake.scenario.schema import Push, Scenario, VelocityCommand  # noqa: F401 (the schema)
from vbdrake.values import log_output

DIAGRAMS_DIR = resources.diagrams_dir()  # diagrams/ of the installed package or the checkout


# ----------------------------------------------------------------------------------------
# Loading and overrides
# ----------------------------------------------------------------------------------------
def list_scenarios() -> dict[str, str]:
    """{name: description} of the scenario files in ``diagrams/`` (a file that does not read
    says so in its description)."""
    out = {}
    for path in sorted(DIAGRAMS_DIR.glob("*.yaml")):
        try:
            data = yaml_load(filename=str(path))
        except Exception as exc:  # noqa: BLE001  (listed, not raised: the others still list)
            out[path.stem] = f"(not valid YAML: {_yaml_problem(exc)})"
            continue
        out[path.stem] = (data.get("description", "") if isinstance(data, dict)
                          else "(not a YAML mapping)")
    return out


def _yaml_problem(exc) -> str:
    """A YAML reader's error in one line: the problem and where (line, column; 1-based)."""
    problem = getattr(exc, "problem", None)
    mark = getattr(exc, "problem_mark", None)
    if problem is None or mark is None:
        lines = str(exc).strip().splitlines()
        return lines[0] if lines else type(exc).__name__
    text = f"line {mark.line + 1}, column {mark.column + 1}: {problem}"
    context, cmark = getattr(exc, "context", None), getattr(exc, "context_mark", None)
    if context and cmark is not None:
        text += f" ({context} from line {cmark.line + 1}, column {cmark.column + 1})"
    return text


def parse_override(text: str):
    """'key.path=value' -> (key.path, value parsed as YAML). Raises ValueError."""
    if "=" not in text:
        raise ValueError(f"--set expects KEY=VALUE, got {text!r}")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key:
        raise ValueError(f"--set {text!r} has no key")
    try:
        loaded = yaml_load(data=f"value: {raw}")
    except Exception as exc:  # the YAML reader's error, made one line
        raise ValueError(f"--set {text!r}: the value is not valid YAML "
                         f"({getattr(exc, 'problem', None) or _yaml_problem(exc)})") from None
    if not isinstance(loaded, dict) or "value" not in loaded:
        raise ValueError(f"--set {text!r}: the value is not one YAML value")
    return key, loaded["value"]


def scenario_path(name_or_path: str) -> Path:
    """The file ``load_scenario(name_or_path)`` reads: ``diagrams/NAME.yaml`` or the path."""
    path = Path(name_or_path)
    return DIAGRAMS_DIR / f"{name_or_path}.yaml" if not path.suffix else path


def scenario_data(name_or_path: str) -> dict:
    """The raw YAML data of ``diagrams/NAME.yaml`` (or a path): a mapping, tags kept as
    ``_tag``. Raises ValueError (one line) for an unknown scenario, a file that is not YAML or
    not a mapping."""
    path = scenario_path(name_or_path)
    if not path.exists():
        known = ", ".join(list_scenarios()) or "none"
        raise ValueError(f"unknown scenario {name_or_path!r} (known: {known})")
    try:
        data = yaml_load(filename=str(path))
    except OSError as exc:
        raise ValueError(f"scenario file {path}: {exc.strerror or exc}") from None
    except Exception as exc:  # the YAML reader's error: where it stopped and why
        raise ValueError(f"scenario file {path}: not valid YAML: {_yaml_problem(exc)}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ValueError(f"scenario file {path}: not a YAML mapping of scenario fields "
                         f"(key: value lines), but a {type(data).__name__}")
    return data


def load_scenario(name_or_path: str, overrides=()) -> Scenario:
    """Load ``diagrams/NAME.yaml`` (or a path) and apply ``KEY=VALUE`` overrides.

    Every bad input is a ValueError of one line that names it: an unknown scenario, a file
    that is not YAML (with the line the reader stopped at) or not a mapping, an unknown key,
    an index out of range, a value that is not YAML or not of the field's type, and what
    :func:`vbdrake.scenario.load.validate` refuses."""
    path = scenario_path(name_or_path)
    data = scenario_data(name_or_path)
    for text in overrides:
        key, value = parse_override(text)
        key = resolve_key(data, key)  # the flat schema's keys: where their field is now
        check_path(data, key)
        set_path(data, key, value)
        try:  # type-check each override as it comes, so that an error names its key
            check_shapes(data)
            yaml_load_typed(schema=Scenario, data=yaml_dump(normalize_tags(data)))
        except ShapeError as exc:
            raise ValueError(f"bad value for {key}={value!r}: {exc}") from None
        except Exception as exc:
            raise ValueError(f"bad value for {key}={value!r}: {_expected(data, key)}"
                             f"{_first_line(exc)}") from None
    data.setdefault("name", path.stem)
    try:
        check_shapes(data)
        scenario = yaml_load_typed(schema=Scenario, data=yaml_dump(normalize_tags(data)))
    except Exception as exc:  # the YAML reader's message names the field and the value
        raise ValueError(f"scenario {path.stem}: {_first_line(exc)}") from None
    validate(scenario)
    return scenario


def _first_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return lines[0] if lines else type(exc).__name__


def _expected(data: dict, key: str) -> str:
    """``KEY must be ...; `` (what the field holds) for a value the reader refused, or "" if
    the field's type is not known."""
    try:
        return f"{key} must be {describe(field_type(data, key))}; "
    except Exception:  # noqa: BLE001  (the message without it)
        return ""


# ----------------------------------------------------------------------------------------
# The diagram
# ----------------------------------------------------------------------------------------
TRAJECTORY_COLUMNS = [
    "t", "com_x", "com_y", "com_z", "comd_x", "comd_y", "comdd_x", "comdd_y", "zmp_x", "zmp_y",
    "yaw", "support", "ref_vx", "ref_vy", "ref_wz", "push_x", "push_y", "com_ref_x", "com_ref_y",
    "left_x", "left_y", "left_z", "left_yaw", "right_x", "right_y", "right_z", "right_yaw",
]
SUPPORT_NAMES = {0: "double", 1: "left", 2: "right"}  # SupportPhase's support codes


def trajectory_table(rd: BuiltDiagram, context) -> dict[str, np.ndarray]:
    from vbdrake.locomotion.systems import SupportPhase

    logs = {k: lg.FindLog(context) for k, lg in rd.loggers.items()}
    t = logs["com"].sample_times()
    d = {k: logs[k].data() for k in logs}
    n = min(v.shape[1] for v in d.values())
    c = d["com"][:, :n]
    table = {
        "t": t[:n], "com_x": c[0], "com_y": c[1], "com_z": c[2], "comd_x": c[3], "comd_y": c[4],
        "comdd_x": c[6], "comdd_y": c[7], "zmp_x": d["zmp"][0, :n], "zmp_y": d["zmp"][1, :n],
        "yaw": d["yaw"][0, :n],
        "support": np.array([SUPPORT_NAMES[int(round(v))]
                             for v in d["phase"][SupportPhase.index("support"), :n]]),
        "ref_vx": d["ref"][0, :n], "ref_vy": d["ref"][1, :n], "ref_wz": d["ref"][2, :n],
        "push_x": d["push"][0, :n], "push_y": d["push"][1, :n],
        "com_ref_x": d["com_ref"][0, :n], "com_ref_y": d["com_ref"][1, :n],
    }
    for side in ("left", "right"):
        for i, k in enumerate(("x", "y", "z", "yaw")):
            table[f"{side}_{k}"] = d[side][i, :n]
    return table


def write_csv(path: Path, table: dict, columns) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        cols = [table[c] for c in columns]
        for row in zip(*cols):
            w.writerow([v if isinstance(v, str) else f"{float(v):.9g}" for v in row])


def write_footsteps(path: Path, placed) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["side", "x", "y", "yaw", "t_land", "t_lift"])
        for f in placed:
            w.writerow([f.side, f"{f.x:.6f}", f"{f.y:.6f}", f"{f.yaw:.6f}", f"{f.t_land:.4f}",
                        "" if math.isnan(f.t_lift) else f"{f.t_lift:.4f}"])


def steady_window(scenario: Scenario) -> tuple[float, float]:
    """The steady part of the first constant non-zero command: 2 steps after it starts (and
    after the initial double support) until it changes, cut to whole sway periods (2 steps)."""
    p = scenario.walking
    sched = scenario.command_schedule() + [(scenario.duration, None)]
    for (t0, v), (t1, _) in zip(sched[:-1], sched[1:]):
        if v is not None and np.max(np.abs(v)) > p.stop_velocity_threshold:
            start = t0 + p.initial_double_support + 2 * p.step_period if t0 == 0 else t0 + 2 * p.step_period
            end = min(t1, scenario.duration)
            sway = 2 * p.step_period
            k = math.floor((end - start) / sway + 1e-9)
            if k >= 1:
                return start, start + k * sway
    return math.nan, math.nan


def compute_metrics(scenario: Scenario, table, st, wall_s: float, fell: bool,
                    reference_connected: bool = True) -> dict:
    from vbdrake.locomotion.support import trajectory_zmp_margins

    p = scenario.walking
    margins = trajectory_zmp_margins(table, p.foot)
    t0, t1 = steady_window(scenario)
    solve = np.array(st.solve_ms) if st.solve_ms else np.array([math.nan])
    metrics = {
        "scenario": scenario.name,
        "sim_time_s": float(table["t"][-1]),
        "wall_s": wall_s,
        "steps": len(st.placed) - 2,
        "foot_length_m": p.foot.length,
        "foot_width_m": p.foot.width,
        "com_height_m": p.com_height,
        "mean_velocity": mean_velocity(table, t0, t1),
        "mean_velocity_window_s": [t0, t1],
        "reference_velocity": ([float(v) for v in scenario.command_schedule()[0][1]]
                               if reference_connected else None),
        "zmp_margin_min_m": float(np.nanmin(margins)) if np.any(np.isfinite(margins)) else math.nan,
        "mpc_solve_ms": {"median": float(np.median(solve)), "p95": float(np.percentile(solve, 95)),
                         "max": float(np.max(solve))},
        "mpc_solves": st.solves,
        "qp_failures": st.qp_failures,
        "fell": fell,
        "final_com": [float(table["com_x"][-1]), float(table["com_y"][-1])],
        "final_speed_mps": float(np.hypot(table["comd_x"][-1], table["comd_y"][-1])),
        "final_support": str(table["support"][-1]),
        "solver": p.solver,
    }
    if scenario.pushes:
        last = max(q.t + q.duration for q in scenario.pushes)
        metrics["pushes"] = [{"t": q.t, "duration": q.duration, "force": list(q.force),
                              "impulse_Ns": [f * q.duration for f in q.force]}
                             for q in scenario.pushes]
        # Walking resumed: the mean velocity over two sway periods starting two steps after
        # the push tracks the command again.
        a = last + 2 * p.step_period
        after = mean_velocity(table, a, a + 4 * p.step_period)
        metrics["velocity_after_push"] = after
        ref = np.array(scenario.command_schedule()[0][1])
        metrics["push_recovered"] = bool(
            not fell and st.qp_failures == 0 and metrics["zmp_margin_min_m"] >= 0
            and np.all(np.isfinite(after)) and abs(after[0] - ref[0]) <= 0.1 * max(abs(ref[0]), 0.05)
            and abs(after[1] - ref[1]) <= 0.05)
    return metrics


# ----------------------------------------------------------------------------------------
# The run's status, metrics.json and its folder
# ----------------------------------------------------------------------------------------
# A run's status, from best to worst (the worst of its sub-runs for a comparison).
def run_status(metrics: dict) -> str:
    """``fell`` if the robot fell; ``failed`` if a controller failed (``qp_failures``,
    ``wbc_failures`` or any other ``*_failures`` count above 0); else ``ok``; or a worse status
    the kind set itself in ``metrics["status"]``."""
    status = "ok"
    for key, value in metrics.items():
        if (key.endswith("_failures") and isinstance(value, (int, float))
                and not isinstance(value, bool) and value > 0):
            status = "failed"
    if metrics.get("fell"):
        status = "fell"
    return worst_status([status, metrics.get("status", "ok")])


def strict_json_value(value):
    """``value`` with every non-finite float made None (JSON null) and numpy scalars and arrays
    made Python ones, recursively: what ``json.dumps(..., allow_nan=False)`` accepts."""
    if isinstance(value, dict):
        return {k if isinstance(k, str) else str(k): strict_json_value(v)
                for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict_json_value(v) for v in value]
    if isinstance(value, np.ndarray):
        return strict_json_value(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_metrics(path: Path, metrics: dict, default=None) -> dict:
    """Write ``metrics`` as strict JSON (NaN and infinities as null); returns what was written
    (as ``json.loads`` of the file gives it back)."""
    data = strict_json_value(metrics)
    Path(path).write_text(json.dumps(data, indent=2, allow_nan=False, default=default) + "\n")
    return data


class RunFolderError(ValueError):
    """The output folder cannot take the run: a file, a folder that is not a run's, a folder
    holding the current one, or a folder another run is writing (its lock is held)."""


RUN_FOLDER_MARKS = ("metrics.json", "scenario.yaml", "diagram.dot")


def check_run_folder(out_dir) -> Path:
    """The absolute path of ``out_dir`` if a run may write it, else RunFolderError: it must
    not be a file, nor the current folder or one holding it, and if it exists it must be empty
    or a run's folder (one of RUN_FOLDER_MARKS in it): a run replaces its folder as a whole."""
    out = Path(os.path.abspath(out_dir))
    if out.is_symlink():
        out = out.resolve()
    if out.exists() and not out.is_dir():
        raise RunFolderError(f"output folder {out_dir} is an existing file, not a folder")
    try:
        cwd = Path.cwd().resolve()
    except OSError:  # the current folder was removed: nothing to hold
        cwd = None
    if out == Path(out.anchor) or (cwd is not None and cwd.is_relative_to(out.resolve())):
        raise RunFolderError(f"output folder {out_dir} holds the current folder (a run "
                             f"replaces its output folder as a whole): name a folder of its own")
    for parent in out.parents:
        if parent.exists():
            if not parent.is_dir():
                raise RunFolderError(f"output folder {out_dir}: {parent} is a file")
            break
    if out.is_dir() and any(out.iterdir()) and not any((out / m).exists()
                                                        for m in RUN_FOLDER_MARKS):
        raise RunFolderError(f"output folder {out_dir} exists and is not a run's folder (it has "
                             f"no {', '.join(RUN_FOLDER_MARKS)}); a run replaces its folder as "
                             f"a whole: name another folder or remove this one")
    return out


class _RunFolderLock:
    """An exclusive ``fcntl.flock`` on ``<out>.lock`` beside the run folder, never waited for:
    a second writer of the same folder gets RunFolderError. The file holds the writer's pid and
    is removed on release (a writer that opened it before the removal sees another inode at the
    path and tries again, so two writers never both hold it)."""

    def __init__(self, out: Path):
        self.out = out
        self.path = out.parent / f"{out.name}.lock"
        self.fd = None

    def __enter__(self):
        import fcntl

        self.out.parent.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                try:
                    holder = os.read(fd, 64).decode(errors="replace").strip()
                finally:
                    os.close(fd)
                raise RunFolderError(
                    f"output folder {self.out} is being written by another run"
                    f"{f' (pid {holder})' if holder else ''}: its lock {self.path} is held")
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                os.ftruncate(fd, 0)
                os.write(fd, f"{os.getpid()}\n".encode())
                self.fd = fd
                return self
            os.close(fd)  # removed by the writer that held it: take the new one

    def __exit__(self, *exc):
        try:
            os.unlink(self.path)
        except OSError:
            pass
        os.close(self.fd)
        self.fd = None


@contextlib.contextmanager
def _sigint_deferred(reraise: bool = True):
    """Hold a SIGINT (Ctrl-C) that comes while the block moves folders, and raise its
    KeyboardInterrupt after the block (``reraise``; else drop it: the caller is stopping
    anyway): a folder is never left half moved."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if caught and reraise:
            if callable(previous):
                previous(signal.SIGINT, None)
            elif previous == signal.SIG_DFL:
                raise KeyboardInterrupt


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux ``renameat2(RENAME_EXCHANGE)``); False if the system
    cannot."""
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    return renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0


def _land(partial: Path, out: Path) -> None:
    """Put the finished ``partial`` folder at ``out``, replacing a folder there as a whole."""
    if not out.exists():
        os.rename(partial, out)
        return
    old = out.parent / f".{out.name}.old-{os.getpid()}"
    if old.exists():
        shutil.rmtree(old)
    if _exchange(partial, out):  # out is the new run at every instant
        shutil.rmtree(partial, ignore_errors=True)
        return
    os.rename(out, old)
    try:
        os.rename(partial, out)
    except BaseException:
        os.rename(old, out)
        raise
    shutil.rmtree(old, ignore_errors=True)


def _aside(partial: Path, out: Path, what: str) -> Path:
    """Move ``partial`` beside ``out`` as ``<out>.<what>-<time>``; returns the new path."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    dest = out.parent / f"{out.name}.{what}-{stamp}"
    if dest.exists():
        dest = out.parent / f"{out.name}.{what}-{stamp}-{os.getpid()}"
    os.rename(partial, dest)
    return dest


def _tidy_leftovers(out: Path) -> None:
    """Under the folder's lock, the partial folders of ``out`` are those of writers that died
    (killed, crashed): renamed ``<out>.crashed-<pid>``. An old folder left by a writer that
    died while replacing ``out`` is put back if ``out`` is missing, else removed."""
    for p in out.parent.glob(f".{glob.escape(out.name)}.partial-*"):
        pid = p.name.rsplit("-", 1)[-1]
        dest = out.parent / f"{out.name}.crashed-{pid}"
        if not dest.exists():
            os.rename(p, dest)
    for p in out.parent.glob(f".{glob.escape(out.name)}.old-*"):
        if out.exists():
            shutil.rmtree(p, ignore_errors=True)
        else:
            os.rename(p, out)


def _with_status(metrics: dict | None, scenario: Scenario, status: str, error: str = None,
                 sim_time_s: float = None) -> dict:
    """``metrics`` (or, if the run got no metrics, the scenario's name, kind and the simulated
    time reached) with ``status`` (and ``error``) after the scenario's name."""
    out = {"scenario": scenario.name, "status": status}
    if error is not None:
        out["error"] = error
    if metrics is None:
        out.update(kind=scenario.kind, sim_time_s=sim_time_s)
    else:
        out.update({k: v for k, v in metrics.items() if k not in ("status", "error")})
    return out


def _mark(exc: BaseException, run_dir) -> None:
    """Tell the caller where the run's folder went (``exc.vbdrake_run_dir``)."""
    try:
        exc.vbdrake_run_dir = run_dir
    except (AttributeError, TypeError):
        pass


def _error_text(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {lines[0]}" if lines else type(exc).__name__


def run_scenario(scenario: Scenario, out_dir, meshcat=None, realtime: bool = False,
                 progress: bool = True, plots: bool = True) -> dict:
    """Build, simulate and write every output file into ``out_dir``; returns the metrics as
    metrics.json holds them (NaN and infinities as None).

    **All or nothing.** The run writes into ``.<name>.partial-<pid>`` beside ``out_dir`` and,
    once it has ended, that folder replaces ``out_dir`` as a whole (no file of an earlier run
    survives; on Linux the two folders are swapped atomically). ``<out_dir>.lock`` (``flock``)
    refuses a second writer of the same folder. ``out_dir`` may be missing, empty or a run's
    folder; a file, a folder that is not a run's or one that holds the current folder is
    refused (:class:`RunFolderError`, a ValueError).

    **Always a metrics.json** (strict JSON) with ``status``: ``ok``, ``fell`` (the robot fell),
    ``failed`` (:func:`run_status`: QP or WBC failures, a kind's own), ``interrupted`` or
    ``error`` (with ``error``: the exception's type and first line).

    **How a run ends.** Simulated to the end or to the fall: the folder lands at ``out_dir``.
    An exception while building or running (a plot's too): the folder still lands, its
    metrics.json says ``error`` (with the metrics computed until then) and ``traceback.txt``
    holds the traceback; the exception is raised again with ``vbdrake_run_dir`` set to
    ``out_dir`` (to ``<out_dir>.error-<time>`` if the folder could not land). A ValueError raised before the simulation starts (the scenario is invalid,
    or a kind's ``build`` refuses its configuration) is bad input: nothing lands, the partial
    folder is removed, ``out_dir`` is left as it was. An interrupt (KeyboardInterrupt, SIGINT)
    leaves ``out_dir`` as it was: the partial folder, with a metrics.json saying
    ``interrupted``, is renamed ``<out_dir>.interrupted-<YYYYmmdd-HHMMSS>`` and the
    KeyboardInterrupt raised again (its ``vbdrake_run_dir`` names that folder). A writer that
    dies (killed, crashed) leaves its ``.<name>.partial-<pid>`` folder and ``out_dir`` as it
    was; the next run into ``out_dir`` renames that folder ``<out_dir>.crashed-<pid>``.
    """
    validate(scenario)
    out = check_run_folder(out_dir)
    with _RunFolderLock(out):
        check_run_folder(out)  # again, under the lock
        _tidy_leftovers(out)
        partial = out.parent / f".{out.name}.partial-{os.getpid()}"
        if partial.exists():  # this pid's, from a writer that died
            shutil.rmtree(partial)
        partial.mkdir()
        state = {"started": False, "metrics": None, "sim_time_s": 0.0, "landed": False}
        try:
            metrics = _run_into(scenario, partial, state, meshcat=meshcat, realtime=realtime,
                                progress=progress, plots=plots)
            metrics = _with_status(metrics, scenario, run_status(metrics))
            with _sigint_deferred():  # an interrupt now comes after the landing
                data = write_metrics(partial / "metrics.json", metrics)
                _land(partial, out)
                state["landed"] = True
            return data
        except KeyboardInterrupt as exc:
            if state["landed"]:  # the run is in place; the interrupt stops the caller
                raise
            with _sigint_deferred(reraise=False):  # already stopping
                partial_metrics = _with_status(state["metrics"], scenario, "interrupted",
                                               sim_time_s=state["sim_time_s"])
                try:
                    write_metrics(partial / "metrics.json", partial_metrics, default=str)
                finally:
                    try:
                        _mark(exc, _aside(partial, out, "interrupted"))
                    except OSError:
                        _mark(exc, partial)
            raise
        except Exception as exc:
            if (isinstance(exc, ValueError) and not state["started"]
                    and getattr(exc, "vbdrake_run_dir", None) is None):
                shutil.rmtree(partial, ignore_errors=True)  # bad input: nothing ran
                raise
            with _sigint_deferred(reraise=False):  # the error is raised, the run stops
                try:
                    (partial / "traceback.txt").write_text(traceback.format_exc())
                    error_metrics = _with_status(state["metrics"], scenario, "error",
                                                 error=_error_text(exc),
                                                 sim_time_s=state["sim_time_s"])
                    try:
                        write_metrics(partial / "metrics.json", error_metrics, default=str)
                    except Exception:  # noqa: BLE001  (a metric JSON cannot hold: the least)
                        write_metrics(partial / "metrics.json", {
                            "scenario": scenario.name, "status": "error",
                            "error": _error_text(exc)})
                    _land(partial, out)
                    _mark(exc, out)
                except Exception:  # noqa: BLE001  (the run's own error is the one to raise)
                    try:
                        _mark(exc, _aside(partial, out, "error"))
                    except OSError:
                        _mark(exc, partial if partial.exists() else None)
            raise


def write_diagram(out: Path, diagram, svg: bool = True) -> None:
    """``diagram.dot``: the diagram's Graphviz text (``GetGraphvizString(max_depth=2)``: the
    top-level systems and the stations' insides); with ``svg``, ``diagram.svg`` beside it when
    Graphviz's ``dot`` is installed (none without it; a ``dot`` that fails warns, and the run
    goes on without the picture)."""
    dot = Path(out) / "diagram.dot"
    dot.write_text(diagram.GetGraphvizString(max_depth=2))
    exe = shutil.which("dot") if svg else None
    if exe is None:
        return
    import subprocess
    import warnings

    try:
        subprocess.run([exe, "-Tsvg", str(dot), "-o", str(dot.with_suffix(".svg"))],
                       check=True, capture_output=True, text=True, timeout=120)
    except (subprocess.CalledProcessError, subprocess.TimeoutExpired, OSError) as exc:
        dot.with_suffix(".svg").unlink(missing_ok=True)
        detail = getattr(exc, "stderr", None) or exc
        warnings.warn(f"diagram.svg not written: {exe} failed: {str(detail).strip()[:300]}",
                      stacklevel=2)


def _run_into(scenario: Scenario, out: Path, state: dict, meshcat=None, realtime=False,
              progress=True, plots=True) -> dict:
    """The run itself, writing into ``out`` (the partial folder); ``state`` tells the caller
    how far it got: ``started`` (the simulation began), ``sim_time_s``, ``metrics`` (once
    computed). Returns the metrics (without ``status``)."""
    from vbdrake.scenario.build import build, components_of
    from vbdrake.viz import plots as vplots

    for component in components_of(scenario):  # one may run several diagrams (a comparison)
        result = component.run(out, run_scenario, meshcat=meshcat, realtime=realtime,
                               progress=progress, plots=plots)
        if result is not None:
            return result
    if meshcat is not None:
        from vbdrake.viz.meshcat_walking import clear_scene

        clear_scene(meshcat)  # one Meshcat may serve several runs (vs-compare, a notebook)
        meshcat.DeleteRecording()
    rd = build(scenario, meshcat)
    state["started"] = True
    write_diagram(out, rd.diagram, svg=plots)  # the SVG a picture as the plots are
    (out / "scenario.yaml").write_text(yaml_dump_typed(scenario))
    simulator = Simulator(rd.diagram)
    context = simulator.get_mutable_context()
    if rd.initialize is not None:
        rd.initialize(context)
    gen_ctx = rd.generator.GetMyContextFromRoot(context)
    state_holder = {}

    def fell_now(root_context) -> bool:
        st = rd.generator.generator_state(gen_ctx)
        c = rd.plant.GetOutputPort("com_state").Eval(rd.plant.GetMyContextFromRoot(root_context))
        feet = np.array([f[:2] for f in st.feet.values()])
        return bool(np.min(np.hypot(*(feet - c[:2]).T)) > scenario.fall_distance)

    if realtime:
        simulator.set_target_realtime_rate(1.0)
    if meshcat is not None:
        from vbdrake.viz.meshcat_walking import frame_walk

        # The replay opens on the robot and where it is to walk; 2 c_z: the robot's height.
        frame_walk(meshcat, scenario.commanded_path() if rd.view_path is None else rd.view_path,
                   top=2.0 * scenario.walking.com_height)
        meshcat.StartRecording(frames_per_second=30.0, set_visualizations_while_recording=True)
    simulator.Initialize()
    wall0 = time.perf_counter()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=scenario.duration, unit="sim s", desc=scenario.name or "run",
                   bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}]")
    # A fall takes longer than 10 ms: the simulation advances in 10 ms pieces and the fall
    # check runs between them (a Simulator monitor would be a Python call at every step).
    check = 0.01
    k, t, shown = 0, 0.0, 0.0
    try:
        while t < scenario.duration - 1e-9:
            k += 1
            status = simulator.AdvanceTo(min(k * check, scenario.duration))
            t = context.get_time()
            state["sim_time_s"] = t
            if bar is not None and (t - shown >= 0.5 or t >= scenario.duration - 1e-9):
                bar.update(t - shown)
                shown = t
            if fell_now(context):
                state_holder["fell"] = t
                break
            if status.reason() == status.ReturnReason.kReachedTerminationCondition:
                break
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - wall0
    table = trajectory_table(rd, context)
    columns = list(TRAJECTORY_COLUMNS)
    if rd.extra_columns is not None:
        extra = rd.extra_columns(context)
        n = len(table["t"])
        for k, v in extra.items():
            table[k] = np.asarray(v)[:n]
            if k not in columns:
                columns.append(k)
    st = rd.generator.generator_state(gen_ctx)
    write_csv(out / "trajectory.csv", table, columns)
    write_footsteps(out / "footsteps.csv", st.placed)
    metrics = compute_metrics(scenario, table, st, wall, "fell" in state_holder,
                              rd.reference_connected)
    metrics["rtf"] = metrics["sim_time_s"] / wall if wall > 0 else math.nan
    state["metrics"] = metrics
    if rd.extra_metrics is not None:
        extra = rd.extra_metrics(table, context)
        extra["fell"] = bool(extra.get("fell", False) or metrics["fell"])
        metrics.update(extra)
    if plots:
        traj = vplots.read_trajectory(out / "trajectory.csv")
        steps = vplots.read_footsteps(out / "footsteps.csv")
        vplots.plot_walk_xy(traj, steps, scenario.walking.foot, out / "walk_xy.png",
                            title=f"{scenario.name}: footsteps, CoM and ZMP")
        vplots.plot_velocities(traj, out / "velocities.png")
        vplots.plot_zmp_support(traj, steps, scenario.walking.foot, out / "zmp_support.png")
    if rd.after_run is not None:
        rd.after_run(out, table, context)
    if meshcat is not None:
        from vbdrake.viz.meshcat_walking import save_replay

        meshcat.StopRecording()
        save_replay(meshcat, out / "replay.html")
    metrics["wall_s_total"] = time.perf_counter() - wall0
    return metrics
