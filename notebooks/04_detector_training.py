# %% [markdown]
# # 04 Detecting the robot and the target (Section 5.1, Figures 17-19)
#
# The paper fine-tuned EfficientDet-D0 on 117 photos of its rig (32 more for testing) and found the
# robot and the target in 820-920 ms per 800x600 frame. No photos exist here and no pretrained weights
# can be downloaded, so this kit renders its own frames (`hsp_lib.vision.scene`, with domain randomisation of
# floor, light, colour, noise, blur, JPEG, camera height, distractors and objects past the border) and
# trains a small CenterNet-style CNN from scratch (`hsp_lib.vision.detector`): the frame shrunk 4x to
# 200x150, a few strided convolutions, and per cell of a 50x38 map a heatmap per class, the centre's
# sub-cell offset and the box. One peak per class is the detection, none is "not found", two
# separate peaks (two robots) are reported as not found, unless the best peak clearly dominates (a
# tuned ratio) or only one of them holds the rig's plate and triangle (the default weights' decoding
# rules, `dominance` and `rig_match`, tuned on renders no training or measurement uses).
#
# **Why not EfficientDet-D0.** D0 has about 3.9 M parameters and needs about 2.5 GFLOPs at its 512 px
# input; it is built to be fine-tuned from ImageNet weights, which cannot be fetched here. Trained from
# scratch on this CPU it would need many hours for what a two-class, fixed-camera, top-view problem does
# not need: the cell below prints this model's size and cost against D0's. The default weights
# (`data/detector/detector.pt`) were made by the `widened` recipe, this notebook's `paper` profile, so
# the live run needs no retraining.
#
# **Real photos.** A folder with the images and one `labels.json` (format in `hsp_lib.vision.detector`'s
# docstring: per image its file, `"split": "train"` or `"test"`, and each object's class and box in
# the image's own pixels). Set `real_folder` to fine-tune the detector on the train split (the paper's
# 117) and evaluate on the test split (the paper's 32), besides the synthetic evaluation.
#
# Profiles: `smoke` trains a tiny model only to show the training path runs, and evaluates the default
# weights (`evaluate = "shipped"`); `paper` reruns the recipe that made the default weights
# (`train_recipe = "widened"`, issue 14): two fine-tune phases of the first shipped weights
# (`data/detector/detector_shipped_v1.pt`, `base_weights`) on the buckets plus the stress families of
# `hsp_lib.vision.stress` (training seeds only, below the stress table's held-out seeds) and frames
# through random tilted, distorted cameras, then the decoding rules tuned on their own renders
# (`hsp_lib.vision.widened.DEFAULT_DECODING`). `bench/detector_widened.py` compares the default with the
# first shipped weights on held-out frames. `train_recipe = "shipped"` reruns the first shipped
# weights' recipe from scratch (two phases: a full training, then a fine-tune on frames with more
# distractors and more frames without a robot). Each phase stops at `train_time_limit_s` (0: no limit).

# %% tags=["parameters"]
results_dir: str = ""            # where figures, tables and metrics go (empty: the git-ignored results/scratch/; relative: from the repo root)
seed: int = 0                    # seed of the "single" recipe (the shipped recipe fixes its seeds, 0 and 1)
eval_seed: int = 10_000          # seed of the held-out renders (never used for training)
retrain: bool = True             # train a detector in this run
train_recipe: str = "widened"    # "widened": the default weights' recipe (hsp_lib.vision.widened.WIDENED_PHASES from base_weights, then the decoding rules tuned; made data/detector/detector.pt); "shipped": the first shipped weights' two phases from scratch (hsp_lib.vision.detector.PHASES; made data/detector/detector_shipped_v1.pt); "single": one phase as below
n_train_images: int = 4000       # "single" recipe: synthetic training frames
train_steps: int = 2400          # "single" recipe: optimiser steps (batch 16)
train_time_limit_s: float = 0.0  # each training phase stops early past this many seconds (0: no limit, reproducible)
evaluate: str = "trained"        # "trained" (this run's model) or "shipped" (data/detector weights)
n_eval_images: int = 600         # held-out rendered frames (about 15 % without robot, 15 % without target)
n_latency_frames: int = 20       # frames timed for the detector's latency
weights: str = "data/detector/detector.pt"  # the default weights (what evaluate "shipped" evaluates)
base_weights: str = "data/detector/detector_shipped_v1.pt"  # where the widened recipe starts (the first shipped weights)
real_folder: str = ""            # optional folder of real photos with labels.json (empty: none)
real_finetune_steps: int = 300   # fine-tuning steps on the real train split

