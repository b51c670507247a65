# %% [markdown]
# # 06 Robot calibration (Section 4.2, Figure 13, Table 3)
#
# The paper's calibration program finds how many encoder signals one 30 cm unit step and one 90 degree
# turn take on the real floor (slip makes the wheel geometry an unreliable guide). This notebook does
# that from the top-view camera: it commands test moves of known encoder counts over the radio link,
# measures each displacement and rotation from the frames before and after (detector centre, robust
# heading, the robot's 16 cm plate as the ruler), fits counts per cm and per degree by least squares
# through the origin, and writes the calibration file the live run (notebook 07) reads.
#
# By default the robot is the **simulated robot** behind a real pty, started here and ended by its
# process id; its calibration constants are hidden from this notebook (drawn from `sim_seed` within
# 15 % of Table 3), so the fit has something real to find, and the notebook checks it against them.
# Give `port` and `camera` to calibrate the real robot instead.
#
# **Table 3 contradicts itself.** It gives 22 signals per 1 cm but 2070 per 30 cm (69 per cm), and 10
# per 3 degrees (3.3 per degree) but 900 per 90 degrees (10 per degree): the short-move rows are 3.1x
# and 3x off the unit rows. The kit takes the **unit reading** (2070 per 30 cm, 900 per 90 degrees,
# `table3_reading = "unit"`, the paper profile) because Figure 15's sample packet uses exactly those
# counts for "one unit forward, then 90 degrees left". The `small` reading is printed beside it. The
# test moves themselves do not depend on the reading: they are given in encoder counts.
#
# **Floor-plane calibration** (the second half). The paper maps pixels to the floor with one px/cm
# scale, exact only for a perfect camera straight above the floor. A real IP camera hangs a few degrees
# off vertical and its wide-angle lens bends the floor; the kit calibrates both from a printed
# chessboard (`hsp_lib.vision.floorcal`): intrinsics and lens distortion from the board in several
# poses, the camera-to-floor homography from the board lying flat at marked places. On the simulator the
# camera is given a hidden tilt (up to `floor_tilt_max_deg`), height error and barrel distortion drawn
# from `floor_camera_seed`, the notebook recovers them from rendered board views, and measures cells,
# directions and corrections with and without the calibration.

# %% tags=["parameters"]
results_dir: str = ""                 # where figures, tables, metrics and the calibration file go (empty: the git-ignored results/scratch/; relative: from the repo root)
port: str = ""                        # serial port of a real robot's RF controller; empty starts the simulated robot
camera: str = ""                      # camera of a real rig (index, file or URL); empty uses the simulated camera
robot_id: int = 1                     # robot id in the radio frames
sim_seed: int = 0                     # simulated robot's seed (its hidden constants and noise come from it)
sim_time_scale: float = 20.0          # simulated seconds per wall second
p_loss: float = 0.1                   # simulated radio: probability a frame to the robot is lost
p_ack_loss: float = 0.1               # simulated radio: probability the robot's reply is lost
linear_counts: list[int] = [1000, 1500, 2000, 2500]  # encoder counts of the linear test moves
turn_counts: list[int] = [300, 600, 900]  # encoder counts of the test turns
repeats: int = 2                      # times the whole test sequence is run
table3_reading: str = "unit"          # which Table 3 rows the kit reads as the paper's constants (unit or small)
calibration_file: str = "calibration/calibration.json"  # written under results_dir; notebook 07 reads it
floor_calibration: bool = True        # run the floor-plane calibration part (simulated camera only)
floor_camera_seed: int = 0            # the hidden camera's seed (its tilt, height error and distortion)
floor_tilt_max_deg: float = 8.0       # hidden tilt is drawn up to this, degrees off vertical
floor_cameras: int = 2                # hidden cameras in the measurement (seeds floor_camera_seed, +1, ...)
floor_scenes: int = 150               # held-out scenes per hidden camera in the measurement
floor_moves: bool = True              # also run the calibration moves through the hidden camera, scale mode and calibrated
save_floor: bool = True               # put the floor section in calibration_file: notebook 07's live run measures
                                      # through it (its simulated camera is this hidden camera, floor_camera_seed)

