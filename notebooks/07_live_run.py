# %% [markdown]
# # 07 The live run (Section 5, Figures 20-28, Table 11)
#
# The whole loop of the paper's real-environment application: a top-view frame; the CNN finds the
# robot and the target; the 30 cm plot grid is drawn from the target (equations 2-4, Figure 20); the
# robot's heading is measured and corrected to a grid direction (Figures 21-22), then its position
# onto the nearest plot centre (Figure 23); the zone mapping turns the real situation into a state of
# the virtual 16x16 room with the goal in its corner (Figures 26-27), where the trained HSP-DQN plans
# the path (Figure 28). Each action then goes over the radio link; the host waits until the robot
# reports idle and two frames agree on its pose, re-detects it, corrects any deviation, and takes the
# next action from the policy at the state actually reached, until the robot stands on the target's plot.
#
# By default the robot is the **simulated robot** behind a real pty (started here, ended by its process
# id) and the camera is the **simulated camera** rendering its true pose; the link injects the faults
# named below. The robot's calibration comes from notebook 06's file. With `port` and `camera` set, the
# same code drives a real robot (the CLI `python -m hsp_lib.robot.live --port ... --camera ...` does the same
# outside Jupyter).
#
# **The camera is a real rig's, and the cells come from the floor.** The simulated camera is by
# default a *hidden* real-rig camera (`sim_camera_model = "hidden"`): a few degrees off vertical, hung
# at the wrong height, with a wide-angle lens's barrel distortion, all drawn from `floor_camera_seed`
# and never read by the kit. Notebook 06 calibrated that very camera from the printed board and wrote
# the floor section of the calibration file; the run measures through it (`grid_step = "floor"`): the
# robot's and the target's centres become floor cm, the heading is measured on the floor, the plots
# are 30 cm squares laid out on the floor from the target, and every correction and move is in floor
# cm. The paper's own mode stays as `grid_step = "box"`: equation (2) takes the 30 cm step from the
# robot's detector box (30/16 of its side) and maps the whole image with that one px/cm scale. That is
# exact only for a perfect camera straight above the floor; through a tilted, distorted lens the scale
# differs across the image, so cells far from the target come out wrong. The comparison below
# measures both modes on held-out frames of this camera, and the run is checked against the
# simulator's true positions.
#
# Choices where the paper is silent (parameters below): the tolerances that end a correction, the
# "has it stopped" test (the robot's own status plus two agreeing frames, in place of the paper's
# background difference), the heading method (`robust`; the paper's Figure 21 algorithm is
# `paper`, compared in notebook 05), and what to do when the greedy plan cannot be driven. Two
# things break it: the trained HSP-DQN solves 92.95 % of the 780 virtual starts (notebook 03), so from
# some states its argmax loops (turns on the spot, or bumps into a wall of the virtual room); and the
# virtual room (14 x 14 cells) is larger than the arena (7 x 5 plots at the paper's camera), so a plan
# that is fine in the virtual room can leave the real floor. `planner = "repair"` keeps the greedy
# plan wherever it is drivable and otherwise skips an action that would revisit a state or leave the
# real grid, taking the next-best action by Q there (a depth-first search ordered by the network's
# Q-values). `planner = "greedy"` is the paper's description taken literally. The coverage cell below
# counts, over every situation an arena of this size can present, how often the greedy plan is
# drivable and how often the repaired one reaches the target. Table 11's "decoding by the robot" cannot be timed from the host:
# the kit's "sending the motion signal" is the whole round trip, send to ACK, which includes it.
#
# **Boxes on the floor.** A second run puts two boxes (`boxes_cm`, 20 cm square, 12 cm high, blue:
# `hsp_lib.vision.boxes.BOX`) between the robot and the target. The camera finds them by colour in the
# first frame and marks their plots blocked; the simulated robot stops at a box it is driven into (a
# bump, which the session reports as a fault and ends the run on). The kit has no network trained with
# obstacles yet, so the run plans with `box_planner = "guarded"`: the empty-room HSP-DQN's greedy plan
# when it keeps off the blocked plots, otherwise at every step the network's preferred action among
# those that keep a shortest path over the free plots (a BFS over them); the network is a pluggable
# source (`hsp_lib.robot.planner.QSource`) that an obstacle-trained one can replace
# (docs/obstacles.md).

