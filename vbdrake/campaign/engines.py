"""Where the runs run: each in a fresh process of its own (:func:`execute_run`), handed to Ray
(:class:`RayEngine`) or a local process pool (:class:`ProcessEngine`) behind one interface
(``slots``, ``submit``, ``wait``, ``result``, ``cancel``, ``close``). The package's docstring
(:mod:`vbdrake.campaign`, "The engines") tells why.
"""

from __future__ import annotations

import os
import socket
import sys
import tempfile
import time
import traceback
from pathlib import Path

from vbdrake.campaign.plan import file_sha256, scenario_file, source_sha256


# ----------------------------------------------------------------------------------------
# One run, in a fresh process forked for it
# ----------------------------------------------------------------------------------------
_RUN_CONTEXT = None  # this worker's multiprocessing context (its forkserver), made once


# What a run imports, loaded once by the forkserver (the components of every chapter).
PRELOAD = ["vbdrake.scenarios", "vbdrake.viz.plots", "vbdrake.scenario.components",
           "vbdrake.planning.task", "vbdrake.servo.task", "vbdrake.perception.task",
           "vbdrake.control.experiment", "vbdrake.terrain.experiment"]


def _run_context():
    """A forkserver that has imported pydrake and vbdrake once, so that every run gets a
    fresh process in milliseconds instead of the ~1.2 s of a new interpreter's imports."""
    global _RUN_CONTEXT
    if _RUN_CONTEXT is None:
        import multiprocessing

        if "forkserver" in multiprocessing.get_all_start_methods():
            _RUN_CONTEXT = multiprocessing.get_context("forkserver")
            _RUN_CONTEXT.set_forkserver_preload(PRELOAD)
        else:
            _RUN_CONTEXT = multiprocessing.get_context("spawn")
    return _RUN_CONTEXT


def _run_in_child(payload: dict, out: str, conn) -> None:
    """The run itself, in its own process: writes into ``out``, sends (status, error, tb)."""
    import multiprocessing
    import threading

    parent = multiprocessing.parent_process()
    if parent is not None:  # the worker died (cancelled, interrupted): do not run on alone
        threading.Thread(target=lambda: (parent.join(), os._exit(1)), daemon=True).start()
    try:
        from vbdrake.scenarios import load_scenario, run_scenario

        sha = file_sha256(scenario_file(payload["scenario"]))
        if payload.get("scenario_sha256") and sha != payload["scenario_sha256"]:
            raise RuntimeError(f"this worker's {scenario_file(payload['scenario'])} differs from "
                               f"the driver's (sha256 {sha[:12]} vs "
                               f"{payload['scenario_sha256'][:12]})")
        scenario = load_scenario(payload["scenario"], list(payload["overrides"]))
        run_scenario(scenario, out, progress=False, plots=payload.get("plots", False))
        conn.send(("ok", "", ""))
    except Exception as exc:  # recorded, never raised: the campaign goes on
        lines = str(exc).strip().splitlines()
        conn.send(("failed", f"{type(exc).__name__}: {lines[0] if lines else ''}",
                   traceback.format_exc()))


def execute_run(payload: dict) -> dict:
    """Run one scenario in a fresh process and a temporary folder; return its status, error,
    wall time and the bytes of the files it wrote.

    ``payload``: scenario, overrides, scenario_sha256 (the driver's file), timeout (s or None),
    plots. This is the Ray task and the process pool's job: everything it needs is in
    ``payload``, everything it produced in the returned dict. The run's process is killed at
    the timeout, wherever it is (inside a C++ solve too); if it dies, the run failed."""
    import types

    ctx = _run_context()
    worker_source = source_sha256()
    status, error, files = "ok", "", {}
    with tempfile.TemporaryDirectory(prefix="vbdrake_run_") as tmp:
        receive, send = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=_run_in_child, args=(payload, tmp, send), daemon=True)
        # The child needs nothing of this process's __main__ (a Ray worker's script, say):
        # hide it, or multiprocessing re-runs that script in every child.
        main = sys.modules["__main__"]
        sys.modules["__main__"] = types.ModuleType("__main__")
        try:
            proc.start()
        finally:
            sys.modules["__main__"] = main
        t0 = time.perf_counter()  # the run's wall time: from its process's start
        send.close()
        timeout = payload.get("timeout")
        try:
            if receive.poll(timeout):
                status, error, tb = receive.recv()
                if tb:
                    files["traceback.txt"] = tb.encode()
            else:
                proc.kill()
                status, error = "timeout", f"timed out after {timeout} s"
        except EOFError:  # the process ended without a word: a crash
            proc.join(5.0)
            status, error = "failed", f"the run's process died (exit code {proc.exitcode})"
        finally:
            receive.close()
            proc.join(10.0)
            if proc.is_alive():
                proc.kill()
        wall_s = time.perf_counter() - t0
        for p in sorted(Path(tmp).rglob("*")):
            if p.is_file():
                files[str(p.relative_to(tmp))] = p.read_bytes()
    return {"status": status, "error": error, "files": files, "wall_s": wall_s,
            "source_sha256": worker_source, "host": socket.gethostname(), "pid": proc.pid}


