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

# %%
import matplotlib

matplotlib.use("Agg")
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
# The paper beside the kit: this notebook's section of results/paper_vs_kit.md (the runner joins them).
rec.path("06_robot_calibration/paper_vs_kit.md").write_text(paper_report.calibration_section(table3.round(3), rec.metrics))
rec.save()