# %% tags=["parameters"]
results_dir: str = ""                 # where figures, tables, metrics and the run log go (empty: the git-ignored results/scratch/; relative: from the repo root)
port: str = ""                        # serial port of a real robot's RF controller; empty starts the simulated robot
camera: str = ""                      # camera of a real rig (index, file or URL); empty uses the simulated camera
robot_id: int = 1                     # robot id in the radio frames
model_dir: str = "results/runs/16x16/hsp-dqn/seed0"  # the trained HSP-DQN (notebook 02)
calibration_file: str = "calibration/calibration.json"  # under results_dir, written by notebook 06
sim_camera_model: str = "hidden"      # simulated camera: hidden (a real rig's: tilt, height error, distortion from
                                      # floor_camera_seed, calibrated by notebook 06) or perfect (the kit's ideal renders)
floor_camera_seed: int = 0            # the hidden camera's seed: notebook 06's (the camera it calibrated)
floor_tilt_max_deg: float = 8.0       # the hidden camera's tilt bound, degrees off vertical: notebook 06's
grid_step: str = "floor"              # floor (cells, corrections and moves in floor cm through the calibration file's
                                      # floor section) or box (the paper's equation 2: the step from the robot's box)
n_compare_scenes: int = 100           # held-out frames of this camera on which the box and floor modes are compared
sim_seed: int = 0                     # simulated robot's seed: use the one notebook 06 calibrated
sim_pose: list[float] = [45.0, 40.0, 200.0]  # simulated robot's start (x cm, y cm, heading degrees)
target_cm: list[float] = [150.0, 100.0]  # simulated target marker (x cm, y cm)
sim_time_scale: float = 5.0           # simulated seconds per wall second
p_loss: float = 0.1                   # simulated radio: probability a frame to the robot is lost
p_corrupt: float = 0.02               # simulated radio: probability a frame has a byte flipped
p_ack_loss: float = 0.1               # simulated radio: probability the robot's reply is lost
p_drop_frame: float = 0.05            # simulated camera: probability a frame is missing
p_black_frame: float = 0.02           # simulated camera: probability a frame is black
heading_method: str = "robust"        # robust or paper (Figure 21 as printed)
planner: str = "repair"               # greedy (argmax Q only, may loop) or repair (greedy, loops skipped)
turn_tolerance_deg: float = 4.0       # a heading this close to the grid direction needs no turn
position_tolerance_cm: float = 3.0    # a centre this close to the plot centre needs no move
reply_timeout_s: float = 0.25         # radio: wait for an answer before a retry (Table 11 gives 100-150 ms a way)
boxes_cm: list[list[float]] = [[90.0, 70.0], [120.0, 100.0]]  # the box run: boxes (x cm, y cm) on the simulated
                                      # floor between the robot and the target; [] leaves the box run out
box_planner: str = "guarded"          # the box run's planner: guarded (network under a BFS guard) or repair

# %%
import json
from pathlib import Path

import cv2
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import torch
from IPython.display import Image, display

from hsp_lib.kit.record import Recorder
from hsp_lib.robot import liveplot
from hsp_lib.robot import report as paper_report
from hsp_lib.robot.calibration import Calibration
from hsp_lib.robot.live import FLOOR_MATCH_PX, TABLE11_STAGES, LiveConfig, check_log, live_floor, run_live
from hsp_lib.robot.simrobot import SimParams
from hsp_lib.vision import floorcal_eval
from hsp_lib.vision.detector import load_detector

if bool(port) != bool(camera):
    raise ValueError("give both port and camera for a real robot, or neither for the simulator")
if len(sim_pose) != 3 or len(target_cm) != 2:
    raise ValueError("sim_pose is [x_cm, y_cm, heading_deg] and target_cm is [x_cm, y_cm]")
torch.set_num_threads(1)
rec = Recorder("07_live_run", results_dir)
simulated = not port
if not (rec.root / calibration_file).exists():
    raise FileNotFoundError(f"{rec.root / calibration_file}: no calibration there; run notebook 06 first with the same "
                            "results_dir (notebook 07 reads the calibration 06 writes)")