# %%
import matplotlib

matplotlib.use("Agg")
import cv2
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import torch

from hsp_lib.kit.record import Recorder
from hsp_lib.robot import report as paper_report
from hsp_lib.robot.calibration import Calibration, run_calibration, test_moves
from hsp_lib.robot.simrobot import SimParams

if table3_reading not in ("unit", "small"):
    raise ValueError(f"table3_reading must be 'unit' or 'small', got {table3_reading!r}")
if bool(port) != bool(camera):
    raise ValueError("give both port and camera for a real robot, or neither for the simulator")
torch.set_num_threads(1)
rec = Recorder("06_robot_calibration", results_dir)
simulated = not port
sim = SimParams(robot_id=robot_id, seed=sim_seed, time_scale=sim_time_scale, p_loss=p_loss, p_ack_loss=p_ack_loss)
moves = test_moves(tuple(linear_counts), tuple(turn_counts), repeats)
print(f"{len(moves)} test moves on the {'simulated' if simulated else 'real'} robot")

# %% [markdown]
# ## The test moves and what the camera measured
# Each linear count is driven forward then backward (and the two smallest strafed right then left),
# each turn count right then left, so the robot ends about where it started.

# %%
cal, df, fit, report = run_calibration(port or None, camera or None, sim=sim, moves=moves,
                                       link_kw=dict(reply_timeout_s=0.1), out_dir=rec.root / "calibration")
rec.path("calibration/live_log.json")  # the moves' event log
rec.table(df.round(3), "table_calibration_moves")
print(df.round(2).to_string(index=False))

# %% [markdown]
# ## Figure 13's result: the fit
# Counts against the measured distance (left) and rotation (right), with the fitted line through the
# origin and both readings of Table 3.

# %%
lin, rot = df[~df.move.str.startswith("turn")], df[df.move.str.startswith("turn")]
unit, small = Calibration.table3("unit"), Calibration.table3("small")
fig, axes = plt.subplots(1, 2, figsize=(11, 4))
for ax, part, k, u, s, xl in ((axes[0], lin, cal.counts_per_cm, unit.counts_per_cm, small.counts_per_cm, "distance (cm)"),
                              (axes[1], rot, cal.counts_per_deg, unit.counts_per_deg, small.counts_per_deg, "rotation (degrees)")):
    for mv, g in part.groupby("move"):
        ax.scatter(g.measured, g.counts, s=18, label=mv)
    xs = np.linspace(0, part.measured.max() * 1.1, 10)
    ax.plot(xs, k * xs, "k-", lw=1, label=f"fit: {k:.2f} per unit")
    ax.plot(xs, u * xs, "C3--", lw=1, label=f"Table 3 unit rows: {u:.2f}")
    ax.plot(xs, s * xs, "C7:", lw=1, label=f"Table 3 small rows: {s:.2f}")
    ax.set_xlabel(f"measured {xl}")
    ax.set_ylabel("commanded encoder counts")
    ax.legend(fontsize=7)
fig.suptitle("camera-measured test moves and the least-squares fit")
rec.figure(fig, "fig13_calibration_fit")
plt.close(fig)

# %% [markdown]
# ## Table 3, the paper's and the kit's
# The kit's rows are the fit scaled to the paper's four actions. On the simulator the hidden constants
# are printed too, with the fit's error against them.

# %%
paper_rows = {"1 cm linear motion": 22, "30 cm linear motion (one unit)": 2070, "3 degree turning motion": 10,
              "90 degree turning movement": 900}
scale = {"1 cm linear motion": ("counts_per_cm", 1), "30 cm linear motion (one unit)": ("counts_per_cm", 30),
         "3 degree turning motion": ("counts_per_deg", 3), "90 degree turning movement": ("counts_per_deg", 90)}
rows = []
for action, paper in paper_rows.items():
    key, n = scale[action]
    row = {"action": action, "paper": paper, f"paper ({table3_reading} reading)": getattr(Calibration.table3(table3_reading), key) * n,
           "kit fit": getattr(cal, key) * n}
    if simulated:
        hidden = report["hidden"][key] * n
        row["simulator hidden"] = hidden
        row["fit error %"] = 100 * (row["kit fit"] / hidden - 1)
    rows.append(row)
