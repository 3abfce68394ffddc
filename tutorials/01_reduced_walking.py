# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Tutorial 1: the reduced walking diagram, built by hand
#
# This is the first thing to run. It builds, one system at a time, the diagram that
# `vbdrake.scenario.build.build` builds for you: Herdt's walking pattern
# generator in closed loop with the *cart-table* robot, drawn live in Meshcat, logged,
# plotted, and checked against two physical facts.
#
# Run it as a notebook (VS Code or Jupytext open the `# %%` cells), or as a script:
#
# ```
# python tutorials/01_reduced_walking.py
# ```
#
# Everything it writes goes to `tutorials/out/` (or to `$VBDRAKE_TUTORIAL_OUT`). Under test,
# `VBDRAKE_TUTORIAL_SHORT=1` shortens the walk from 10 s to 3 s.

# %%
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.patches import Patch, Polygon
from pydrake.geometry import StartMeshcat
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Demultiplexer, LogVectorOutput

from vbdrake.locomotion.support import sole_polygon, support_polygon, zmp_margin
from vbdrake.locomotion.systems import (
    PHASE_CODES,
    CartTablePlant,
    SupportPhase,
    WalkingPatternGenerator,
)
from vbdrake.parameters import WalkingParameters
from vbdrake.values import log_output
from vbdrake.viz.meshcat_walking import WalkingMeshcatVisualizer, save_replay

SHORT = os.environ.get("VBDRAKE_TUTORIAL_SHORT", "") == "1"
DURATION = 3.0 if SHORT else 10.0  # simulated seconds
try:
    HERE = Path(__file__).resolve().parent
except NameError:  # a notebook kernel, started in the tutorials folder
    HERE = Path.cwd()
OUT = Path(os.environ.get("VBDRAKE_TUTORIAL_OUT", HERE / "out"))
OUT.mkdir(parents=True, exist_ok=True)
print(f"simulating {DURATION} s, writing to {OUT}")

# %% [markdown]
# ## The robot's facts
#
# `WalkingParameters` is the one place for the robot's and the generator's numbers (HRP-2
# defaults): CoM height $c_z = 0.814$ m, the sole 0.2172 x 0.138 m, 0.7 s of single and 0.1 s
# of double support per step, 0.8 s standing before the first step, and the MPC's sampling
# period $T = 0.1$ s over a horizon of $N = 16$ samples (1.6 s of preview). Every system below
# reads them from the same object, so they stay consistent.

# %%
params = WalkingParameters()
CONTROL_PERIOD = 0.005  # s: the plant's integration step and the logging rate
REFERENCE_VELOCITY = np.array([0.2, 0.0, 0.0])  # (vx, vy, yaw rate) in the robot frame
print(f"c_z = {params.com_height} m, omega = sqrt(g / c_z) = {params.omega:.3f} 1/s, "
      f"T = {params.sampling_period} s, N = {params.horizon}, "
      f"step period = {params.step_period:.1f} s")

# %% [markdown]
# ## The diagram, system by system
#
# A Drake diagram is a set of systems whose **ports** are wired together in a
# `DiagramBuilder`. Each system declares its input and output ports (name and size);
# `builder.Connect(output_port, input_port)` wires one to another.
#
# **The reference velocity.** What the robot is asked to do: walk forward at 0.2 m/s.
# A `ConstantVectorSource` has one output port holding that 3-vector forever.

# %%
builder = DiagramBuilder()
reference = builder.AddNamedSystem("reference_velocity",
                                   ConstantVectorSource(REFERENCE_VELOCITY))