calibration = Calibration.load(rec.root / calibration_file)
# the run's calibration (the floor section, or none for the box step) and the simulated camera; on the
# simulator the floor section must be this camera's (a board at a fresh place reprojects within a px)
live_calibration, cam_model, reproj = live_floor(calibration, grid_step, sim_camera_model if simulated else None,
                                                 floor_camera_seed, floor_tilt_max_deg, where=str(rec.root / calibration_file))
floor = live_calibration.floor
if reproj is not None:
    rec.metric("floor_reprojection_px", reproj)
cfg = LiveConfig(heading_method=heading_method, turn_tolerance_deg=turn_tolerance_deg,
                 position_tolerance_cm=position_tolerance_cm, planner=planner)
sim = SimParams(robot_id=robot_id, seed=sim_seed, x=sim_pose[0], y=sim_pose[1], heading=sim_pose[2],
                time_scale=sim_time_scale, p_loss=p_loss, p_corrupt=p_corrupt, p_ack_loss=p_ack_loss)
print(live_calibration if floor is None else f"{live_calibration.counts_per_cm:.3f} counts/cm, "
      f"{live_calibration.counts_per_deg:.3f} counts/deg; floor calibration: {floor.source}")
if cam_model is not None:
    print(f"hidden camera (never read by the kit): tilt {cam_model.tilt_deg:.2f} deg, height {cam_model.height_cm:.1f} cm, "
          f"k1 {cam_model.dist[0]:.3f}" + ("" if floor is None else
                                           f"; recovered by notebook 06: tilt {floor.camera_pose()['tilt_deg']:.2f} deg"))
rec.metric("sim_camera_model", sim_camera_model if simulated else "real")
rec.metric("grid_step", grid_step)


def rgb(img):
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


# %% [markdown]
# ## Why floor cm: the paper's box step and the floor calibration on this camera
# Held-out frames (the detector never trained on them) seen through the run's camera, each perceived
# in both modes: the paper's box step (equation 2, one px/cm scale) and the floor calibration. A cell
# is counted when the true centre lies at least 1 cm inside its plot and on the grid, a direction
# when the true heading is at least 3 degrees inside its quarter; the centre error is the robot's
# position relative to the target on the floor.

# %%
compare = None
if simulated and n_compare_scenes > 0:
    det = load_detector()
    scenes = floorcal_eval.render_scenes(cam_model, n_compare_scenes, seed=17_000 + 1000 * floor_camera_seed)
    modes = {"box step (paper, equation 2)": None}
    matches = calibration.floor is not None and floorcal_eval.check_reprojection(calibration.floor, cam_model) < FLOOR_MATCH_PX
    if matches:                          # the file's floor section is this camera's
        modes["floor calibration (default)"] = calibration.floor
    res = floorcal_eval.evaluate(det, scenes, modes)
    compare = pd.DataFrame([{"mode": k, **floorcal_eval.summarise(v)} for k, v in res.items()])
    cols = ["mode", "scenes", "found_pct", "centre_err_mean_cm", "centre_err_p99_cm", "wrong_cell_pct",
            "wrong_cell_all_pct", "wrong_direction_pct", "correction_err_p99_cm"]
    rec.table(compare[cols].round(3), "table_box_vs_floor")
    print(compare[cols].round(2).to_string(index=False))
    by = compare.set_index("mode")
    box_row = by.loc["box step (paper, equation 2)"]
    rec.metric("box_wrong_cell_pct", box_row.wrong_cell_pct)
    rec.metric("box_centre_err_mean_cm", box_row.centre_err_mean_cm)
    if matches:
        floor_row = by.loc["floor calibration (default)"]
        rec.metric("floor_wrong_cell_pct", floor_row.wrong_cell_pct)
        rec.metric("floor_centre_err_mean_cm", floor_row.centre_err_mean_cm)
        if cam_model is not None:        # through a real rig's camera the floor calibration is what gets cells right
            assert floor_row.centre_err_mean_cm < box_row.centre_err_mean_cm
            assert floor_row.wrong_cell_pct <= min(1.0, box_row.wrong_cell_pct)

# %% [markdown]
# ## The run

