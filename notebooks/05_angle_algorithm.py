# %% [markdown]
# # 05 The angle algorithm (Section 5.3, Figures 21 and 22)
#
# The robot carries an isosceles triangle on a white plate; the paper finds the robot with its CNN,
# crops the detector box and reads the triangle's direction (Figure 21), then turns the robot to the
# nearest of the four grid directions (Figure 22). This notebook runs the paper's algorithm stage by
# stage on a rendered frame, then a robust variant that does not trust the box centre, and sweeps both
# over every heading, every randomisation bucket of the renderer and a jittered detector box.
#
# **Angle convention** (all of `hsp_lib`): degrees, 0 = facing +x (image right), increasing clockwise
# in the image (y down); heading / 90 is minigrid's direction index (0 right, 1 down, 2 left, 3 up).
#
# **Where the paper is ambiguous** the choice is a named parameter below: the reference colour is the
# 5th of each sorted channel of the 3x3 pixels at the box centre (`ref_rank = 4`, i.e. the median);
# "close to the reference" is a largest per-channel difference of at most `colour_tol`; and "the pixel
# where red is first detected" on the first red row/column is the first in scan order
# (`scan_pick = "first"`, or `"middle"` of that run). The bilateral filter's settings are also
# parameters (the paper gives none).

# %% tags=["parameters"]
results_dir: str = ""             # where figures, tables and metrics go (empty: the git-ignored results/scratch/; relative: from the repo root)
seed: int = 0                     # seed of the sweep (poses, conditions, box jitter)
heading_step_deg: float = 1.0     # the sweep visits 0, step, 2 step, ... < 360 degrees in every bucket
box_jitter: float = 0.1           # each detector-box edge moves by up to this fraction of the box side
colour_tol: float = 60.0          # paper method: largest |pixel - reference| per channel that is "red"
ref_rank: int = 4                 # paper method: index of the reference among the 9 sorted values (4 is the 5th)
scan_pick: str = "first"          # paper method: "first" red pixel met, or "middle" of the first red run
bilateral_d: int = 5              # paper method: bilateral filter diameter, px
sigma_color: float = 50.0         # paper method: bilateral filter colour sigma
n_detector_headings: int = 72     # headings swept with the shipped detector's own boxes (bucket "all")
weights: str = "data/detector/detector.pt"  # detector used for the detector-box sweep
n_stress_frames: int = 100        # held-out frames per stress family (issue 14) in the stress table; 0: no table
n_edge_fit_frames: int = 200      # occluder-family frames (training seeds) for the edge fit's section; 0: none

# %%
import matplotlib

matplotlib.use("Agg")
import cv2
import matplotlib.pyplot as plt
import numpy as np

from hsp_lib.kit.record import Recorder
from hsp_lib.vision import heading_eval, scene
from hsp_lib.vision import report as paper_report
from hsp_lib.vision.detector import load_detector
from hsp_lib.vision.heading import direction_correction, paper_heading, robust_heading

rec = Recorder("05_angle_algorithm", results_dir)
paper_kw = dict(colour_tol=colour_tol, ref_rank=ref_rank, scan_pick=scan_pick, bilateral_d=bilateral_d,
                sigma_color=sigma_color)
headings = np.arange(0.0, 360.0, heading_step_deg)

# %% [markdown]
# ## Figure 21: the stages
# A clean frame (the conditions the paper's rig was built for), heading 127 degrees. Top row: the
# paper's stages (crop, bilateral filter, two-colour image, the four scan points, the triangle and its
# apex line). Bottom row: the robust variant (crop grown by 15 %, white-balanced redness, Otsu blob,
# fitted triangle and axis).

# %%
rng = np.random.default_rng(seed)
robot, target, cond = scene.sample_scene(rng, "clean", heading=127.0)
frame, truth = scene.render(robot, target, cond)
rp = paper_heading(frame, truth.robot_box, keep_stages=True, **paper_kw)
rr = robust_heading(frame, truth.robot_box, keep_stages=True)
fig, axes = plt.subplots(2, 5, figsize=(13, 5.6))
for ax, (name, im) in zip(axes[0], rp.stages.items()):
    ax.imshow(cv2.cvtColor(im, cv2.COLOR_BGR2RGB))
    ax.set_title(f"paper: {name}")