# %% [markdown]
# **The walking pattern generator** (thesis ch. 3). Herdt's linear MPC: every $T = 0.1$ s it
# solves a QP over the next $N$ samples. Its variables are the CoM jerks in x and y *and the
# positions of the next footsteps*: the footsteps are QP variables, so the generator places
# the feet itself to track the reference velocity (eq. 3.14-3.17). The objective weighs the
# jerk, the CoM velocity error and the ZMP's distance to the foot centres; the constraints
# keep the predicted ZMP inside the support sole (shrunk by a 4 cm security margin) and each
# footstep within the leg's reach. A first, smaller QP plans the trunk and foot yaws
# (eq. 4.17-4.19); here the yaw rate is zero.
#
# Ports: inputs `reference_velocity` (3) and `com_state` (9, the measured CoM position,
# velocity and acceleration: closed loop); outputs `com_reference`, `zmp_reference`,
# `trunk_yaw`, the two foot poses (vectors), and three *abstract* ports holding Python
# objects: `support_phase` (a `SupportPhase`: double or single support, the support side,
# the time in the phase, its duration, the gait cycle), `swing_foot_reference` (a
# `SwingFootReference`: the swinging side, its pose, velocity and acceleration) and
# `footsteps` (a `FootstepPlan`).

# %%
generator = builder.AddNamedSystem("pattern_generator", WalkingPatternGenerator(params))
for i in range(generator.num_input_ports()):
    print("generator input: ", generator.get_input_port(i).get_name())
for i in range(generator.num_output_ports()):
    print("generator output:", generator.get_output_port(i).get_name())

# %% [markdown]
# **The cart-table plant** (thesis eq. 3.5-3.7). The reduced robot: all its mass at the CoM,
# kept at the constant height $c_z$, like a cart on a table whose single leg is the ZMP $p$.
# Per horizontal axis, $\ddot c = \omega^2 (c - p)$ with $\omega = \sqrt{g / c_z}$ (the linear
# inverted pendulum); equivalently the ZMP is $p = c - (c_z / g)\,\ddot c$ (eq. 3.5). The
# robot's control input is where it puts its ZMP. The plant integrates this exactly every
# 5 ms with the ZMP held over the step. Input `zmp` (2), optional `external_force` (2, a push;
# zero when unconnected); outputs `com_state` (9) and the applied `zmp` (2).

# %%
plant = builder.AddNamedSystem("cart_table", CartTablePlant(params, CONTROL_PERIOD))

# %% [markdown]
# **The loop.** The generator commands the ZMP; the plant reports the CoM back, and the next
# MPC sample starts from the *measured* CoM position and velocity.
#
# Why is this loop not an *algebraic loop*? The plant's `com_state` contains the acceleration
# caused by the ZMP applied now, so it depends directly on the `zmp` input (direct
# feedthrough). But the generator's outputs depend on its state and the time only, never on
# its inputs: it reads `com_state` only in its periodic update event, every $T$, and between
# updates its outputs follow the last plan, with the first jerk held (*sample-and-hold*, as on
# the real robot). A cycle of ports is only algebraic if every system on it has direct
# feedthrough; the generator breaks it, so Drake can evaluate the loop in order.

# %%
builder.Connect(reference.get_output_port(), generator.get_reference_velocity_input_port())
builder.Connect(generator.GetOutputPort("zmp_reference"), plant.get_zmp_input_port())
builder.Connect(plant.GetOutputPort("com_state"), generator.get_com_state_input_port())

# %% [markdown]
# ## Meshcat
#
# Meshcat is a 3D viewer in the browser. `WalkingMeshcatVisualizer` is a system with input
# ports only: it draws the feet (left blue, right red), the CoM (a black ball on a stem) and
# the ZMP (a pink disc), with their traces on the ground. Its `com_position` input is a
# 3-vector, but the plant's `com_state` is 9 entries (position, velocity, acceleration):
# a `Demultiplexer([3, 3, 3])` splits it, and its first output is the CoM position p_WCoM.
#
# Open the printed URL in a browser while the simulation runs. When run as a script the
# server stops at exit; the recording saved below as `replay.html` keeps the animation.

