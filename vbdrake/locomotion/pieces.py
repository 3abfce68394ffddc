"""The pieces of the walking pattern generator: what varies between walking tasks.

:class:`~vbdrake.locomotion.systems.WalkingPatternGenerator` is one Drake system around one
Herdt MPC (thesis ch. 3). What a task adds -- a velocity to track, the planner's vector field,
the visual features, the footholds of a height map -- is a *piece* handed to its constructor,
the way Drake grows a system by constructor arguments rather than by subclassing it:

- a piece brings its objective terms and constraint sets for the position and the
  orientation QP (:meth:`Piece.position_terms` ...), built once into the one program;
- it declares the input ports it reads on the generator (:meth:`Piece.declare`) at
  construction, and remembers what it must in the generator's state, in the Context
  (:meth:`Piece.initial_memory`; :meth:`Piece.tick` returns the new memory), never in its
  own members, which are fixed after construction;
- every MPC tick it returns a :class:`Contribution`: the inputs of its terms, its terms'
  weights and flags for this tick (data, not attributes set in place), and the slot values
  it owns;
- it has an activation: the generator's ``<name>_active`` input port (unconnected: always
  active). Switched on at t_s, :attr:`Activation.since` is t_s, so a piece ramps in from then;
  switched off, its terms cost nothing and its constraint sets have no rows.

Slots: a few things have one owner in a tick. :data:`SLOTS`:

- ``velocity``: the speed objective and whether the robot walks (the velocity term of
  eq. 3.14, the vector field's eq. 5.1, the servo's damping), placed second in the position
  QP's terms, where eq. 3.14 has it;
- ``yaw_target``: eq. 4.17's Theta^0 and the orientation QP's tracking weights;
- ``zmp_constraint``: the variant of the ZMP-in-support constraint (eq. 3.17);
- ``landing_heights``: the ground's height and tilt at each landing and the swing's apex.

Two pieces claiming one slot is an error at construction that names both.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np

from vbdrake.locomotion.terms import FootstepVelocityTerm, VelocityTrackingTerm
from vbdrake.parameters import WalkingParameters

SLOTS = ("velocity", "yaw_target", "zmp_constraint", "landing_heights")


@dc.dataclass(frozen=True)
class Activation:
    """A piece's activation in one tick: ``since`` is the time it was last switched on (0 for a
    piece active from the start)."""

    since: float


@dc.dataclass
class TickInputs:
    """What every piece sees at a tick: the time, the generator's state before the tick (read
    only), the reference velocity input and the measured CoM state (9, or None open loop)."""

    t: float
    state: object  # GeneratorState
    reference_velocity: np.ndarray
    com_state: np.ndarray | None


@dc.dataclass
class Contribution:
    """What a piece gives one tick of the MPC.

    ``extras``: inputs of its terms (``HorizonProblem.extras``, by key; two pieces may not give
    one key). ``weights``: term name -> weight this tick. ``flags``: named switches of its
    terms' and constraint sets' variants. ``memory``: its memory after the tick (kept in the
    Context). The slot values, each given only by the slot's owner: ``walk`` and
    ``lateral_hint`` (``velocity``), ``yaw_target`` (``yaw_target``: a scalar or (N,) array,
    or None), ``terrain`` (``landing_heights``)."""

    extras: dict = dc.field(default_factory=dict)
    weights: dict = dc.field(default_factory=dict)
    flags: dict = dc.field(default_factory=dict)
    memory: object = None
    walk: bool | None = None
    lateral_hint: float | None = None
    yaw_target: object = None
    terrain: object = None


class Piece:
    """A part of the pattern generator's MPC (see the module doc). Subclass it to make a new
    kind of piece; the generator itself is never subclassed.

    ``name`` names the piece (its activation port is ``<name>_active``, its memory is kept under
    it); ``slots`` the slots it owns (:data:`SLOTS`); ``relax_soft``: the MPC solves a tick that is
    infeasible once more without the soft constraint sets
    (:class:`~vbdrake.locomotion.mpc.HerdtMpc`).
    """

    name: str = "piece"
    slots: tuple = ()
    relax_soft: bool = False

    def position_terms(self, params: WalkingParameters) -> list:
        """Objective terms of the position QP. The ``velocity`` owner's first term takes the
        velocity term's place (second, after the jerk)."""
        return []

    def constraint_sets(self, params: WalkingParameters) -> list:
        """Constraint sets of the position QP. The ``zmp_constraint`` owner's first set
        replaces :class:`~vbdrake.locomotion.constraints.ZmpSupportConstraint`."""
        return []

    def yaw_terms(self, params: WalkingParameters) -> list:
        return []

    def yaw_constraint_sets(self, params: WalkingParameters) -> list:
        return []

    def declare(self, generator) -> None:
        """Declare the input ports this piece reads on ``generator`` (at its construction)."""

    def initial_memory(self):
        """The piece's memory at t = 0 (kept in the generator's state), or None."""
        return None

    def tick(self, generator, context, inputs: TickInputs, memory,
             activation: Activation) -> Contribution:
        """This tick's contribution of an active piece (``memory``: its memory before)."""
        return Contribution(memory=memory)