# ----------------------------------------------------------------------------------------
# Engines: Ray, or a process pool, behind one interface
# ----------------------------------------------------------------------------------------
class RayEngine:
    """Each run a ``@ray.remote`` task of 1 CPU (:func:`execute_run`, which forks the run's
    own process). Starts a local cluster of ``workers`` CPUs, connects to ``address``, or uses
    the Ray already initialized in this process (then left running). ``max_calls=1`` would
    also replace the Ray worker after every run: ~1.2 s of imports each time, for nothing."""

    name = "ray"

    def __init__(self, address: str | None = None, workers: int | None = None,
                 max_calls: int = 0):
        import ray

        self._ray = ray
        self._started = False
        if not ray.is_initialized():
            if address:
                ray.init(address=address, log_to_driver=False)
            else:
                ray.init(address="local", num_cpus=workers or os.cpu_count(), include_dashboard=False,
                         log_to_driver=False)
            self._started = True
        self.slots = max(1, int(ray.cluster_resources().get("CPU", 1)))
        self._task = ray.remote(num_cpus=1, max_calls=max_calls, max_retries=1)(execute_run)

    def submit(self, payload: dict):
        return self._task.remote(payload)

    def wait(self, handles: list, timeout: float) -> list:
        ready, _ = self._ray.wait(handles, num_returns=1, timeout=timeout)
        if ready:  # and every other one ready by now
            ready, _ = self._ray.wait(handles, num_returns=len(handles), timeout=0)
        return ready

    def result(self, handle) -> dict:
        return self._ray.get(handle)

    def cancel(self, handle) -> bool:
        self._ray.cancel(handle, force=True)
        return True

    def close(self, interrupted: bool = False) -> None:
        if self._started:
            self._ray.shutdown()


class ProcessEngine:
    """The fallback: a ``ProcessPoolExecutor`` of ``workers`` spawned processes, each running
    :func:`execute_run` (which forks the run's own process) for one run after another."""

    name = "process"

    def __init__(self, workers: int | None = None):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        self.slots = workers or os.cpu_count() or 1
        self._pool = ProcessPoolExecutor(max_workers=self.slots,
                                         mp_context=multiprocessing.get_context("spawn"))

    def submit(self, payload: dict):
        return self._pool.submit(execute_run, payload)

    def wait(self, handles: list, timeout: float) -> list:
        from concurrent.futures import FIRST_COMPLETED, wait

        done, _ = wait(handles, timeout=timeout, return_when=FIRST_COMPLETED)
        return list(done)

    def result(self, handle) -> dict:
        return handle.result()

    def cancel(self, handle) -> bool:
        return handle.cancel()  # a running job ends at its own timeout

    def close(self, interrupted: bool = False) -> None:
        if interrupted:  # do not wait for the runs in flight (their processes follow)
            for proc in list(getattr(self._pool, "_processes", {}).values()):
                proc.terminate()
        self._pool.shutdown(wait=not interrupted, cancel_futures=True)


def ray_available() -> bool:
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


def make_engine(engine: str = "auto", address: str | None = None, workers: int | None = None):
    """``auto``: Ray if it can be imported, else the process pool."""
    if engine not in ("auto", "ray", "process"):
        raise ValueError(f"--engine must be ray or process, got {engine!r}")
    if engine == "auto":
        engine = "ray" if (ray_available() or address) else "process"
    if engine == "ray":
        if not ray_available():
            raise ValueError("--engine ray: ray is not installed (pip install 'vbdrake[cluster]')")
        return RayEngine(address=address, workers=workers)
    if address:
        raise ValueError("--address needs the ray engine")
    return ProcessEngine(workers=workers)
