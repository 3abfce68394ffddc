"""State that changes during a simulation lives in the Context: no Python member of any of
vbdrake's systems changes while a scenario's diagram simulates (issue "compose, don't
subclass"; ARCHITECTURE.md, rules of the house).

Three exemptions, each documented on its system: members ending in ``_ms`` (wall-clock
instrumentation, the time a solve or a match took, which no output depends on), the
WholeBodyController's ``qp`` (the solver's workspace: its matrices, its per-stance pattern
cache and diagnostic counters) and the TsdfEstimator's ``pipeline`` (the TSDF volume, tens of
MB, kept out of the Context because a copy per update would cost more than the fusion)."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram

from vbdrake.scenario.build import build
from vbdrake.scenarios import load_scenario

EXEMPT = {("WholeBodyController", "qp"), ("TsdfEstimator", "pipeline")}


def leaves(diagram):
    for s in diagram.GetSystems():
        if isinstance(s, Diagram):
            yield from leaves(s)
        else:
            yield s


def image(v, depth=0):
    """A comparable image of a member's value: Drake objects by identity, arrays by value,
    containers and plain objects recursively (three levels)."""
    if type(v).__module__.startswith("pydrake"):
        return ("drake", id(v))
    if isinstance(v, np.ndarray):
        return ("array", v.shape, v.dtype.str, v.tobytes())
    if isinstance(v, (int, float, complex, str, bytes, bool, type(None))):
        return ("nan",) if v != v else v
    if depth >= 3:
        return (type(v).__name__, id(v))
    if isinstance(v, (list, tuple)):
        return (type(v).__name__, tuple(image(x, depth + 1) for x in v))
    if isinstance(v, (set, frozenset)):
        return (type(v).__name__, len(v), id(v))
    if isinstance(v, dict):
        return ("dict", tuple((repr(k), image(x, depth + 1)) for k, x in v.items()))
    if hasattr(v, "__dict__"):
        return (type(v).__name__, image(vars(v), depth + 1))
    return (type(v).__name__, id(v))


def members(system) -> dict:
    name = type(system).__name__
    return {k: image(v) for k, v in vars(system).items()
            if not k.endswith("_ms") and (name, k) not in EXEMPT}


@pytest.mark.parametrize("name, duration", [
    ("rough-stairs", 0.8),   # humanoid station, WBC, stereo, TSDF, footholds, toe stubs
    ("vs-coupled", 1.5),     # reduced station, camera, features, the visual piece
    ("planner-field", 1.5),  # the planner's field and its piece
])
def test_no_member_of_a_system_changes_during_a_simulation(name, duration):
    built = build(load_scenario(name, [f"duration={duration}"]))
    systems = [s for s in leaves(built.diagram) if type(s).__module__.startswith("vbdrake")]
    assert len(systems) >= 5
    before = {s.get_name(): members(s) for s in systems}
    simulator = Simulator(built.diagram)
    if built.initialize is not None:
        built.initialize(simulator.get_mutable_context())
    simulator.Initialize()
    simulator.AdvanceTo(duration)
    changed = {}
    for s in systems:
        after = members(s)
        keys = sorted(k for k in set(after) | set(before[s.get_name()])
                      if after.get(k) != before[s.get_name()].get(k))
        if keys:
            changed[f"{type(s).__name__} {s.get_name()}"] = keys
    assert changed == {}, f"members changed during the simulation: {changed}"