class VelocityPiece(Piece):
    """Track the ``reference_velocity`` input (eq. 3.14's velocity term), and, with
    ``footstep_velocity_weight`` > 0, the velocity the footsteps carry over a stride
    (:class:`~vbdrake.locomotion.terms.FootstepVelocityTerm`). The weights default to the
    walking parameters'. The robot walks while the reference is non-zero."""

    name = "velocity"
    slots = ("velocity",)

    def __init__(self, weight: float | None = None, footstep_velocity_weight: float | None = None):
        self.weight = weight
        self.footstep_velocity_weight = footstep_velocity_weight

    def position_terms(self, params: WalkingParameters) -> list:
        w = params.velocity_weight if self.weight is None else self.weight
        fw = (params.footstep_velocity_weight if self.footstep_velocity_weight is None
              else self.footstep_velocity_weight)
        terms = [VelocityTrackingTerm(w)]
        if fw > 0.0:
            terms.append(FootstepVelocityTerm(fw))
        return terms


SHAREABLE = ("velocity", "yaw_target")  # slots pieces of one exclusive group may share


def check_slots(pieces, exclusive=()) -> dict:
    """slot -> the pieces that own it (in order). Two pieces may claim one slot only if they
    are declared exclusive (never active together: a mission's phases, ``exclusive`` groups of
    piece names) and the slot is one of :data:`SHAREABLE`; otherwise a ValueError names both.
    Also refused: two pieces with one name, a slot that does not exist, an unknown name in
    ``exclusive``."""
    owners: dict = {}
    names: dict = {}
    for piece in pieces:
        if piece.name in names:
            raise ValueError(f"WalkingPatternGenerator: two pieces are named {piece.name!r} "
                             f"({type(names[piece.name]).__name__} and {type(piece).__name__})")
        names[piece.name] = piece
    groups = [set(g) for g in exclusive]
    for g in groups:
        unknown = sorted(g - set(names))
        if unknown:
            raise ValueError(f"WalkingPatternGenerator: exclusive names {unknown[0]!r}, which is "
                             f"no piece (pieces: {', '.join(names)})")
    for piece in pieces:
        for slot in piece.slots:
            if slot not in SLOTS:
                raise ValueError(f"WalkingPatternGenerator: piece {piece.name!r} claims an "
                                 f"unknown slot {slot!r} (slots: {', '.join(SLOTS)})")
            for other in owners.get(slot, []):
                apart = any({other.name, piece.name} <= g for g in groups)
                if not (apart and slot in SHAREABLE):
                    raise ValueError(
                        f"WalkingPatternGenerator: pieces {other.name!r} "
                        f"({type(other).__name__}) and {piece.name!r} "
                        f"({type(piece).__name__}) both claim the {slot!r} slot; give it to one"
                        + (" or declare them exclusive" if slot in SHAREABLE else ""))
            owners.setdefault(slot, []).append(piece)
    return owners


def merge(contributions: dict, owners: dict, horizon: int) -> dict:
    """The keyword arguments of :func:`~vbdrake.locomotion.gait.mpc_tick` from the active
    pieces' contributions (piece name -> Contribution): extras, weights and flags merged (a
    key given twice is an error naming both pieces), slot values from their active owner only
    (``owners``: slot -> its pieces, :func:`check_slots`)."""
    out = {"extras": {}, "weights": {}, "flags": {}}
    given: dict = {}
    for name, c in contributions.items():
        for field in ("extras", "weights", "flags"):
            for key, value in getattr(c, field).items():
                if (field, key) in given:
                    raise ValueError(f"WalkingPatternGenerator: pieces {given[field, key]!r} and "
                                     f"{name!r} both set {field} {key!r}")
                given[field, key] = name
                out[field][key] = value

    def owned(slot, attr):
        active = [p for p in owners.get(slot, []) if p.name in contributions]
        if len(active) > 1:
            raise ValueError(f"WalkingPatternGenerator: pieces {active[0].name!r} and "
                             f"{active[1].name!r} are both active, and both own the {slot!r} "
                             f"slot: they were declared exclusive")
        return getattr(contributions[active[0].name], attr) if active else None

    out["walk"] = owned("velocity", "walk")
    out["lateral_hint"] = owned("velocity", "lateral_hint")
    out["terrain"] = owned("landing_heights", "terrain")
    target = owned("yaw_target", "yaw_target")
    if target is not None:  # one shape: the heading target at each horizon sample
        target = np.broadcast_to(np.asarray(target, float), (horizon,)).copy()
    out["yaw_target"] = target
    return out
