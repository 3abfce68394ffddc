"""Drake systems of the rough-terrain walk: the pattern generator's piece that reads the height map,
the head cameras' pose from the robot's kinematics, and the toe-stub monitor."""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import Value
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from vbdrake.control import humanoid_model as hm
from vbdrake.geometry import place
from vbdrake.locomotion.footholds import (
    FootholdConstraint,
    FootholdEvaluator,
    FootholdParameters,
    FootholdPlanner,
)
from vbdrake.locomotion.pieces import Contribution, Piece
from vbdrake.parameters import WalkingParameters
from vbdrake.perception.heightmap import HeightGrid


class FootholdPiece(Piece):
    """The pattern generator on a height map (thesis ch. 6.1, Fig. 6.5), a piece of
    :class:`~vbdrake.locomotion.systems.WalkingPatternGenerator`.

    It declares the generator's input ``height_map`` and adds one constraint set,
    :class:`~vbdrake.locomotion.footholds.FootholdConstraint`: every footstep of the horizon
    inside the safe interval of the map along its direction (no sole half on an edge, none on
    unknown cells). It owns the ``landing_heights`` slot: each landing gets its height from
    the map, each swing an apex above the mapped ground it passes over, and the CoM height
    reference follows the support foot's ground (``com_reference`` z is ``com_height`` above
    it, ramped over the step after each landing).

    ``height_map``: a :class:`~vbdrake.perception.heightmap.HeightGrid` (the TsdfEstimator's
    ``heightmap``), or None. The ground under the feet and the ``known_ground`` polygons
    [(polygon (k, 2) ccw, z)] count as known where the map has nothing: the robot stands there. ``height_bias`` (m) is added to every mapped height: a
    miscalibrated map, to exercise the controller's early-contact compliance (thesis 6.1).
    """

    name = "footholds"
    slots = ("landing_heights",)

    def __init__(self, params: WalkingParameters, footholds: FootholdParameters | None = None,
                 known_ground=(), height_bias: float = 0.0, name: str = "footholds"):
        self.name = name
        self.foot = params.foot
        self.planner = FootholdPlanner(
            FootholdEvaluator(params.foot, footholds),
            (min(params.reachability_x), max(params.reachability_x)),
            params.foot.lateral_separation)
        self.known_ground = [(np.asarray(poly, float), float(z)) for poly, z in known_ground]
        self.height_bias = float(height_bias)
        self._height_map_port = None

    def constraint_sets(self, params):
        return [FootholdConstraint()]

    def declare(self, generator) -> None:
        if self._height_map_port is not None:
            raise ValueError(f"piece {self.name!r} already belongs to a generator")
        self._height_map_port = generator.DeclareAbstractInputPort("height_map",
                                                                   Value[object](None))

    def grid(self, context, st) -> HeightGrid | None:
        """The map of this tick, with the ground under the feet and ``known_ground`` filled
        in where it is unknown."""
        if not self._height_map_port.HasValue(context):
            return None
        hmap = self._height_map_port.Eval(context)
        if hmap is None:
            return None
        grid = HeightGrid(hmap.x, hmap.y, hmap.z + self.height_bias)
        sole = np.asarray(self.foot.corners())
        for side, pose in st.feet.items():
            grid = grid.fill_unknown(place(sole, pose), st.heights[side])
        for poly, z in self.known_ground:
            grid = grid.fill_unknown(poly, z)
        return grid

    def tick(self, generator, context, inputs, memory, activation) -> Contribution:
        grid = self.grid(context, inputs.state)
        planner = self.planner.for_tick(grid, inputs.state.planned)
        return Contribution(extras={"footholds": planner},
                            terrain=planner if grid is not None else None)


class CameraPoses(LeafSystem):
    """The left camera's pose in world (``X_WC``, a ``RigidTransform``) from the plant state:
    the robot's kinematic odometry for the TSDF's ICP, and the ground truth of its ATE."""

    def __init__(self, plant, frame_name: str = hm.LEFT_CAMERA):
        super().__init__()
        self.plant = plant
        self._ctx = plant.CreateDefaultContext()
        self._frame = plant.GetFrameByName(frame_name)
        nx = plant.num_positions() + plant.num_velocities()
        self._state = self.DeclareVectorInputPort("estimated_state", nx)
        self.DeclareAbstractOutputPort("X_WC", lambda: Value(RigidTransform()), self._calc)

    def _calc(self, context, out):
        self.plant.SetPositionsAndVelocities(self._ctx, self._state.Eval(context))
        out.set_value(self._frame.CalcPoseInWorld(self._ctx))


class ToeStubMonitor(LeafSystem):
    """Counts toe stubs: a swing foot hitting the terrain. A stub starts when the foot's
    shell (its volume above the sole) touches anything, or when a sole corner touches with a
    contact normal more than ``max_normal_angle`` from the vertical (the edge or riser of a
    step); overlapping contacts of one foot count once. Publishes every ``period``."""

    def __init__(self, plant, scene_graph, period: float = 0.002,
                 max_normal_angle: float = math.radians(45.0)):
        super().__init__()
        self.plant = plant
        self._scene_graph = scene_graph
        self._feet = {plant.GetBodyByName(hm.FOOT_BODIES[s]).index(): s for s in hm.SIDES}
        self._cos = math.cos(max_normal_angle)
        self._results = self.DeclareAbstractInputPort(
            "contact_results", plant.get_contact_results_output_port().Allocate())
        self._shells = None
        self.events: list[dict] = []
        self._touching = {s: False for s in hm.SIDES}
        self.DeclarePeriodicPublishEvent(period, 0.0, self._check)
        self.DeclareInitializationPublishEvent(self._reset)

    def _reset(self, context):
        self.events.clear()
        self._touching = {s: False for s in hm.SIDES}

    def _shell_ids(self):
        if self._shells is None:
            inspector = self._scene_graph.model_inspector()
            self._shells = {}
            for body, side in self._feet.items():
                frame = self.plant.GetBodyFrameIdOrThrow(body)
                for g in inspector.GetGeometries(frame):
                    if inspector.GetName(g).endswith(hm.FOOT_SHELL):
                        self._shells[g] = side
        return self._shells

    def _check(self, context):
        results = self._results.Eval(context)
        shells = self._shell_ids()
        now = {s: None for s in hm.SIDES}
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            pair = info.point_pair()
            # nhat_BA_W points from B into A: along the force on A.
            for g, body, sign in ((pair.id_A, info.bodyA_index(), 1.0),
                                  (pair.id_B, info.bodyB_index(), -1.0)):
                side = self._feet.get(body)
                if side is None:
                    continue
                n = sign * np.asarray(pair.nhat_BA_W)  # the normal pushing on the foot
                if g in shells:
                    now[side] = "shell"
                elif n[2] < self._cos and now[side] is None:
                    now[side] = "sole corner on an edge"
        t = context.get_time()
        for side in hm.SIDES:
            if now[side] is not None and not self._touching[side]:
                self.events.append({"t": t, "side": side, "what": now[side]})
            self._touching[side] = now[side] is not None