# %%
tape = liveplot.FrameTape()  # keeps every camera frame the run reads, for the animation below
summary, run, report = run_live(port or None, camera or None, model_dir=model_dir, calibration=live_calibration,
                                out_dir=rec.root / "live", sim=sim, target_cm=tuple(target_cm), config=cfg,
                                robot_id=robot_id, link_kw=dict(reply_timeout_s=reply_timeout_s),
                                sim_camera=dict(p_drop=p_drop_frame, p_black=p_black_frame, seed=sim_seed,
                                                camera_model=cam_model),
                                on_start=tape.attach)
rec.path("live/live_log.json")
if simulated:
    rec.path("live/sim/report.json")  # the simulator's own record: every executed sequence, fault counts, true pose
print({k: summary[k] for k in ("outcome", "actions", "corrections", "deviations", "frames_bad", "wall_s")})
print("plan (0 left, 1 right, 2 forward):", summary["plan"])

# %% [markdown]
# ## Planner coverage in this arena
# Every target plot of the plotted grid, every other robot plot, each of the four directions.

# %%
cover = run.coverage(run.grid.shape)
print(cover)
assert cover["repair_reaches"] == cover["situations"]

# %% [markdown]
# ## Figures 20 and 23: the plotted environment, and the robot on its start plot

# %%
fig, axes = plt.subplots(1, 2, figsize=(13, 5))
axes[0].imshow(rgb(liveplot.plotted_environment(run)))
axes[0].set_title("Figure 20: plots from the target, robot's nearest plot")
axes[1].imshow(rgb(liveplot.positioned(run)))
axes[1].set_title("Figure 23: after the rotation and position corrections")
for ax in axes:
    ax.axis("off")
rec.figure(fig, "fig20_23_plotted_and_positioned")

# %% [markdown]
# ## Figures 26-28: zones, the conversion to the virtual room, and the plan
# Left: every plot coloured by its zone relative to the target (the robot's plot outlined). Middle: the
# virtual room after the zone's rotation, with the mapped start (arrow) and the HSP-DQN's path to the
# goal corner. Right: the same path mapped back onto the real plots.

# %%
fig, axes = plt.subplots(1, 3, figsize=(17, 5))
axes[0].imshow(rgb(liveplot.zones_overlay(run)))
m = summary["mapping"] or {}
axes[0].set_title(f"Figure 26: zone {m.get('zone')} (rotation k = {m.get('k')})")
liveplot.draw_virtual(axes[1], run)
axes[1].set_title(f"Figure 27: virtual start {tuple(m.get('state', ()))}")
axes[2].imshow(rgb(liveplot.planned_path(run)))
axes[2].set_title("Figure 28: the plan on the real plots")
for ax in (axes[0], axes[2]):
    ax.axis("off")
rec.figure(fig, "fig26_28_zones_and_plan")

# %% [markdown]
# ## The run, as the camera saw it
# Every frame the host read, with the plotted grid (orange), the target's plot (green), the first plan
# (magenta arrows) and the robot's measured track so far (red). Written to `<results>/figures/live_run.gif`.

# %%
gif = liveplot.write_animation(tape, rec.path("figures/live_run.gif"))
rec.metric("animation_frames", len(tape.frames))
display(Image(filename=str(gif)))

# %% [markdown]
# ## The trajectory
# Red: the robot's centre as the camera measured it at every pose; on the simulator, cyan: its true
# centre at the same moments; orange: the 30 cm plots, green: the target's plot. With the floor
# calibration the axes are floor cm: the last frame is resampled onto the floor as a camera straight
# above would see it, and the measured centres are taken to the floor through the calibration (the
# plots are then true 30 cm squares). In the paper's box mode the axes are the image at its one
# px/cm scale (measured from the robot's known 16 cm diameter when the grid was plotted).

# %%
fig = liveplot.trajectory_figure(run)
fig.axes[0].set_title(f"{summary['actions']} actions, {summary['corrections']} corrections: {summary['outcome']}\n"
                      f"{fig.axes[0].get_title()}", fontsize=10)
