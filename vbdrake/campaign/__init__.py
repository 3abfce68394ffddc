"""Campaigns: one scenario run per seed and grid point, on Ray or a local process pool.

``vbdrake sweep SCENARIO [--seeds N] [--grid KEY=START:STOP:STEP | KEY=[v1,v2,...] ...]
[--set KEY=VALUE ...] [--out DIR] [--address ADDRESS] [--engine ray|process] [--timeout S]``

**The plan.** The runs are the cartesian product of the grids (in the order given, the first
grid varying slowest; ``START:STOP:STEP`` includes ``STOP`` within a float tolerance) times
the seeds ``0 .. N-1``, seed varying fastest. A run's overrides are the ``--set`` texts, then
one ``KEY=VALUE`` per grid, then ``seed=i``; its id is a hash of the scenario name and those
overrides, so the same run has the same id in every campaign that contains it.

**The files.** ``DIR/runs/<id>/`` holds the scenario's own output files (``metrics.json``,
``trajectory.csv``, ``footsteps.csv``, ``scenario.yaml`` -- the fully resolved scenario --,
``diagram.dot``; the PNGs and ``diagram.svg`` with ``--plots``) and ``run.json``: overrides,
seed, status (``ok``, ``failed``, ``timeout``), error, wall time, host and the ``vbdrake run``
command that repeats the run. ``DIR/summary.csv`` has one row per run in plan order: the run id, the swept values,
the seed, every scalar of ``metrics.json`` (nested dicts flattened as ``mpc_solve_ms.median``,
lists as ``mean_velocity_0``, ``mean_velocity_1``, ...), the status, the error and the run's
wall time. ``DIR/plot_<metric>.png`` draws each ``--plot-metric`` against each swept value.

**The engines.** Each run is a ``@ray.remote`` task of one CPU on a local Ray cluster started
for the campaign, or on the cluster at ``--address``. Without Ray (or with ``--engine
process``) the same task runs in a ``concurrent.futures.ProcessPoolExecutor``. Either way the
task runs the scenario in a fresh process of its own, forked from a forkserver that imported
pydrake and vbdrake once per worker (a new Ray worker per run, ``max_calls=1``, pays ~1.2 s
of imports each time, longer than a short run), in a temporary folder, and returns the
files' bytes: the driver writes every run folder itself, so the workers need the same
vbdrake install but no shared file system. The driver keeps as many runs in flight as the
cluster has CPUs (Ray's "limit pending tasks" pattern) and leaves the placing to the engine.

**Failures and resuming.** An exception in a run (a grid value the scenario rejects at load,
say ``walking.com_height=-1``) records the run as ``failed`` with the error's first line, and
its traceback in ``traceback.txt``; a run whose process dies (a crash) is ``failed`` too. A
run still going after ``--timeout`` seconds has its process killed, inside a C++ solve as
anywhere, and is recorded as ``timeout`` (with Ray, a task that does not answer either is
cancelled by force). Neither stops the campaign. Started again with the same ``--out``, a
campaign skips every run whose ``run.json`` says ``ok`` for the same overrides and the same
scenario file; the others run again. ``vbdrake sweep`` exits 1 when a run is not ``ok``
(failed or timed out; a run that fell is ``ok`` here, its metrics say ``fell``) unless
``--allow-failures`` is given, 2 for a bad plan, 130 when interrupted.

**Reproducibility.** A run depends only on its scenario file, its overrides and its seed:
repeated anywhere, with ``vbdrake run`` or in another campaign, it gives the same
``metrics.json`` except the metrics that measure time (:func:`is_timing_column`: wall
times, solve times in ms, the real-time factor ``rtf``). A worker whose scenario file differs
from the driver's (a cluster node on another checkout) fails the run instead of running
something else. The code is the other input: ``run.json`` keeps a hash of the vbdrake sources
on the driver and on the worker, and ``vbdrake sweep`` warns about ok runs (new, or kept from
an earlier start) whose sources differ from the driver's.

Examples (``tutorials/02_campaigns.ipynb`` walks through them)::

    # The largest lateral push walk-push survives: a 24-point grid of the push force (N, 0.1 s).
    vbdrake sweep walk-push --grid 'pushes[0].force[1]=0:230:10' --out campaigns/push
    # summary.csv: the largest pushes[0].force[1] whose push_recovered is True.

    # A weight of the MPC against the seeds and the stop time.
    vbdrake sweep walk-forward --seeds 3 --grid walking.zmp_weight=[1e-6,1e-4,1e-2] \\
        --grid stop_time=4:6:1 --set duration=6

    # Localization noise vs a holonomic robot (the planner scenarios, once they exist):
    vbdrake sweep planner-noise --seeds 20 --out campaigns/noise
    vbdrake sweep planner-holonomic --seeds 20 --out campaigns/holonomic

    # On an existing Ray cluster (every node with the same vbdrake checkout installed):
    vbdrake sweep walk-push --grid 'pushes[0].force[1]=0:230:10' --address ray://head:10001
"""

from vbdrake.campaign.cli import add_sweep_parser, cmd_sweep
from vbdrake.campaign.driver import run_campaign
from vbdrake.campaign.plan import RunSpec, parse_grid, plan_campaign, scenario_file
from vbdrake.campaign.summary import (
    CampaignResult,
    RunRecord,
    is_timing_column,
    read_summary,
    write_summary,
)

__all__ = ["CampaignResult", "RunRecord", "RunSpec", "add_sweep_parser", "cmd_sweep",
           "is_timing_column", "parse_grid", "plan_campaign", "read_summary", "run_campaign",
           "scenario_file", "write_summary"]