for ax, (name, im) in zip(axes[1], list(rr.stages.items()) + [("", None)]):
    if im is not None:
        ax.imshow(cv2.cvtColor(im, cv2.COLOR_BGR2RGB) if im.ndim == 3 else im, cmap="gray")
        ax.set_title(f"robust: {name}")
for ax in axes.ravel():
    ax.axis("off")
fig.suptitle(f"true heading 127.0, paper {rp.heading:.1f}, robust {rr.heading:.1f} degrees")
rec.figure(fig, "fig21_angle_stages")
plt.close(fig)
print(f"paper {rp.heading:.2f}, robust {rr.heading:.2f}, truth {truth.robot_heading:.2f}")

# %% [markdown]
# ## Figure 22: which way to turn
# The nearest grid direction and the signed turn to it (positive = clockwise in the image = a right
# turn seen from above), in the robot's 3-degree turning steps (Table 3).

# %%
hh = np.arange(0.0, 360.0, 0.5)
turns = np.array([direction_correction(h).turn_deg for h in hh])
dirs = np.array([direction_correction(h).direction for h in hh])
fig, ax = plt.subplots(figsize=(8, 3))
ax.plot(hh, turns, lw=1)
ax.scatter(hh[::10], dirs[::10] * 10 - 15, s=4, c="C1", label="nearest direction x10 - 15")
ax.set_xlabel("measured heading (degrees, clockwise from +x)")
ax.set_ylabel("turn (degrees, + = right)")
ax.legend(loc="lower right", fontsize=8)
rec.figure(fig, "fig22_direction_logic")
plt.close(fig)
assert np.all(np.abs(turns) <= 45)

# %% [markdown]
# ## The sweep: every heading x every randomisation bucket, jittered box
# Both methods see the same frame and the same box. Errors are over the frames where a method gave a
# heading; "not found" is its own rate (a method that gave up is not hidden among the errors).

# %%
df = heading_eval.sweep(headings, scene.BUCKETS, jitter=box_jitter, seed=seed, method_kwargs={"paper": paper_kw})
overall = heading_eval.summarise(df)
by_bucket = heading_eval.summarise(df, by=("method", "bucket"))
rec.table(overall, "heading_summary")
rec.table(by_bucket, "heading_by_bucket")
print(overall.to_string(index=False))

# %%
fig, axes = plt.subplots(1, 2, figsize=(12, 3.5), sharey=True)
for ax, m in zip(axes, ("paper", "robust")):
    d = df[df.method == m]
    d = d[d.found.astype(bool)]
    ax.scatter(d.heading, d.error.clip(lower=1e-3), s=2)
    ax.set_yscale("log")
    ax.set_title(f"{m}: error per frame ({len(d)} frames)")
    ax.set_xlabel("true heading (degrees)")
axes[0].set_ylabel("error (degrees)")
rec.figure(fig, "heading_sweep_errors")
plt.close(fig)

# %% [markdown]
# ## With the shipped detector's own boxes
# The same methods on the boxes the CNN of notebook 04 returns (bucket "all"). "Not found" here
# includes frames where the detector found no single robot (or the frame check refused a blown-out
# frame): the heading method never ran on those.

# %%
det = load_detector(weights)
hd_det = np.linspace(0, 360, n_detector_headings, endpoint=False)
df_det = heading_eval.sweep(hd_det, ["all"], seed=seed + 1, detector=det, method_kwargs={"paper": paper_kw})
det_summary = heading_eval.summarise(df_det)
rec.table(det_summary, "heading_detector_boxes")
print(det_summary.to_string(index=False))