rec.figure(fig, "fig_live_trajectory")
if simulated and run.trajectory:
    meas_px = np.array([(p["x_px"], p["y_px"]) for p in run.trajectory], float)
    meas_cm = floor.to_floor(meas_px) if floor is not None else meas_px / run.grid.px_per_cm
    true_cm = np.array([(p["true_x_cm"], p["true_y_cm"]) for p in run.trajectory], float)
    pose_err = np.hypot(*(meas_cm - true_cm).T)
    rec.metric("pose_floor_err_mean_cm", float(pose_err.mean()))
    rec.metric("pose_floor_err_max_cm", float(pose_err.max()))
    print(f"measured centres on the floor against the simulator's true ones: mean {pose_err.mean():.2f} cm, "
          f"max {pose_err.max():.2f} cm over {len(pose_err)} poses")
    if floor is not None:       # the camera's positions are floor positions: within a couple of cm of the truth
        assert pose_err.mean() < 2.0 and pose_err.max() < 5.0

# %% [markdown]
# ## Table 11: the time of each stage
# Measured on this machine in this run, min / median / max over every call, beside the paper's min and max.

# %%
paper11 = json.loads(Path("data/paper_results.json").read_text())["table11_ms"]
rows = []
for name, key in TABLE11_STAGES:
    v = np.array(run.timings.get(name, []), float)
    if not len(v):
        raise RuntimeError(f"the run timed no '{name}' call")
    rows.append({"operation": name, "calls": len(v), "kit min ms": v.min(), "kit median ms": float(np.median(v)),
                 "kit max ms": v.max(), "paper min ms": paper11[key][0], "paper max ms": paper11[key][1]})
t11 = pd.DataFrame(rows)
cycle = float(t11["kit median ms"].sum())
# One cycle: each stage once, so the sums of the per-stage minimum, median and maximum (as the paper's total);
# its 'calls' are the moves sent (one cycle each).
t11 = pd.concat([t11, pd.DataFrame([{"operation": "one cycle (each stage once: sums)", "calls": len(run.timings["sending the motion signal"]),
                                      "kit min ms": t11["kit min ms"].sum(), "kit median ms": cycle,
                                      "kit max ms": t11["kit max ms"].sum(),
                                      "paper min ms": paper11["total"][0], "paper max ms": paper11["total"][1]}])],
                ignore_index=True)
print(f"Not in the table: the paper's 'decoding by the robot' ({paper11['decoding'][0]}-{paper11['decoding'][1]} ms) "
      "cannot be timed from the host; it is inside 'sending the motion signal' (send to ACK).")
rec.table(t11.round(2), "table11_stage_times", floatfmt=".2f")
t11.round(2)

# %% [markdown]
# ## Boxes between the robot and the target
# The same robot, start, target, faults and camera, with two boxes on the floor (`boxes_cm`). Left: the
# first frame with the plots the camera marked blocked (red crosses) and the plan onto the free plots;
# right: the measured track. The run's animation is `<results>/figures/live_run_boxes.gif`; its log
# `<results>/live_boxes/live_log.json`.