# %%
meshcat = StartMeshcat()
print(f"Meshcat: {meshcat.web_url()}")
visualizer = builder.AddNamedSystem("walking_visualizer",
                                    WalkingMeshcatVisualizer(meshcat, params.foot))
com_split = builder.AddNamedSystem("com_state_split", Demultiplexer([3, 3, 3]))
builder.Connect(plant.GetOutputPort("com_state"), com_split.get_input_port())
builder.Connect(com_split.get_output_port(0), visualizer.get_com_position_input_port())
builder.Connect(plant.GetOutputPort("zmp"), visualizer.get_zmp_input_port())
builder.Connect(generator.GetOutputPort("left_foot_pose"),
                visualizer.get_left_foot_pose_input_port())
builder.Connect(generator.GetOutputPort("right_foot_pose"),
                visualizer.get_right_foot_pose_input_port())

# %% [markdown]
# ## Loggers
#
# `LogVectorOutput(port, builder, period)` adds a `VectorLogSink` that samples a vector
# output port every `period` seconds; after the run, `logger.FindLog(context)` holds the
# sample times and the data (one column per sample). A `VectorLogSink` logs vectors only:
# `vbdrake.values.log_output` logs the typed `support_phase` through a small adapter system
# that turns each `SupportPhase` into its *named vector* (`SupportPhase.VECTOR_NAMES`:
# support code, time in phase, duration, cycle), into an ordinary `VectorLogSink`.

# %%
loggers = {
    "com": LogVectorOutput(plant.GetOutputPort("com_state"), builder, CONTROL_PERIOD),
    "zmp": LogVectorOutput(plant.GetOutputPort("zmp"), builder, CONTROL_PERIOD),
    "yaw": LogVectorOutput(generator.GetOutputPort("trunk_yaw"), builder, CONTROL_PERIOD),
    "phase": log_output(generator.GetOutputPort("support_phase"), builder, CONTROL_PERIOD,
                        "phase"),
    "left": LogVectorOutput(generator.GetOutputPort("left_foot_pose"), builder,
                            CONTROL_PERIOD),
    "right": LogVectorOutput(generator.GetOutputPort("right_foot_pose"), builder,
                             CONTROL_PERIOD),
}
for name, logger in loggers.items():
    logger.set_name(f"log_{name}")

# %% [markdown]
# ## Build, and draw the diagram
#
# `Build()` freezes the wiring into one `Diagram`. Its Graphviz string draws the systems and
# the connected ports; it is written to `diagram.dot` (and rendered to SVG when Graphviz's
# `dot` is installed; otherwise paste the `.dot` file into any Graphviz viewer).

# %%
diagram = builder.Build()
diagram.set_name("reduced_walking")
dot_path = OUT / "diagram.dot"
dot_path.write_text(diagram.GetGraphvizString(max_depth=1))
print(f"diagram: {dot_path}")
if shutil.which("dot"):
    subprocess.run(["dot", "-Tsvg", str(dot_path), "-o", str(OUT / "diagram.svg")],
                   check=True)
    print(f"diagram: {OUT / 'diagram.svg'}")

# %% [markdown]
# ## Simulate, recording the Meshcat animation
#
# The `Simulator` advances the diagram's context: the plant's discrete update every 5 ms,
# the generator's MPC every 0.1 s, the visualizer's publish at 30 Hz. With
# `StartRecording`, every transform the visualizer sends is also stored as a keyframe;
# `save_replay` publishes the recording and writes the scene and its animation as one
# self-contained HTML file.

# %%
simulator = Simulator(diagram)
context = simulator.get_mutable_context()
meshcat.StartRecording(frames_per_second=30.0, set_visualizations_while_recording=True)
simulator.Initialize()
simulator.AdvanceTo(DURATION)
meshcat.StopRecording()
replay_path = save_replay(meshcat, OUT / "replay.html")
print(f"replay: {replay_path}")

