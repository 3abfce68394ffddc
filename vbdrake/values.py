"""Typed values on ports, and how they are logged.

The systems pass what they compute as typed abstract values, the way Drake passes a
``RigidTransform`` or a ``FramePoseVector``: small frozen dataclasses, each beside the system
that makes it (:class:`~vbdrake.locomotion.systems.SupportPhase`,
:class:`~vbdrake.locomotion.systems.SwingFootReference`,
:class:`~vbdrake.planning.systems.FieldLinearization`,
:class:`~vbdrake.servo.features.FeatureMeasurement`), and ``pydrake.math.RigidTransform`` for
camera poses. :class:`NamedValue` is their base: each also has a *named vector*, its numbers
in a fixed order under fixed names (:attr:`NamedValue.VECTOR_NAMES`), for logging only.

Logging. Drake's ``VectorLogSink`` logs vector ports only, and keeps its log in the Context.
:func:`log_output` logs any port: a vector port as ``LogVectorOutput`` does; an abstract port
of a :class:`NamedValue` or a ``RigidTransform`` through :class:`AsNamedVector`, a stateless
system that turns the value into its named vector, into an ordinary ``VectorLogSink``. Why
this and not a logger of typed values of our own: a logger's samples are state that publish
events write, which a Python LeafSystem can only keep in its members (outside the Context) or
in a cache entry written against its semantics; the adapter keeps the log where Drake keeps
it, with ``FindLog(context)``, the same sample times as before, and numeric arrays for the
metrics. And not a second, numeric output port beside each typed one: two ports of one
meaning would drift apart.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem, PortDataType
from pydrake.systems.primitives import LogVectorOutput


def frozen_array(values, shape=None) -> np.ndarray:
    """A read-only float copy of ``values`` (reshaped to ``shape``): the array fields of the
    frozen values cannot be written in place."""
    a = np.array(values, dtype=float)
    if shape is not None:
        a = a.reshape(shape)
    a.setflags(write=False)
    return a


class NamedValue:
    """Base of the typed values on ports (frozen dataclasses, ``eq=False``): their named
    vector (:attr:`VECTOR_NAMES`, :meth:`as_vector`, :meth:`from_vector`), equality by it, and
    no copy (a value is never changed once made, so a Context clone may share it)."""

    VECTOR_NAMES: ClassVar[tuple[str, ...]] = ()

    def as_vector(self) -> np.ndarray:
        """The value's numbers, in the order of :attr:`VECTOR_NAMES`."""
        raise NotImplementedError

    @classmethod
    def from_vector(cls, v):
        """The value of a named vector (:meth:`as_vector`'s inverse)."""
        raise NotImplementedError

    @classmethod
    def index(cls, name: str) -> int:
        """The position of ``name`` in the named vector (a row of its log)."""
        return cls.VECTOR_NAMES.index(name)

    def __eq__(self, other):
        if type(other) is not type(self):
            return NotImplemented
        return bool(np.array_equal(self.as_vector(), other.as_vector(), equal_nan=True))

    __hash__ = None

    def __copy__(self):
        return self

    def __deepcopy__(self, memo):
        return self


# A RigidTransform's named vector: [R | p] row by row, the 12 entries of GetAsMatrix34().
POSE_VECTOR_NAMES = ("r00", "r01", "r02", "px", "r10", "r11", "r12", "py",
                     "r20", "r21", "r22", "pz")


def pose_as_vector(X: RigidTransform) -> np.ndarray:
    """A pose's named vector (:data:`POSE_VECTOR_NAMES`)."""
    return X.GetAsMatrix34().ravel()


def pose_from_vector(v) -> RigidTransform:
    """The pose of a named vector (:func:`pose_as_vector`'s inverse)."""
    return RigidTransform(np.asarray(v, float).reshape(3, 4))


def vector_names(value) -> tuple[str, ...]:
    """The names of a value's named vector; TypeError for a value that has none."""
    if isinstance(value, RigidTransform):
        return POSE_VECTOR_NAMES
    if isinstance(value, NamedValue):
        return type(value).VECTOR_NAMES
    raise TypeError(f"{type(value).__name__} has no named vector (a NamedValue or a "
                    f"RigidTransform has)")


def as_vector(value) -> np.ndarray:
    """A value's named vector."""
    return pose_as_vector(value) if isinstance(value, RigidTransform) else value.as_vector()


class AsNamedVector(LeafSystem):
    """A typed value as its named vector, for logging (see the module doc).

    .. pydrake_system::

        name: AsNamedVector
        input_ports: [value]
        output_ports: [vector]

    ``model_value``: an AbstractValue of the port to log (``port.Allocate()``) holding a
    :class:`NamedValue` or a ``RigidTransform``; ``vector`` has its :func:`vector_names`
    (:attr:`names`). No state, no events: the output follows the input at whatever time it
    is evaluated.
    """

    def __init__(self, model_value: AbstractValue):
        super().__init__()
        self.names = vector_names(model_value.get_value())
        self._value = self.DeclareAbstractInputPort("value", model_value)
        self.DeclareVectorOutputPort("vector", BasicVector(len(self.names)), self._calc)

    def _calc(self, context, out):
        out.SetFromVector(as_vector(self._value.Eval(context)))


def log_output(port, builder, period: float, name: str | None = None):
    """A ``VectorLogSink`` logging ``port`` every ``period`` s (``LogVectorOutput``'s): a vector
    port directly, an abstract port of a :class:`NamedValue` or a ``RigidTransform`` through an
    :class:`AsNamedVector` (its rows :func:`vector_names`). ``name``: the logger is named
    ``log_<name>`` (the adapter ``log_<name>_vector``)."""
    if port.get_data_type() == PortDataType.kVectorValued:
        logger = LogVectorOutput(port, builder, period)
    else:
        adapter = builder.AddSystem(AsNamedVector(port.Allocate()))
        if name is not None:
            adapter.set_name(f"log_{name}_vector")
        builder.Connect(port, adapter.get_input_port())
        logger = LogVectorOutput(adapter.get_output_port(), builder, period)
    if name is not None:
        logger.set_name(f"log_{name}")
    return logger