# %%
box_summary = None
if boxes_cm:
    if any(len(b) != 2 for b in boxes_cm):
        raise ValueError("boxes_cm is a list of [x_cm, y_cm]")
    box_cfg = LiveConfig(heading_method=heading_method, turn_tolerance_deg=turn_tolerance_deg,
                         position_tolerance_cm=position_tolerance_cm, planner=box_planner)
    box_tape = liveplot.FrameTape()
    box_summary, box_run, box_report = run_live(
        port or None, camera or None, model_dir=model_dir, calibration=live_calibration, out_dir=rec.root / "live_boxes",
        sim=sim, target_cm=tuple(target_cm), config=box_cfg, robot_id=robot_id, link_kw=dict(reply_timeout_s=reply_timeout_s),
        sim_camera=dict(p_drop=p_drop_frame, p_black=p_black_frame, seed=sim_seed, camera_model=cam_model),
        on_start=box_tape.attach, boxes=[tuple(b) for b in boxes_cm] if simulated else None)
    rec.path("live_boxes/live_log.json")
    if simulated:
        rec.path("live_boxes/sim/report.json")
    found = next(e for e in box_run.events if e["ev"] == "boxes")
    print({k: box_summary[k] for k in ("outcome", "actions", "corrections", "deviations", "blocked", "bumps", "wall_s")})
    print("boxes found (floor cm footprints):", found["footprints_cm"])
    print("plan (0 left, 1 right, 2 forward):", box_summary["plan"])
    fig, axes = plt.subplots(1, 2, figsize=(13, 5))
    axes[0].imshow(rgb(liveplot.planned_path(box_run)))
    axes[0].set_title(f"{len(box_summary['blocked'])} plots blocked by boxes; the plan on the free plots")
    axes[0].axis("off")
    liveplot.trajectory_figure(box_run, ax=axes[1])
    axes[1].set_title(f"{box_summary['actions']} actions, {box_summary['corrections']} corrections: "
                      f"{box_summary['outcome']}", fontsize=10)
    rec.figure(fig, "fig_live_boxes")
    box_gif = liveplot.write_animation(box_tape, rec.path("figures/live_run_boxes.gif"))
    display(Image(filename=str(box_gif)))
    box_log = check_log(box_run.events)
    box_cells = [e["cell"] for e in box_run.events if e["ev"] == "pose" and e["cell"] is not None]
    rec.metric("boxes", {"placed_cm": boxes_cm, "found": found["found"], "footprints_cm": found["footprints_cm"],
                         "blocked_cells": box_summary["blocked"], "planner": box_planner,
                         "outcome": box_summary["outcome"], "actions": box_summary["actions"],
                         "corrections": box_summary["corrections"], "plan": box_summary["plan"],
                         "bumps": box_summary["bumps"], "blind_moves": box_log["blind_moves"],
                         "stop_acknowledged": box_log["stop_acknowledged"],
                         "poses_on_blocked_cells": sum(c in box_summary["blocked"] for c in box_cells)})
    assert box_summary["outcome"] == "reached" and box_summary["bumps"] == 0 and box_log["blind_moves"] == 0
    assert not any(c in box_summary["blocked"] for c in box_cells)
    if simulated:
        assert len(box_summary["blocked"]) == len(boxes_cm) and box_report["counts"]["bumps"] == 0
        box_miss = float(np.hypot(box_report["pose"]["x"] - target_cm[0], box_report["pose"]["y"] - target_cm[1]))
        rec.metric("boxes_final_distance_to_target_cm", box_miss)
        assert box_miss < 15.0 and box_report["last_command"] == "S" and not box_report["moving"]

# %%
log = check_log(run.events)
rec.metric("outcome", summary["outcome"])
rec.metric("actions", summary["actions"])
rec.metric("corrections", summary["corrections"])
rec.metric("deviations", summary["deviations"])
rec.metric("plan", summary["plan"])
rec.metric("mapping", {k: v for k, v in m.items()})
rec.metric("blind_moves", log["blind_moves"])
rec.metric("stop_acknowledged", log["stop_acknowledged"])
rec.metric("link_stats", summary["link"])
rec.metric("cycle_ms", cycle)
rec.metric("planner_coverage", cover)
rec.metric("plans_repaired", sum(1 for e in run.events if e["ev"] == "plan" and e["repaired"]))
rec.metric("simulated", simulated)
rec.metric("sim_seed", sim_seed)
assert summary["outcome"] == "reached" and log["blind_moves"] == 0
if simulated:
    true = report["pose"]
    miss = float(np.hypot(true["x"] - target_cm[0], true["y"] - target_cm[1]))
    executed = [e for e in report["executed"] if e["type"] == "M"]
    sent = [e for e in run.events if e["ev"] == "move"]
    rec.metric("final_distance_to_target_cm", miss)
    rec.metric("moves_sent", len(sent))
    rec.metric("moves_executed", len(executed))
    rec.metric("sim_counts", report["counts"])
    rec.metric("stopped_at_exit", report["last_command"] == "S" and not report["moving"])
    print(f"true final position {miss:.1f} cm from the target centre; {len(sent)} moves sent, {len(executed)} executed")
    assert miss < 15.0 and len(executed) == len(sent) and report["last_command"] == "S"
# The paper beside the kit: this notebook's section of results/paper_vs_kit.md (the runner joins them).
rec.path("07_live_run/paper_vs_kit.md").write_text(paper_report.live_section(t11.round(2), rec.metrics))
rec.save()
