"""The planner task of a scenario (``tasks: [!Planner {...}]``): the component that adds the
planner's vector field (thesis ch. 5) to a scenario's diagram.

Its plan (the sub-goals, a field grid per sub-goal, the optimal paths:
:func:`~vbdrake.planning.experiment.make_plan`) is made at build time from the start
(``initial_com``), the goal, the landmark and the scene's obstacles. The diagram gets a
:class:`~vbdrake.planning.systems.PlannerVectorField` (reading the robot's CoM state through
its localization, and the trunk yaw) whose ``vector_field`` drives the generator's
:class:`~vbdrake.planning.systems.VectorFieldPiece` and whose ``command`` starts and stops the
gait (the generator's ``reference_velocity``). The run adds the field's columns, the planner's
metrics (goal error, path lengths against the optimal, rotations, bearing) and its plots.
"""

from __future__ import annotations

import math

from vbdrake.scenario.build import Component


class PlannerTask(Component):
    drives_reference = True

    def __init__(self, config, scenario):
        super().__init__(config, scenario)
        self._plan = None

    def plan(self):
        """The plan (made once, at the first call)."""
        if self._plan is None:
            from vbdrake.planning.experiment import make_plan
            from vbdrake.planning.synthesis import wrap_angle

            sc, cfg = self.scenario, self.config
            try:
                plan = make_plan(sc)
            except ValueError as exc:  # a plan the inputs do not allow: say which they are
                obstacles = ("; with scene.obstacles (center, radius): planner.obstacle_margin, "
                             "shadow_margin, roadmap_spacing, max_subdivision_depth"
                             if sc.scene.obstacles else "")
                raise ValueError(f"{exc} (the plan's inputs: initial_com, planner.landmark, "
                                 f"goal, phi_max, planning_margin, landmark_clearance, "
                                 f"grid_extent, grid_center{obstacles})") from None
            start = plan.start
            los = math.atan2(plan.landmark[1] - start[1], plan.landmark[0] - start[0])
            b0 = float(wrap_angle(los - sc.initial_yaw))
            if abs(b0) > cfg.phi_max:
                raise ValueError(f"initial_yaw {sc.initial_yaw} leaves the landmark out of view: "
                                 f"bearing {b0:.3f} rad from initial_com to planner.landmark, "
                                 f"|bearing| must be <= phi_max {cfg.phi_max}")
            self._plan = plan
        return self._plan

    def pieces(self, asm):
        from vbdrake.planning.systems import VectorFieldPiece

        self.plan()  # a plan the planner cannot serve is refused before anything is built
        return [VectorFieldPiece(self.config)]

    def add(self, asm):
        from vbdrake.planning.systems import PlannerVectorField

        sc, cfg, plan = self.scenario, self.config, self.plan()
        b, gen = asm.builder, asm.generator
        T = sc.walking.sampling_period
        vf = b.AddNamedSystem("planner_vector_field", PlannerVectorField(
            plan.fields, plan.subgoals, cfg, seed=sc.seed, period=T,
            offset=T - sc.control_period, average_samples=round(2 * sc.walking.step_period / T)))
        b.Connect(asm.port("com_state"), vf.GetInputPort("com_state"))
        b.Connect(gen.GetOutputPort("trunk_yaw"), vf.GetInputPort("trunk_yaw"))
        b.Connect(vf.GetOutputPort("vector_field"), gen.GetInputPort("vector_field"))
        b.Connect(vf.GetOutputPort("command"), gen.get_reference_velocity_input_port())
        asm.reference, asm.reference_output = vf, vf.GetOutputPort("command")
        self.logs = {name: asm.log(f"planner_{name}", vf.GetOutputPort(name))
                     for name in ("vector_field", "localization", "status")}
        asm.systems["planner_vector_field"] = vf
        asm.systems["plan"] = plan

    def view_path(self, asm):
        """From the start round the landmark to the goal."""
        return [list(self.scenario.initial_com), list(self.plan().landmark),
                list(self.config.goal)]

    def columns(self, asm, context):
        from vbdrake.planning.experiment import planner_columns

        logs = dict(self.logs, command=asm.loggers["ref"])
        return planner_columns(asm, logs, self.plan(), context)

    def metrics(self, asm, table, context):
        from vbdrake.planning.experiment import planner_metrics

        return planner_metrics(self.scenario, self.plan(), asm.generator, table, context)

    def outputs(self, asm, out, table, context):
        from vbdrake.planning.experiment import planner_plots

        planner_plots(self.scenario, self.plan(), asm.generator, out, table, context)
