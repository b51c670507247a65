"""The perception notebooks' sections of ``results/paper_vs_kit.md`` (detector: notebook 04; heading: 05).

Each function turns a notebook's recorded metrics (and tables) into Markdown beside what the paper
says; every kit number is read from the metrics, every paper number from ``data/paper_results.json``
or quoted with its section. The runner joins the sections (:func:`hsp_lib.kit.notebooks.write_report`).
"""
from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from ..kit.record import markdown_table

PAPER_RESULTS = Path(__file__).resolve().parents[2] / "data" / "paper_results.json"


def _paper() -> dict[str, Any]:
    return json.loads(PAPER_RESULTS.read_text())


def _need(metrics: Mapping[str, Any], keys: list[str], where: str) -> None:
    missing = [k for k in keys if k not in metrics]
    if missing:
        raise KeyError(f"{where}: metrics {missing} not recorded (the notebook must record them before its report)")


def detector_section(metrics: Mapping[str, Any], buckets: pd.DataFrame | None = None) -> str:
    """Notebook 04 beside the paper's Section 5.1/6: EfficientDet-D0, 820-920 ms, "successful detection
    provided the ambient lighting is appropriate" (no recall or precision given).

    ``buckets``: the per-bucket table (:func:`hsp_lib.vision.detector_eval.bucket_table`; columns bucket,
    class, n, recall, err_cm_p95); given, the section adds the weakest bucket per class, which is where
    the paper's lighting condition is tested (shadows, gain, gradients are buckets of their own)."""
    keys = [f"{c}_{k}" for c in ("robot", "target") for k in ("recall", "precision", "false_on_absent", "err_cm_p95")]
    _need(metrics, keys + ["detector_ms_median", "detector_ms_p95", "n_eval_images", "detector_params"], "detector report")
    lo, hi = _paper()["table11_ms"]["object_detection"]
    rows = pd.DataFrame([{"object": c, "recall": round(metrics[f"{c}_recall"], 4), "precision": round(metrics[f"{c}_precision"], 4),
                          "false detections on frames without it": int(metrics[f"{c}_false_on_absent"]),
                          "centre error p95 (cm)": round(metrics[f"{c}_err_cm_p95"], 2)} for c in ("robot", "target")])
    lines = ["## Object detection (notebook 04; paper Sections 5.1 and 6, Table 11)", "",
             f"- Paper: EfficientDet-D0, {lo}-{hi} ms per frame; it detects the robot and the target \"provided that the "
             "ambient lighting is appropriate\" (no recall, precision or position error given).",
             f"- Kit: a {int(metrics['detector_params']):,}-parameter detector on one CPU thread, median "
             f"{metrics['detector_ms_median']:.1f} ms, p95 {metrics['detector_ms_p95']:.1f} ms per frame "
             f"({lo / metrics['detector_ms_median']:.0f}x below the paper's fastest), on "
             f"{int(metrics['n_eval_images'])} held-out rendered frames:", "", markdown_table(rows)]
    if buckets is not None:
        lines += ["", bucket_summary(buckets)]
    if "real_robot_recall" in metrics:
        lines += ["", f"- On the real-frame folder: robot recall {metrics['real_robot_recall']:.3f}, target recall "
                  f"{metrics.get('real_target_recall', float('nan')):.3f}."]
    return "\n".join(lines) + "\n"


def bucket_summary(buckets: pd.DataFrame) -> str:
    """One Markdown line: how many randomisation buckets the held-out frames span (the ``all`` row aside)
    and, per class, the bucket with the lowest recall and the one with the largest p95 centre error."""
    cols = ["bucket", "class", "n", "recall", "err_cm_p95"]
    missing = [c for c in cols if c not in buckets.columns]
    if missing:
        raise KeyError(f"detector report: bucket table lacks columns {missing}")
    b = buckets[buckets.bucket != "all"]
    if b.empty:
        raise ValueError("detector report: the bucket table has no bucket besides 'all'")
    names = sorted(b.bucket.unique())
    parts = []
    for cls, g in b[b.n > 0].groupby("class", sort=True):  # a bucket without the object has no recall
        low = g.sort_values(["recall", "bucket"]).iloc[0]
        far = g.sort_values(["err_cm_p95", "bucket"], ascending=[False, True]).iloc[0]
        recall = (f"recall {low.recall:.3f} in every bucket ({int(g.n.min())}-{int(g.n.max())} frames with it each)"
                  if g.recall.min() == g.recall.max() else
                  f"lowest recall {low.recall:.3f} ({low.bucket}, {int(low.n)} frames with it)")
        parts.append(f"{cls}: {recall}, largest p95 centre error {far.err_cm_p95:.2f} cm ({far.bucket})")
    return (f"- Per randomisation bucket ({len(names)}: {', '.join(names)}; "
            "`tables/detector_eval_by_bucket.md`): " + "; ".join(parts) + ".")


def heading_section(summary: pd.DataFrame, metrics: Mapping[str, Any]) -> str:
    """Notebook 05 beside the paper's Section 5.3: the paper gives the method (Figures 21-22) and 40-60 ms
    (Table 11), no error distribution; the kit's per-method error over the swept headings."""
    cols = ["method", "mean_deg", "p99_deg", "max_deg", "flip_rate", "not_found_rate", "ms_per_call"]
    missing = [c for c in cols if c not in summary.columns]
    if missing:
        raise KeyError(f"heading report: summary table lacks columns {missing}")
    _need(metrics, ["n_frames_swept"], "heading report")
    lo, hi = _paper()["table11_ms"]["angle"]
    t = summary[cols].copy()
    for c in ("mean_deg", "p99_deg", "max_deg", "ms_per_call"):
        t[c] = t[c].astype(float).round(2)
    for c in ("flip_rate", "not_found_rate"):
        t[c] = t[c].astype(float).round(4)
    lines = ["## Heading of the robot (notebook 05; paper Section 5.3, Figures 21-22, Table 11)", "",
             f"- Paper: the triangle's apex gives the heading; {lo}-{hi} ms per frame; no error distribution given.",
             f"- Kit: heading error over {int(metrics['n_frames_swept'])} rendered frames (a flip is an error above 90 degrees); "
             "`paper` is the paper's method as described, `robust` the kit's default:", "", markdown_table(t)]
    return "\n".join(lines) + "\n"
