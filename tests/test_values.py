"""Typed values on ports (vbdrake.values): their named vectors, and their logging through a
VectorLogSink."""

import copy

import numpy as np
import pytest
from pydrake.common.value import Value
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource

from vbdrake.values import (
    POSE_VECTOR_NAMES,
    AsNamedVector,
    log_output,
    pose_as_vector,
    pose_from_vector,
    vector_names,
)


def test_a_pose_is_logged_as_its_named_vector_row_by_row():
    X = RigidTransform(RollPitchYaw(0.1, -0.2, 0.3), [1.0, 2.0, 3.0])
    v = pose_as_vector(X)
    assert len(v) == len(POSE_VECTOR_NAMES) == 12
    np.testing.assert_array_equal(v.reshape(3, 4), X.GetAsMatrix34())
    assert v[POSE_VECTOR_NAMES.index("py")] == 2.0
    np.testing.assert_array_equal(pose_from_vector(v).GetAsMatrix34(), X.GetAsMatrix34())
    b = DiagramBuilder()
    src = b.AddSystem(ConstantValueSource(Value(X)))
    log = log_output(src.get_output_port(), b, 0.1, "pose")
    vec = b.AddSystem(ConstantVectorSource([1.0, 2.0]))
    log_vec = log_output(vec.get_output_port(), b, 0.1, "vec")
    d = b.Build()
    assert log.get_name() == "log_pose" and log_vec.get_name() == "log_vec"
    adapter = d.GetSubsystemByName("log_pose_vector")
    assert isinstance(adapter, AsNamedVector) and adapter.names == POSE_VECTOR_NAMES
    sim = Simulator(d)
    sim.AdvanceTo(0.35)  # samples at 0, 0.1, 0.2, 0.3
    data = log.FindLog(sim.get_context()).data()
    assert data.shape == (12, 4)
    np.testing.assert_array_equal(data, np.tile(v[:, None], (1, 4)))
    np.testing.assert_array_equal(log_vec.FindLog(sim.get_context()).data()[:, -1], [1.0, 2.0])


def test_a_value_without_a_named_vector_is_refused():
    with pytest.raises(TypeError, match="has no named vector"):
        vector_names(object())
    b = DiagramBuilder()
    src = b.AddSystem(ConstantValueSource(Value[object]("text")))
    with pytest.raises(TypeError, match="str has no named vector"):
        log_output(src.get_output_port(), b, 0.1)



def test_typed_values_are_frozen_and_shared_by_copies():
    from vbdrake.locomotion.systems import SwingFootReference

    ref = SwingFootReference("left", [1, 2, 3, 4], np.zeros(4), np.zeros(4))
    with pytest.raises(ValueError):
        ref.pose[0] = 5.0  # read only
    with pytest.raises(AttributeError):
        ref.side = "right"  # frozen
    assert copy.deepcopy(ref) is ref
    assert SwingFootReference.from_vector(ref.as_vector()) == ref


def _typed_values():
    from vbdrake.locomotion.systems import SupportPhase, SwingFootReference
    from vbdrake.planning.systems import FieldLinearization
    from vbdrake.servo.features import FeatureMeasurement, MarkerDetections

    return [
        SupportPhase.standing(), SupportPhase("single", "right", 0.3, 0.7, 4),
        SupportPhase("double", None, 0.05, 0.1, 2),
        SwingFootReference.none(),
        SwingFootReference("right", [1.0, -0.1, 0.05, 0.2], [0.3, 0, 0.1, 0], [1.0, 0, -2.0, 0]),
        FieldLinearization.stopped(), FieldLinearization(-2.9, [0.4, -1.2], 0.6, -0.8, -1, 0.17),
        FeatureMeasurement.lost(),
        FeatureMeasurement(np.arange(8.0).reshape(4, 2) / 10, [2.0, 2.1, 2.2, 2.3], True),
        MarkerDetections.none([1, 2, 3, 4]),
        MarkerDetections([5, 7], np.arange(16.0).reshape(2, 4, 2) / 20, [False, True], 3.25),
    ]


@pytest.mark.parametrize("value", _typed_values(), ids=lambda v: type(v).__name__)
def test_a_named_vector_has_its_names_and_gives_the_value_back(value):
    v = value.as_vector()
    assert v.shape == (len(type(value).VECTOR_NAMES),)
    assert type(value).from_vector(v) == value
    b = DiagramBuilder()
    src = b.AddSystem(ConstantValueSource(Value[object](value)))
    log = log_output(src.get_output_port(), b, 0.1, "value")
    sim = Simulator(b.Build())
    sim.AdvanceTo(0.15)
    np.testing.assert_array_equal(log.FindLog(sim.get_context()).data()[:, -1], v)


def test_a_support_phase_names_its_feet():
    from vbdrake.locomotion.systems import SupportPhase

    single = SupportPhase("single", "left", 0.1, 0.7, 0)
    assert single.stance == ("left",) and single.swing_side == "right"
    assert single.support_code == 1.0 and not single.is_standing
    walking = SupportPhase("double", None, 0.0, 0.1, 0)
    assert walking.stance == ("left", "right") and walking.swing_side is None
    assert not walking.is_standing and SupportPhase.standing().is_standing
    with pytest.raises(ValueError, match="double support has no support side"):
        SupportPhase("double", "left", 0.0, 0.1, 0)
    with pytest.raises(ValueError, match="single support on 'left' or 'right'"):
        SupportPhase("single", None, 0.0, 0.1, 0)