# %% [markdown]
# ## Figures 20 and 23: the plotted environment and the corrected pose
# One perception cycle (`hsp_lib.vision.perception.perceive`: detector, robust heading, equations 2-4) on a
# render; then the same scene rendered with the robot moved by the computed corrections, which puts it
# on its plot centre facing a grid direction (Figure 23). The grid's scale comes from the robot's box
# (equation 2), so a box 1 % too small moves a plot three cells from the target by 1 % of 90 cm: the
# remeasured distance shows that noise, the true distance is what the robot achieved.

# %%
from hsp_lib.vision.gridplot import draw_grid
from hsp_lib.vision.perception import perceive

g_robot, g_target = scene.Pose(128.0, 47.0, 121.0), (52.0, 118.0)
g_frame, g_truth = scene.render(g_robot, g_target)
p = perceive(g_frame, det)
c = p.correction
moved = scene.Pose(g_robot.x + c.dx_cm, g_robot.y + c.dy_cm, c.turn.direction_heading)
m_frame, m_truth = scene.render(moved, g_target)
fig, axes = plt.subplots(1, 2, figsize=(13, 4.8))
axes[0].imshow(cv2.cvtColor(draw_grid(g_frame, p.grid, p.detections.target.center), cv2.COLOR_BGR2RGB))
axes[0].set_title(f"Fig 20: step {p.grid.step_px:.1f} px, heading {p.heading.heading:.1f}, turn "
                  f"{c.turn.turn} {abs(c.turn.turn_deg):.1f}, moves {[(m, round(v, 1)) for m, v in c.moves]}",
                  fontsize=8)
p2 = perceive(m_frame, det)
axes[1].imshow(cv2.cvtColor(draw_grid(m_frame, p2.grid, p2.detections.target.center), cv2.COLOR_BGR2RGB))
axes[1].set_title(f"Fig 23: after the corrections, {p2.grid.distance_px:.1f} px from the centre, heading "
                  f"{p2.heading.heading:.1f}", fontsize=8)
for ax in axes:
    ax.axis("off")
rec.figure(fig, "fig20_23_grid_plot")
plt.close(fig)
step_truth = 30 * g_truth.px_per_cm
off = np.array([moved.x - g_target[0], moved.y - g_target[1]])          # cm from the target, true
true_dist = float(np.hypot(*(off - 30 * np.round(off / 30))))           # from the true plot centre
rec.metric("grid_step_error_pct", 100 * abs(p.grid.step_px - step_truth) / step_truth)
rec.metric("corrected_distance_true_cm", true_dist)
rec.metric("corrected_distance_remeasured_cm", p2.grid.distance_px / p2.grid.px_per_cm)
rec.metric("corrected_turn_remeasured_deg", abs(p2.correction.turn.turn_deg))
print(f"after the corrections: {true_dist:.2f} cm from the true plot centre, "
      f"{p2.grid.distance_px / p2.grid.px_per_cm:.2f} cm as measured again")
# Equation 2 takes the grid step from the robot's box, so the box's size error scales every plot's
# distance from the target: the residual is bounded by that error times the plot's distance, plus
# half a centimetre of centre error (calibrated runs take the step from the floor instead: notebook 07).
step_err = abs(p.grid.step_px - step_truth) / step_truth
plot_from_target_cm = float(np.hypot(*(30 * np.round(off / 30))))
rec.metric("plot_from_target_cm", plot_from_target_cm)
assert true_dist < 0.5 + step_err * plot_from_target_cm and true_dist < 2.0, (true_dist, step_err)
assert abs(p2.correction.turn.turn_deg) < 3.0