table3 = pd.DataFrame(rows)
rec.table(table3.round(3), "table3_encoder_counts")
print(table3.round(2).to_string(index=False))

# %%
path = cal.save(rec.path(calibration_file))
print(f"calibration written to {path}: {cal}")
rec.metric("counts_per_cm", cal.counts_per_cm)
rec.metric("counts_per_deg", cal.counts_per_deg)
rec.metric("counts_per_unit_30cm", fit["counts_per_unit_30cm"])
rec.metric("counts_per_90deg", fit["counts_per_90deg"])
rec.metric("rel_se_counts_per_cm", fit["counts_per_cm_rel_se"])
rec.metric("rel_se_counts_per_deg", fit["counts_per_deg_rel_se"])
rec.metric("px_per_cm", fit["px_per_cm"])
rec.metric("n_moves", len(df))
rec.metric("simulated", simulated)
rec.metric("sim_seed", sim_seed)
if simulated:
    err_cm = cal.counts_per_cm / report["hidden"]["counts_per_cm"] - 1
    err_deg = cal.counts_per_deg / report["hidden"]["counts_per_deg"] - 1
    rec.metric("hidden_counts_per_cm", report["hidden"]["counts_per_cm"])
    rec.metric("hidden_counts_per_deg", report["hidden"]["counts_per_deg"])
    rec.metric("error_counts_per_cm", err_cm)
    rec.metric("error_counts_per_deg", err_deg)
    rec.metric("sim_counts", report["counts"])
    print(f"fit vs hidden: counts per cm {100 * err_cm:+.2f} %, counts per degree {100 * err_deg:+.2f} %")
    assert abs(err_cm) < 0.02 and abs(err_deg) < 0.02, "calibration missed the simulator's constants by 2 % or more"
    assert report["last_command"] == "S" and not report["moving"]

# %% [markdown]
# ## Floor-plane calibration: the board through the hidden camera
# The simulated camera is now a real rig's: tilted off vertical, at the wrong height, with a wide-angle
# lens (`SimCamera(hidden_camera=True)`; the kit never reads `camera_model`, the notebook does only to
# check). It shows the printed board (9 x 6 inner corners of 4 cm) lying flat at six marked places
# across the floor and held up, tilted 25-40 degrees, in ten more poses. Every view gives the
# intrinsics (`cv2.calibrateCamera`); the flat ones, whose corners lie at known floor positions, give
# the floor homography.

# %%
from hsp_lib.robot.camera import SimCamera
from hsp_lib.vision import floorcal_eval, scene
from hsp_lib.vision.detector import load_detector
from hsp_lib.vision.floorcal import BOARD, find_board
from hsp_lib.vision.gridplot import draw_grid, plot_grid