# %%
import matplotlib

matplotlib.use("Agg")
from dataclasses import replace
from pathlib import Path

import cv2
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import torch

from hsp_lib.kit.record import Recorder
from hsp_lib.vision import detector as D
from hsp_lib.vision import detector_eval as E
from hsp_lib.vision import report as paper_report
from hsp_lib.vision import widened as W

torch.set_num_threads(1)
rec = Recorder("04_detector_training", results_dir)
assert evaluate in ("trained", "shipped"), evaluate
D.check_recipe(train_recipe)
shipped_log = Path(weights).with_suffix(".log.csv")

# %% [markdown]
# ## Training (Figure 18: the loss)

# %%
run_log = None
if retrain:
    out = rec.path("detector/detector.pt")
    if train_recipe == "shipped":
        trained, run_log = D.fit_shipped_detector(out, time_limit_s=train_time_limit_s or None)
    elif train_recipe == "widened":
        trained, run_log = W.fit_widened_detector([replace(p, time_limit_s=train_time_limit_s or None)
                                                   for p in W.WIDENED_PHASES], out, base_weights=base_weights,
                                                  tune_decoding=W.DEFAULT_DECODING)
        rec.metric("dominance", trained.dominance)
        rec.metric("rig_match", trained.rig_match)
    else:
        trained, run_log = D.fit_detector(D.DetectorConfig(n_train=n_train_images, steps=train_steps, seed=seed,
                                                           time_limit_s=train_time_limit_s or None), out=out)
    rec.path("detector/detector.json")
    rec.path("detector/detector.log.csv")
    rec.metric("train_steps_run", int(run_log[-1]["step"]))
    rec.metric("train_seconds", float(run_log[-1]["seconds"]))
model = trained if (retrain and evaluate == "trained") else D.load_detector(weights)

fig, ax = plt.subplots(figsize=(7, 3.5))
if shipped_log.exists():
    s = pd.read_csv(shipped_log)
    ax.plot(s.step, s.loss, label="the evaluated weights' file: its training log")
    if "phase" in s and s.phase.nunique() > 1:
        ax.axvline(s.step[s.phase == 2].min(), color="grey", ls=":", lw=1, label="phase 2: hard-negative fine-tune")
if run_log:
    r = pd.DataFrame(run_log)
    ax.plot(r.step, r.loss, label="this run")
ax.set_yscale("log")
ax.set_xlabel("step (batch 16)")
ax.set_ylabel("total loss (focal heatmap + offset + box)")
ax.legend()
rec.figure(fig, "fig18_detector_loss")
plt.close(fig)

# %% [markdown]
# ## Size and cost against EfficientDet-D0

# %%
macs = D.count_macs(model.model)
n_params = sum(p.numel() for p in model.model.parameters())
d0_params, d0_flops = 3.9e6, 2.5e9
print(f"this model: {n_params / 1e3:.0f} k parameters, {2 * macs / 1e9:.3f} GFLOPs per frame; "
      f"EfficientDet-D0: {d0_params / 1e6:.1f} M, {d0_flops / 1e9:.1f} GFLOPs "
      f"({d0_params / n_params:.0f}x the parameters, {d0_flops / (2 * macs):.0f}x the compute)")
rec.metric("detector_params", int(n_params))
rec.metric("detector_gflops", 2 * macs / 1e9)
rec.metric("d0_compute_ratio", d0_flops / (2 * macs))

# %% [markdown]
# ## Evaluation on held-out renders (fresh seeds)
# Recall and precision at IoU 0.5, AP@0.5, false detections on frames without the object, and the
# centre error in px and cm (mean, p95, max), overall and per randomisation bucket.