# %% [markdown]
# ## Read the logs and the footsteps
#
# Each logger's log lives in the root context. The footsteps come from the generator's
# abstract `footsteps` port, evaluated in the generator's own sub-context: a `FootstepPlan`
# with `placed` (every placement so far, the two initial feet first, as
# `Footstep(side, x, y, yaw, t_land, t_lift)`) and `planned` (the MPC's current targets).

# %%
logs = {name: logger.FindLog(context) for name, logger in loggers.items()}
t = logs["com"].sample_times()
n = min(log.data().shape[1] for log in logs.values())
t = t[:n]
data = {name: log.data()[:, :n] for name, log in logs.items()}
p_WCoM = data["com"][0:2].T  # (n, 2) CoM position in world
v_WCoM = data["com"][3:5].T  # (n, 2) CoM velocity in world
zmp = data["zmp"].T  # (n, 2)
yaw = data["yaw"][0]
phase_names = {code: name for name, code in PHASE_CODES.items()}
support = [phase_names[round(code)] for code in data["phase"][SupportPhase.index("support")]]

generator_context = generator.GetMyContextFromRoot(context)
plan = generator.GetOutputPort("footsteps").Eval(generator_context)
print(f"{len(plan.placed)} foot placements ({len(plan.placed) - 2} steps), "
      f"{len(plan.planned)} planned")
for step in plan.placed:
    print(f"  {step.side:5s} x={step.x:+.3f} y={step.y:+.3f} yaw={step.yaw:+.3f} "
          f"landed {step.t_land:.1f} s")

# %% [markdown]
# ## The walk in the xy plane
#
# The footsteps as soles (initial stance outlined green, then numbered; the MPC's planned
# footsteps dashed), the CoM path (black) and the ZMP path (pink), as in the thesis's
# Fig. 4.2. The ZMP jumps from sole to sole while the CoM sways smoothly between them.

# %%
fig = Figure(figsize=(9.0, 4.5))
ax = fig.add_subplot()
colors = {"left": "tab:blue", "right": "tab:red"}
number = 0
for step in plan.placed:
    initial = step.t_land <= 0.0
    ax.add_patch(Polygon(sole_polygon(step.x, step.y, step.yaw, params.foot),
                         facecolor=to_rgba(colors[step.side], 0.25),
                         edgecolor="tab:green" if initial else colors[step.side],
                         lw=2.0 if initial else 1.0))
    if not initial:
        number += 1
        ax.text(step.x, step.y, str(number), ha="center", va="center", fontsize=8,
                color=colors[step.side])
for step in plan.planned:
    ax.add_patch(Polygon(sole_polygon(step.x, step.y, step.yaw, params.foot), fill=False,
                         edgecolor=colors[step.side], ls="--", lw=0.8))
ax.plot(p_WCoM[:, 0], p_WCoM[:, 1], color="black", lw=1.5, label="CoM")
ax.plot(zmp[:, 0], zmp[:, 1], color="deeppink", lw=1.2, label="ZMP")
handles, _ = ax.get_legend_handles_labels()
handles += [
    Patch(facecolor=to_rgba("tab:blue", 0.25), edgecolor="tab:blue", label="left foot"),
    Patch(facecolor=to_rgba("tab:red", 0.25), edgecolor="tab:red", label="right foot"),
    Patch(facecolor="none", edgecolor="tab:green", lw=2.0, label="initial stance"),
    Patch(facecolor="none", edgecolor="gray", ls="--", label="planned by the MPC"),
]
ax.set_aspect("equal", adjustable="datalim")
ax.autoscale_view()
ax.margins(0.05)
ax.set_xlabel("x [m]")
ax.set_ylabel("y [m]")
ax.set_title(f"Reduced walk at {REFERENCE_VELOCITY[0]} m/s for {DURATION:g} s: "
             "footsteps, CoM and ZMP")