run_floor = floor_calibration and simulated
if run_floor:
    sim_cam = SimCamera(rec.root / "no_pose.json", None, seed=floor_camera_seed, hidden_camera=True,
                        tilt_max_deg=floor_tilt_max_deg)
    poses = scene.calibration_poses(BOARD, seed=floor_camera_seed)
    board_frames = []
    for pose in poses:
        sim_cam.show_board(BOARD, pose)
        board_frames.append(sim_cam.read())
    floor_cal, info = floorcal_eval.calibrate_views(
        board_frames, poses, BOARD, source=f"notebook 06, simulated hidden camera (floor_camera_seed {floor_camera_seed}, "
                                           f"tilt up to {floor_tilt_max_deg} deg)")
    hidden = sim_cam.camera_model
    recov = floorcal_eval.recovery(hidden, floor_cal)
    rec.table(recov.round(4), "table_floor_calibration_recovery")
    print(f"board found in {sum(info['found'])} of {len(poses)} views; calibrateCamera RMS {floor_cal.rms_px:.3f} px, "
          f"floor board RMS {floor_cal.floor_rms_px:.3f} px")
    print(recov.round(4).to_string(index=False))
    fig, axes = plt.subplots(1, 3, figsize=(15, 3.8))
    for ax, k in zip(axes, (0, 3, len(poses) - 1)):
        img = board_frames[k].copy()
        c = find_board(img, BOARD)
        if c is not None:
            cv2.drawChessboardCorners(img, BOARD.size, c.astype(np.float32).reshape(-1, 1, 2), True)
        ax.imshow(img[..., ::-1])
        ax.set_title(f"pose {k}: {'flat' if poses[k].lift_deg == 0 else f'lifted {poses[k].lift_deg:.0f} deg'}")
        ax.axis("off")
    fig.suptitle("the printed board through the hidden camera, corners found")
    rec.figure(fig, "fig_floor_calibration_board")
    plt.close(fig)
    rec.metric("floor_hidden_tilt_deg", hidden.tilt_deg)
    rec.metric("floor_hidden_height_cm", hidden.height_cm)
    rec.metric("floor_hidden_k1", hidden.dist[0])
    for q, key in (("tilt off vertical (deg)", "tilt_deg"), ("height above the floor (cm)", "height_cm"), ("k1", "k1"),
                   ("focal length (px)", "focal_px")):
        row = recov[recov.quantity == q].iloc[0]
        rec.metric(f"floor_recovered_{key}", row.recovered)
        rec.metric(f"floor_error_{key}", row.error)
    rec.metric("floor_rms_px", floor_cal.rms_px)
    assert abs(recov.set_index("quantity").loc["tilt off vertical (deg)", "error"]) < 0.5, "tilt not recovered"
    assert abs(recov.set_index("quantity").loc["height above the floor (cm)", "error"]) < 3.0, "height not recovered"

# %% [markdown]
# ## The grid through the hidden camera, with and without the calibration
# Same frame, same detections. Left: scale mode (the paper's equations 2-4 with the robot's box as
# the ruler), straight cells in the image. Right: the plot centres laid out on the floor (target + whole
# 30 cm steps) and drawn back into the image through the calibration: straight on the floor, bent by
# the lens and the tilt in the image.

# %%
if run_floor:
    det = load_detector()
    robot_pose, target_cm = scene.Pose(42.0, 35.0, 100.0), (150.0, 110.0)
    frame, truth = scene.render(robot_pose, target_cm, camera=hidden)
    d = det.detect(frame)
    fig, axes = plt.subplots(1, 2, figsize=(14, 5))
    for ax, fl, name in ((axes[0], None, "scale mode"), (axes[1], floor_cal, "calibrated")):
        g = plot_grid(d.robot.box, d.robot.center, d.target.center, floor=fl)
        true_off = tuple(int(v) for v in np.round((np.array([robot_pose.x, robot_pose.y]) - target_cm) / 30))
        ax.imshow(draw_grid(frame, g, d.target.center)[..., ::-1])
        ax.set_title(f"{name}: robot on plot {g.robot_offset} from the target (true {true_off})")
        ax.axis("off")
    rec.figure(fig, "fig_floor_calibration_grid")
    plt.close(fig)

# %% [markdown]
# ## The measurement: cells, directions and corrections
# Held-out scenes (seeds 7000 and up; the detector never trained on them) seen through a perfect
# camera and through each hidden camera, perceived in scale mode and with the calibration. Centre error
# is the robot's position relative to the target on the floor (what the grid and the corrections rest
# on); a cell is counted when the true centre lies at least 1 cm inside its plot and on the grid, a
# direction when the true heading is at least 3 degrees inside its quarter (`wrong cell % (all)`
# counts every scene). The reprojection error is the floor model's, on a board lying at a fresh place
# (scale mode: the rig's 3.81 px/cm).