# %%
test, frames = D.make_dataset(n_eval_images, eval_seed, p_robot=0.85, p_target=0.85, keep_frames=True)
rows = E.match_rows(model, test, frames=frames)         # the whole inference path (with its decoding rules)
summary = E.summarise(rows)
table = pd.DataFrame([{"class": k, **v} for k, v in summary.items()])
rec.table(table, "detector_eval")
buckets = E.bucket_table(rows)
rec.table(buckets, "detector_eval_by_bucket")
print(table.T.to_string())
for cls, v in summary.items():
    for key in ("recall", "precision", "ap50", "false_on_absent", "err_px_mean", "err_px_p95", "err_px_max",
                "err_cm_mean", "err_cm_p95", "err_cm_max"):
        rec.metric(f"{cls}_{key}", v[key])
rec.metric("map50", float(np.mean([v["ap50"] for v in summary.values()])))
rec.metric("goal_recall_met", all(v["recall"] == 1.0 for v in summary.values()))
rec.metric("goal_no_false_detection_met", all(v["false_on_absent"] == 0 for v in summary.values()))
rec.metric("goal_centre_p95_met", all(v["err_cm_p95"] <= 1.0 for v in summary.values()))
rec.metric("n_eval_images", n_eval_images)
rec.metric("evaluated_weights", evaluate if retrain else "shipped")

# %% [markdown]
# ## Figure 19: detections

# %%
fig, axes = plt.subplots(2, 3, figsize=(13, 6.5))
for ax, (f, t) in zip(axes.ravel(), frames[:6]):
    ax.imshow(cv2.cvtColor(E.draw_detections(f, model.detect(f)), cv2.COLOR_BGR2RGB))
    ax.set_title(t.conditions.bucket, fontsize=9)
    ax.axis("off")
rec.figure(fig, "fig19_detections")
plt.close(fig)

# %% [markdown]
# ## Latency (single thread, CPU) and the bad-input cases

# %%
lat = E.latency_ms(model, [f for f, _ in frames[:n_latency_frames]])
rec.metric("detector_ms_median", lat["median"])
rec.metric("detector_ms_p95", lat["p95"])
rec.metric("paper_detection_ms_min", 820)
print(f"detector {lat['median']:.1f} ms per frame (median), paper 820-920 ms: {820 / lat['median']:.0f}x faster")

from hsp_lib.vision import scene

two, _ = scene.render(scene.Pose(60, 60, 0), (150, 100), extra_robots=[scene.Pose(150, 40, 90)])
d2 = model.detect(two)
rec.metric("two_robots_reported_not_found", d2.robot is None)
print(d2.notes)

# %% [markdown]
# ## Real photos (only with `real_folder`)

# %%
if real_folder:
    real_train, real_test = D.load_folder(real_folder, "train"), D.load_folder(real_folder, "test")
    tuned = D.load_detector(weights)
    mix = D.make_dataset(len(real_train), seed + 1)     # fresh renders against forgetting, not the test set
    D.train(tuned.model, real_train + mix, steps=real_finetune_steps, lr=1e-3, seed=seed)
    D.save_detector(tuned.model, rec.path("detector/detector_real.pt"), {"threshold": tuned.threshold})
    rs = E.summarise(E.match_rows(tuned, real_test))
    rec.table(pd.DataFrame([{"class": k, **v} for k, v in rs.items()]), "detector_eval_real")
    for cls, v in rs.items():
        rec.metric(f"real_{cls}_recall", v["recall"])

# The paper beside the kit: this notebook's section of results/paper_vs_kit.md (the runner joins them).
rec.path("04_detector_training/paper_vs_kit.md").write_text(paper_report.detector_section(rec.metrics, buckets))
rec.save()

# %% [markdown]
# What the reader should see: nothing is ever found on frames without the object and every detection
# is right (precision 1), the centre is within 1 cm at p95, and both objects are found on (nearly)
# every frame. The goal is a recall of 100 %; `goal_recall_met` records whether this run met
# it. With the default weights on 600 held-out frames the robot is found on all 515 frames that hold
# it and the target on all 505 (the first shipped weights: 515 and 504 of 505; the widened weights
# decoded strictly: 513 of 515, two robots lost to a second, robot-like peak, which the decoding rules
# resolve: `bench/detector_widened.py`).

# %%
for cls in ("robot", "target"):
    s = summary[cls]
    assert s["false_on_absent"] == 0 and s["precision"] == 1.0, s
    assert s["err_cm_p95"] <= 1.0 and s["recall"] >= 0.99, s
assert d2.robot is None
