"""``vbdrake list | run NAME [--set KEY=VALUE ...] [--out DIR] [--realtime] | sweep NAME ...
| drive [reduced|humanoid] [--duration S]``.

Exit codes: 0 ok; 1 a run that fell or failed (``vbdrake sweep``: a run not ok, unless
``--allow-failures``); 2 bad input (the scenario, an override, ``--out``); 3 an internal error
(one line; the traceback in the run folder's traceback.txt); 130 interrupted.
"""

import argparse
import json
import os
import re
import sys
from pathlib import Path

EXIT_OK, EXIT_RUN_FAILED, EXIT_BAD_INPUT, EXIT_INTERNAL_ERROR, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


def _cmd_list(args) -> int:
    from vbdrake.scenarios import list_scenarios

    for name, desc in list_scenarios().items():
        print(f"{name:24s} {desc}")
    return 0


def _cmd_run(args) -> int:
    from vbdrake.scenarios import load_scenario

    try:
        scenario = load_scenario(args.name, args.set or [])
    except ValueError as exc:
        print(f"vbdrake: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return _run(scenario, args.out, with_meshcat=not args.no_meshcat, realtime=args.realtime,
                quiet=args.quiet)


def _cmd_drive(args) -> int:
    from vbdrake.drive import drive_scenario, key_help

    sets = list(args.set or [])
    if args.duration is not None:
        sets.append(f"duration={args.duration}")
    try:
        scenario = drive_scenario(args.robot, sets)
    except ValueError as exc:
        print(f"vbdrake: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f"vbdrake drive {args.robot}: the sliders set the reference velocity for "
          f"{scenario.duration:g} s, or until End the run is clicked; {key_help()}", flush=True)
    return _run(scenario, args.out, with_meshcat=True, realtime=True, quiet=args.quiet)