# %%
if run_floor:
    seeds = tuple(range(floor_camera_seed, floor_camera_seed + floor_cameras))
    table, recovs = floorcal_eval.compare(det, seeds, floor_scenes, tilt_deg=(0.75 * floor_tilt_max_deg, floor_tilt_max_deg))
    cols = ["camera", "found_pct", "centre_err_mean_cm", "centre_err_p99_cm", "heading_err_mean_deg", "heading_err_p99_deg",
            "wrong_cell_pct", "wrong_direction_pct", "wrong_cell_all_pct", "correction_err_p99_cm", "reprojection_px",
            "cycle_ms_median"]
    rec.table(table[cols].round(3), "table_floor_calibration")
    print(table[cols].round(3).to_string(index=False))
    by = table.set_index("camera")
    cal_row, raw_row, perfect_row = (by.loc[floorcal_eval.ROWS[k]] for k in ("calibrated", "tilted", "perfect"))
    for k in ("wrong_cell_pct", "wrong_direction_pct", "centre_err_mean_cm", "centre_err_p99_cm", "heading_err_p99_deg",
              "cycle_ms_median"):
        rec.metric(f"floor_calibrated_{k}", cal_row[k])
        rec.metric(f"floor_uncalibrated_{k}", raw_row[k])
        rec.metric(f"floor_perfect_{k}", perfect_row[k])
    rec.metric("floor_goal_met", floorcal_eval.goal_met(table))
    print(f"goal (wrong cell and direction <= 1 % after calibration): {'met' if floorcal_eval.goal_met(table) else 'NOT met'}")
    assert cal_row.centre_err_mean_cm < raw_row.centre_err_mean_cm and cal_row.wrong_cell_pct <= raw_row.wrong_cell_pct

# %% [markdown]
# ## The calibration moves through the hidden camera
# The test moves again, now seen through the hidden camera: in scale mode (the robot's box as the
# ruler) and on the calibrated floor. On the simulator the fit is checked against the robot's hidden
# constants.

# %%
if run_floor and floor_moves:
    rows = []
    for name, fl in (("scale mode", None), ("calibrated", floor_cal)):
        c2, _, fit2, rep2 = run_calibration(None, None, sim=sim, moves=moves, link_kw=dict(reply_timeout_s=0.1),
                                            sim_camera={"seed": floor_camera_seed, "hidden_camera": True,
                                                        "tilt_max_deg": floor_tilt_max_deg}, floor=fl)
        rows.append({"camera": f"hidden camera, {name}", "counts_per_cm": c2.counts_per_cm,
                     "error_counts_per_cm_pct": 100 * (c2.counts_per_cm / rep2["hidden"]["counts_per_cm"] - 1),
                     "counts_per_deg": c2.counts_per_deg,
                     "error_counts_per_deg_pct": 100 * (c2.counts_per_deg / rep2["hidden"]["counts_per_deg"] - 1)})
    moves_table = pd.DataFrame(rows)
    rec.table(moves_table.round(3), "table_floor_calibration_moves")
    print(moves_table.round(3).to_string(index=False))
    for r in rows:
        key = "calibrated" if r["camera"].endswith("calibrated") else "scale"
        rec.metric(f"floor_moves_{key}_error_counts_per_cm", r["error_counts_per_cm_pct"] / 100)
        rec.metric(f"floor_moves_{key}_error_counts_per_deg", r["error_counts_per_deg_pct"] / 100)
    assert abs(rows[1]["error_counts_per_cm_pct"]) < 2 and abs(rows[1]["error_counts_per_deg_pct"]) < 2

# %% [markdown]
# With `save_floor` (the default) the calibration file keeps the floor section: every pixel notebook
# 07's live run turns into a floor position, a heading or a cell goes through it. Notebook 07's
# simulated camera is then the same hidden camera (its `floor_camera_seed` and `floor_tilt_max_deg`
# are this notebook's), as on a real rig the live run uses the camera that was calibrated.

# %%
if run_floor and save_floor:
    path = Calibration(cal.counts_per_cm, cal.counts_per_deg, cal.source, floor_cal).save(rec.path(calibration_file))
    print(f"calibration with the floor section written to {path}")
rec.metric("floor_saved", bool(run_floor and save_floor))
# The paper beside the kit: this notebook's section of results/paper_vs_kit.md (the runner joins them).
rec.path("06_robot_calibration/paper_vs_kit.md").write_text(paper_report.calibration_section(table3.round(3), rec.metrics))
rec.save()