# %% [markdown]
# ## The stress table (issue 14): conditions a real room has and the kit's randomisation lacks
# Each family of `hsp_lib.vision.stress` (soft shadows, highlights, a cable or a hand across the
# robot, the plate partly out of frame, parts at the rim, very dark and over-exposed frames, a wood
# floor, look-alike green squares, and a mix) renders `n_stress_frames` held-out frames (seeds from
# `stress.HELD_OUT_START`, never a training seed) through the full perception cycle with the shipped
# detector and the robust heading with its shape checks. A heading that does not look like the rig's
# triangle on the plate is refused (`refused_headings`), never returned: the flips column counts
# returned headings off by more than 90 degrees. `target_recall_known` resolves several target-like
# detections by the known target position (what the live loop does). The same table is
# `bench/perception.py`'s; the goals: zero flips and p99 <= 3 degrees in every family, recall >= 0.98
# except the extreme families (where a refusal is the right answer).

# %%
from hsp_lib.vision import stress

if n_stress_frames > 0:
    s_rows = stress.stress_rows(det, stress.FAMILIES, stress.held_out_seeds(n_stress_frames))
    s_table = stress.stress_table(s_rows)
    s_goals = stress.goals(s_table)
    rec.table(s_table, "heading_stress_table")
    rec.table(s_goals, "heading_stress_goals")
    print(s_table.drop(columns=["extreme"]).round(3).to_string(index=False))
    print(s_goals.to_string(index=False))
    rec.metric("stress_flips_returned", int(s_table.flips.sum()))
    rec.metric("stress_p99_deg_worst", float(s_table.heading_p99_deg.max()))
    rec.metric("stress_families_meeting_goals", int(s_goals["all"].sum()))
    fig, axes = plt.subplots(2, (len(stress.FAMILIES) + 1) // 2, figsize=(16, 5.5))
    for ax, fam in zip(axes.ravel(), stress.FAMILIES):
        f = stress.render_family(fam, stress.HELD_OUT_START)
        cx, cy = (int(v) for v in f.truth.robot_center)
        pad = cv2.copyMakeBorder(f.frame, 150, 150, 150, 150, cv2.BORDER_CONSTANT, value=(255, 0, 255))
        ax.imshow(cv2.cvtColor(pad[cy + 30:cy + 270, cx + 30:cx + 270], cv2.COLOR_BGR2RGB))   # 240 px around it
        ax.set_title(fam, fontsize=8)
        ax.axis("off")
    for ax in axes.ravel()[len(stress.FAMILIES):]:
        ax.axis("off")
    fig.suptitle("one held-out frame per stress family, around the robot (magenta: outside the image)")
    rec.figure(fig, "stress_families")
    plt.close(fig)

# %% [markdown]
# ## A cable or a hand across the triangle: the edge fit (issue 14)
# A cut that leaves the blob looking like a triangle shifts its centroid and axis by a few degrees
# (the occluder family's tail). The robust heading measures a cut blob by its outline instead
# (`hsp_lib.vision.heading.EdgeFit`): the rig's triangle, of known shape, fitted to the blob's
# boundary pixels that have plate just beyond them (yellow below); the boundary along an occluder
# or the frame border (magenta) is ignored. Too little outline seen, a hidden leg, red outside or
# plate inside the fitted triangle are refusals. The frames are occluder-family frames from
# *training* seeds (the fit's thresholds were chosen on those; the stress table above is on held-out
# seeds), with the true boxes: the blob's moments alone (`fit=None`, as before) beside the default.

# %%
import pandas as pd

from hsp_lib.vision.heading import angle_error

edge_rows, shown = [], []
for sd in stress.training_seeds(n_edge_fit_frames):
    f = stress.render_family("occluder", sd)
    t = f.truth
    for name, kw in (("moments only", {"fit": None}), ("edge fit", {})):
        r = robust_heading(f.frame, t.robot_box, center=t.robot_center, keep_stages=True, **kw)
        edge_rows.append({"method": name, "seed": sd, "returned": r.found,
                          "by_fit": bool(r.checks.get("values", {}).get("fit")),
                          "error_deg": angle_error(r.heading, t.robot_heading) if r.found else np.nan})
        if name == "edge fit" and r.found and edge_rows[-1]["by_fit"] and len(shown) < 4:
            shown.append((sd, r, edge_rows[-2]))
if edge_rows:
    edge_df = pd.DataFrame(edge_rows)
    edge_summary = edge_df.groupby("method", sort=False).agg(
        frames=("seed", "size"), returned=("returned", "sum"), measured_by_fit=("by_fit", "sum"),
        mean_deg=("error_deg", "mean"), max_deg=("error_deg", "max"),
        p99_deg=("error_deg", lambda e: float(np.nanpercentile(e, 99)) if e.notna().any() else np.nan),
        flips=("error_deg", lambda e: int((e > 90).sum()))).reset_index()
    rec.table(edge_summary, "edge_fit_occluder_training")
    print(edge_summary.round(3).to_string(index=False))
    ef = edge_summary.set_index("method").loc["edge fit"]
    rec.metric("edge_fit_occluder_returned", int(ef.returned))
    rec.metric("edge_fit_occluder_p99_deg", float(ef.p99_deg))
    rec.metric("moments_only_occluder_returned", int(edge_summary.set_index("method").loc["moments only"].returned))
    assert ef.flips == 0 and not ef.p99_deg > 3.0, ef
if shown:
    fig, axes = plt.subplots(1, len(shown), figsize=(3.2 * len(shown), 3.4), squeeze=False)
    for ax, (sd, r, m) in zip(axes[0], shown):
        ax.imshow(cv2.cvtColor(r.stages["fitted"], cv2.COLOR_BGR2RGB))
        before = "refused" if not m["returned"] else f"{m['error_deg']:.1f} deg off"
        after = angle_error(r.heading, stress.render_family("occluder", sd).truth.robot_heading)
        ax.set_title(f"seed {sd}: moments {before}\nedge fit {after:.2f} deg off", fontsize=8)
        ax.axis("off")
    fig.suptitle("edge fit: seen edge (yellow), hidden edge (magenta), fitted rig triangle (green)", fontsize=9)
    fig.tight_layout()
    rec.figure(fig, "edge_fit_occluder")
    plt.close(fig)

# %%
for _, r in overall.iterrows():
    m = r["method"]
    rec.metric(f"{m}_mean_deg", float(r.mean_deg))
    rec.metric(f"{m}_p99_deg", float(r.p99_deg))
    rec.metric(f"{m}_max_deg", float(r.max_deg))
    rec.metric(f"{m}_flip_rate", float(r.flip_rate))
    rec.metric(f"{m}_not_found_rate", float(r.not_found_rate))
    rec.metric(f"{m}_ms_per_call", float(r.ms_per_call))
for _, r in det_summary.iterrows():
    rec.metric(f"{r['method']}_detector_boxes_mean_deg", float(r.mean_deg))
    rec.metric(f"{r['method']}_detector_boxes_flip_rate", float(r.flip_rate))
    rec.metric(f"{r['method']}_detector_boxes_not_found_rate", float(r.not_found_rate))
rec.metric("n_frames_swept", int(len(df) // 2))
# The paper beside the kit: this notebook's section of results/paper_vs_kit.md (the runner joins them).
rec.path("05_angle_algorithm/paper_vs_kit.md").write_text(paper_report.heading_section(overall, rec.metrics))
rec.save()

# %% [markdown]
# What the reader should see: the robust variant meets the goal (mean at most 1 degree, p99 at most 3
# degrees, no flips) in every bucket; the paper's method is accurate on clean frames but its
# reference colour, read at the box centre, fails when the box is off-centre, the floor is close to
# the triangle's colour or the light changes the contrast, and those failures are flips. The robust
# heading refuses a triangle unlike the rig's instead of guessing (issue 14): on these frames it may
# refuse a few (at most 1%; the live loop then measures another frame), and it never returns a flip.
# A triangle a cable or a hand cuts is measured by its seen outline (the edge fit), or refused when
# too little of it shows.

# %%
rob = overall.set_index("method").loc["robust"]
assert rob.mean_deg <= 1.0 and rob.p99_deg <= 3.0 and rob.flip_rate == 0.0 and rob.not_found_rate <= 0.01, rob