ax.grid(True, lw=0.3)
fig.legend(handles=handles, loc="lower center", ncol=6, fontsize=8)
fig.tight_layout(rect=(0, 0.06, 1, 1))
png_path = OUT / "walk_xy.png"
fig.savefig(png_path, dpi=110)
print(f"plot: {png_path}")
fig  # displayed in a notebook; nothing in a script

# %% [markdown]
# ## Two physical facts to check
#
# **The robot walks at the commanded speed.** The MPC tracks the reference velocity on
# average, not at every instant: the CoM speeds up and slows down within each step. So the
# mean of the forward velocity (in the robot frame, $v_R = R_{WR}^T v_W$ with the trunk yaw)
# is taken over a steady window of whole steps: from two steps after the first lift-off
# (past the start-up transient) over whole sway periods (two steps, left and right), here
# 2.4 s to 8.8 s. The 3 s run under test has no room for that; it takes the one whole step
# it has after the first, 1.6 s to 2.4 s.
#
# **The robot does not tip over.** The ZMP must stay inside the support polygon: the
# support sole in single support, the convex hull of both soles in double support (thesis
# §3.1-3.2). Its *margin* is the signed distance to the polygon's boundary, positive inside.
# The QP keeps the ZMP 4 cm inside the sole at its samples, so the minimum margin should be
# about 4 cm (a little less between samples, where the ZMP is not constrained).

# %%
def steady_window(duration: float) -> tuple[float, float]:
    """Whole sway periods from two steps after the first lift-off, or, in a run too short
    for one, the whole steps from one step after it."""
    first_lift = params.initial_double_support
    for steps_in, period in ((2, 2 * params.step_period), (1, params.step_period)):
        start = first_lift + steps_in * params.step_period
        k = int(np.floor((duration - start) / period + 1e-9))
        if k >= 1:
            return start, start + k * period
    raise ValueError(f"a {duration} s run has no whole step to average the velocity over")


t0, t1 = steady_window(DURATION)
window = (t >= t0 - 1e-9) & (t < t1 - 1e-9)
c, s = np.cos(yaw[window]), np.sin(yaw[window])
v_R_x = c * v_WCoM[window, 0] + s * v_WCoM[window, 1]  # forward velocity in the robot frame
mean_velocity_x = float(np.mean(v_R_x))

margins = np.array([
    zmp_margin(zmp[i], support_polygon(support[i], data["left"][:, i], data["right"][:, i],
                                       params.foot))
    for i in range(n)
])
zmp_margin_min_m = float(np.min(margins))

print(f"steady window: {t0:.1f} s to {t1:.1f} s")
print(f"mean_velocity_x={mean_velocity_x:.4f}")
print(f"reference_velocity_x={REFERENCE_VELOCITY[0]:.4f}")
print(f"velocity_error_percent={100 * (mean_velocity_x / REFERENCE_VELOCITY[0] - 1):+.2f}")
print(f"zmp_margin_min_m={zmp_margin_min_m:.4f}")
print(f"zmp_security_margin_m={min(params.zmp_margin_x, params.zmp_margin_y):.4f}")

velocity_ok = abs(mean_velocity_x - REFERENCE_VELOCITY[0]) <= 0.1 * REFERENCE_VELOCITY[0]
balance_ok = zmp_margin_min_m > 0.0
print("walks at the commanded speed (within 10 %):", "yes" if velocity_ok else "NO")
print("ZMP always inside the support polygon:", "yes" if balance_ok else "NO")
if not (velocity_ok and balance_ok):
    raise RuntimeError("the reduced walk failed its physical checks (see above)")

# %% [markdown]
# ## Next
#
# `vbdrake.scenario.build.build` builds this same diagram (plus a push source on
# the plant's `external_force` input) from a YAML scenario in `diagrams/`, and
# `vbdrake.scenarios.run_scenario` runs it and writes the CSV files, plots and metrics.
# Try changing `REFERENCE_VELOCITY` above to `[0.1, 0.05, 0.1]` (sideways and turning), or
# `params.com_height`, and run again.