def _run(scenario, out_arg, with_meshcat: bool, realtime: bool, quiet: bool) -> int:
    """Run ``scenario`` into ``out_arg`` (default runs/NAME), print its summary; the exit
    code."""
    from vbdrake.scenarios import check_run_folder, run_scenario

    try:
        out = Path(out_arg or Path("runs") / scenario.name)
        check_run_folder(out)  # before Meshcat starts
    except ValueError as exc:
        print(f"vbdrake: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    meshcat = None
    if with_meshcat:
        from pydrake.geometry import Meshcat

        meshcat = Meshcat()
        print(f"Meshcat: {meshcat.web_url()}  (open it in a browser to watch)", flush=True)
    try:
        metrics = run_scenario(scenario, out, meshcat=meshcat, realtime=realtime,
                               progress=not quiet)
    except KeyboardInterrupt as exc:
        where = getattr(exc, "vbdrake_run_dir", None)
        kept = f": {out}/ is as it was; the partial run is in {where}/" if where else ""
        print(f"\nvbdrake: interrupted{kept}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:
        run_dir = getattr(exc, "vbdrake_run_dir", None)
        if isinstance(exc, ValueError) and run_dir is None:  # refused before it ran
            print(f"vbdrake: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        return _internal_error(exc, run_dir)
    keys = ["scenario", "status", "sim_time_s", "wall_s", "steps", "mean_velocity",
            "zmp_margin_min_m", "mpc_solve_ms", "qp_failures", "wbc_failures", "fell"]
    summary = {k: metrics[k] for k in keys if k in metrics}
    for k in ("push_recovered", "velocity_after_push"):
        if k in metrics:
            summary[k] = metrics[k]
    print(json.dumps(summary, indent=1))
    names = [n for n in ("metrics.json", "trajectory.csv", "footsteps.csv", "features.csv")
             if (Path(out) / n).exists()]
    if any(Path(out).glob("*.png")):
        names.append("*.png")
    names += [n for n in ("replay.html", "diagram.dot", "diagram.svg") if (Path(out) / n).exists()]
    print(f"Results in {out}/ ({', '.join(names)})")
    if metrics.get("status") != "ok":
        print(f"vbdrake: the run {metrics.get('status')}", file=sys.stderr)
        return EXIT_RUN_FAILED
    return EXIT_OK


def _internal_error(exc: BaseException, run_dir=None) -> int:
    """One line naming the exception; its traceback in the run folder (or a temporary file)."""
    import tempfile
    import traceback

    if run_dir is not None and (Path(run_dir) / "traceback.txt").exists():
        where = Path(run_dir) / "traceback.txt"
    else:
        fd, name = tempfile.mkstemp(prefix="vbdrake-traceback-", suffix=".txt")
        with os.fdopen(fd, "w") as fh:
            fh.write("".join(traceback.format_exception(exc)))
        where = Path(name)
    lines = str(exc).strip().splitlines()
    text = f"{type(exc).__name__}: {lines[0]}" if lines else type(exc).__name__
    print(f"vbdrake: internal error: {text} (traceback in {where})", file=sys.stderr)
    return EXIT_INTERNAL_ERROR


def _cmd_field(args) -> int:
    from vbdrake.planning.experiment import cmd_field

    return cmd_field(args)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="vbdrake", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p_list = sub.add_parser("list", help="list the scenarios in diagrams/")
    p_list.set_defaults(func=_cmd_list)
    p_run = sub.add_parser("run", help="run a scenario and write its results")
    p_run.add_argument("name", help="scenario name (vbdrake list) or a YAML path")
    p_run.add_argument("--set", action="append", metavar="KEY=VALUE",
                       help="override a scenario field by its dotted path (repeatable)")
    p_run.add_argument("--out", help="output folder (default runs/NAME)")
    p_run.add_argument("--realtime", action="store_true",
                       help="pace the simulation at real time (to watch in Meshcat)")
    p_run.add_argument("--no-meshcat", action="store_true", help="no Meshcat and no replay.html")
    p_run.add_argument("--quiet", action="store_true", help="no progress bar")
    p_run.set_defaults(func=_cmd_run)
    p_drive = sub.add_parser(
        "drive", help="walk the robot in real time where Meshcat's sliders point it",
        description="Walk the robot in real time: Meshcat sliders (and the keys W/S, A/D, Q/E) "
                    "set the reference velocity (vx, vy, yaw rate) within the walking "
                    "envelope; the Stop button (space) sets them to zero, End the run (Esc) "
                    "ends it. Writes the run's folder like vbdrake run.")
    p_drive.add_argument("robot", nargs="?", default="reduced", choices=["reduced", "humanoid"],
                         help="the cart-table robot (default) or the MultibodyPlant humanoid")
    p_drive.add_argument("--duration", type=float, metavar="S",
                         help="simulated seconds (default: the scenario's, 120)")
    p_drive.add_argument("--set", action="append", metavar="KEY=VALUE",
                         help="override a field of diagrams/drive-ROBOT.yaml (repeatable)")
    p_drive.add_argument("--out", help="output folder (default runs/drive-ROBOT)")
    p_drive.add_argument("--quiet", action="store_true", help="no progress bar")
    p_drive.set_defaults(func=_cmd_drive)
    from vbdrake.campaign import add_sweep_parser  # vbdrake sweep: seeds x grids, on Ray

    add_sweep_parser(sub)
    p_field = sub.add_parser("field", help="write the planner's vector field (field.npz, field.png)")
    p_field.add_argument("--goal", required=True, metavar="X,Y")
    p_field.add_argument("--landmark", required=True, metavar="X,Y")
    p_field.add_argument("--phi", required=True, type=float, metavar="RAD", help="bearing limit")
    p_field.add_argument("--extent", type=float, metavar="M", help="half-side of the square grid")
    p_field.add_argument("--out", help="output folder (default runs/field)")
    p_field.set_defaults(func=_cmd_field)
    # let "--goal -3,0" read -3,0 as a value (argparse only knows plain negative numbers)
    p_field._negative_number_matcher = re.compile(r"^-\d*\.?\d+(,-?\d*\.?\d+)?$")
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print("\nvbdrake: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:  # noqa: BLE001  (one line, the traceback in a file)
        return _internal_error(exc, getattr(exc, "vbdrake_run_dir", None))


if __name__ == "__main__":
    sys.exit(main())
