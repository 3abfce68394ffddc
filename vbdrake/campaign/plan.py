"""The plan of a campaign: its runs (:class:`RunSpec`) from the grids, the seeds and the
``--set`` texts, their ids, and the inputs a run depends on (the scenario file, the vbdrake
sources). The rules are in the package's docstring (:mod:`vbdrake.campaign`, "The plan").
"""

from __future__ import annotations

import dataclasses as dc
import hashlib
import itertools
import json
import math
from collections.abc import Sequence
from pathlib import Path


@dc.dataclass(frozen=True)
class RunSpec:
    """One run of a campaign: the scenario with these overrides."""

    run_id: str
    index: int  # position in the plan
    scenario: str  # a name of diagrams/ or an absolute path
    overrides: tuple[str, ...]  # KEY=VALUE texts, in the order load_scenario applies them
    swept: tuple[tuple[str, object], ...]  # (grid key, value) of this run
    seed: int

    def command(self) -> str:
        """The ``vbdrake run`` command line that repeats this run."""
        sets = " ".join(f"--set '{o}'" for o in self.overrides)
        return f"vbdrake run {self.scenario} {sets} --no-meshcat"


def _number(text: str, what: str):
    text = text.strip()
    try:
        return int(text)
    except ValueError:
        pass
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"{what}: {text!r} is not a number") from None
    if not math.isfinite(v):
        raise ValueError(f"{what}: {text!r} is not a finite number")
    return v


def _yaml_number(value):
    """The YAML reader leaves ``1e-6`` (no dot) a string: make it the number it means."""
    if isinstance(value, str):
        try:
            v = float(value)
        except ValueError:
            return value
        return v if math.isfinite(v) else value
    return value


def parse_grid(text: str) -> tuple[str, list]:
    """``KEY=START:STOP:STEP`` (STOP included within 1e-9 steps) or ``KEY=[v1, v2, ...]``
    (YAML values) -> (KEY, values). Raises ValueError naming the text."""
    if "=" not in text:
        raise ValueError(f"--grid expects KEY=START:STOP:STEP or KEY=[v1,v2,...], got {text!r}")
    key, raw = (s.strip() for s in text.split("=", 1))
    if not key:
        raise ValueError(f"--grid {text!r} has no key")
    if raw.startswith("["):
        from pydrake.common.yaml import yaml_load

        try:
            values = yaml_load(data=f"value: {raw}")["value"]
        except Exception as exc:
            first = str(exc).splitlines()[0]
            raise ValueError(f"--grid {text!r}: not a YAML list ({first})") from None
        if not isinstance(values, list) or not values:
            raise ValueError(f"--grid {text!r}: expected a non-empty list [v1, v2, ...]")
        return key, [_yaml_number(v) for v in values]
    parts = raw.split(":")
    if len(parts) != 3:
        raise ValueError(f"--grid {text!r}: expected START:STOP:STEP or [v1, v2, ...]")
    start, stop, step = (_number(p, f"--grid {text!r}") for p in parts)
    if step == 0 or (stop - start) * step < 0:
        raise ValueError(f"--grid {text!r}: step {step} does not go from {start} to {stop}")
    n = int(math.floor((stop - start) / step + 1e-9)) + 1
    if n > 100_000:
        raise ValueError(f"--grid {text!r}: {n} points")
    if all(isinstance(v, int) for v in (start, stop, step)):
        return key, [start + i * step for i in range(n)]
    # Rounded so that 0.1 * 3 is written 0.3: the override text, hence the run id, is stable.
    return key, [round(start + i * step, 12) for i in range(n)]


def _value_text(value) -> str:
    """A value as YAML flow text (JSON is YAML): 4, 0.3, true, "a", [0.1, 0.0]."""
    return json.dumps(value)


def run_id(scenario: str, overrides: Sequence[str]) -> str:
    blob = json.dumps({"scenario": scenario, "overrides": list(overrides)}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:12]


def scenario_file(scenario: str) -> Path:
    """The YAML file ``load_scenario(scenario)`` reads."""
    from vbdrake.scenarios import DIAGRAMS_DIR

    path = Path(scenario)
    return (DIAGRAMS_DIR / f"{scenario}.yaml") if not path.suffix else path.resolve()


def file_sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def source_sha256() -> str:
    """A hash of the vbdrake package's Python sources as they are on disk: the code a run
    used, as far as a campaign can tell (run.json keeps the driver's and the worker's)."""
    root = Path(__file__).resolve().parents[1]  # the vbdrake package
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        h.update(str(p.relative_to(root)).encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()


def _non_scalar_field(key: str) -> str | None:
    """The type of the scenario field ``key`` names if it is a list, dict or config block
    (``reference_velocity``, ``walking``), else None."""
    import typing

    from vbdrake.scenarios import Scenario

    node = Scenario
    try:
        for part in key.split("."):
            base, *indices = part.replace("]", "").split("[")
            node = typing.get_type_hints(node)[base]
            for _ in indices:
                node = typing.get_args(node)[0]
    except (KeyError, IndexError, TypeError, NameError):
        return None  # left to the runs, which report what load_scenario says
    if dc.is_dataclass(node) or typing.get_origin(node) in (list, dict):
        return getattr(node, "__name__", None) or str(node)
    return None


def plan_campaign(scenario: str, seeds: int = 1, grids: Sequence[str] = (),
                  sets: Sequence[str] = ()) -> list[RunSpec]:
    """The runs of a campaign, in plan order. Raises ValueError for an unknown scenario, a bad
    ``--set``, an unknown grid key or a malformed grid: values that only a run can judge (a
    negative CoM height) are left to the run, which records its failure."""
    from vbdrake import scenarios

    if seeds < 1:
        raise ValueError(f"--seeds must be at least 1, got {seeds}")
    scenarios.load_scenario(scenario, list(sets))  # the scenario and its --set are valid
    if not Path(scenario).suffix:
        name = scenario
    else:  # a path: absolute, so that a worker in another folder finds it
        name = str(Path(scenario).resolve())
    axes = []
    for text in grids:
        key, values = parse_grid(text)
        scenarios.check_path(scenarios.Scenario, key)
        if key == "seed":
            raise ValueError("the seeds come from --seeds N, not from a grid over seed")
        if key in [k for k, _ in axes]:
            raise ValueError(f"--grid {key} given twice")
        kind = _non_scalar_field(key)
        if kind and not all(isinstance(v, (list, dict)) for v in values):
            example = f"{key}[0]" if kind in ("list", "dict") else f"{key}.FIELD"
            raise ValueError(f"--grid {key}: not a scalar field ({kind}); sweep an element "
                             f"or field ({example}=...), or whole values ({key}=[[...], [...]])")
        axes.append((key, values))
    for text in sets:
        if text.split("=", 1)[0].strip() == "seed":
            raise ValueError("the seeds come from --seeds N, not from --set seed=...")
    plan = []
    for point in itertools.product(*[values for _, values in axes]):
        swept = tuple((key, v) for (key, _), v in zip(axes, point))
        for seed in range(seeds):
            overrides = (*sets, *(f"{k}={_value_text(v)}" for k, v in swept), f"seed={seed}")
            plan.append(RunSpec(run_id(name, overrides), len(plan), name, overrides, swept, seed))
    ids = [s.run_id for s in plan]
    if len(set(ids)) != len(ids):
        raise ValueError("the grid repeats a point (two runs with the same overrides)")
    return plan
