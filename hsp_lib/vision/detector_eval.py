"""How well the detector does: recall, precision, AP@0.5, centre error (px and cm), latency, figures.

Used by notebook ``04_detector_training`` and the tests. A detection matches a ground-truth object of
its class when their boxes overlap with IoU >= 0.5; AP@0.5 is the all-point interpolated area under
the precision-recall curve of every reported detection ranked by score (one class at a time).
Centre errors are in full-frame px and in cm (px / the frame's px per cm; for real photos, where
that is unknown, the robot box side / 16 cm as in the paper's equation 2).
"""
from __future__ import annotations

import time

import cv2
import numpy as np
import pandas as pd

from .detector import CLASSES, Detector, Sample
from .rig import RIG

EVAL_SEED = 10_000
"""Seed of the held-out rendered frames of the evaluation table (notebook 04's ``eval_seed``,
``bench/detector_widened.py``): no training recipe renders from it."""


def iou(a, b) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def match_rows(detector: Detector, samples: list[Sample], batch: int = 32, frames=None) -> pd.DataFrame:
    """One row per (image, class): truth present?, detection present?, score, IoU, centre error.
    ``frames``: the samples' full 800x600 frames (``make_dataset(..., keep_frames=True)``, the frames
    or (frame, truth) pairs): then every frame goes through :meth:`Detector.detect`, the whole
    inference path (with the weights' ``rig_match`` step); else the shrunk images through
    :meth:`Detector.detect_small` (the network and decoding alone)."""
    if frames is not None and len(frames) != len(samples):
        raise ValueError(f"match_rows: {len(frames)} frames for {len(samples)} samples")
    rows = []
    for start in range(0, len(samples), batch):
        chunk = samples[start:start + batch]
        if frames is None:
            dets = detector.detect_small(np.stack([s.image for s in chunk]))
        else:
            dets = [detector.detect(f[0] if isinstance(f, tuple) else f, check=False) for f in frames[start:start + batch]]
        for k, (s, d) in enumerate(zip(chunk, dets)):
            ppc = s.px_per_cm
            robot_gt = [o for o in s.objects if o[0] == 0]
            if ppc is None and robot_gt:
                o = robot_gt[0]
                ppc = max(o[5] - o[3], o[6] - o[4]) / RIG.robot_diameter_cm
            for ci, name in enumerate(CLASSES):
                gt = [o for o in s.objects if o[0] == ci]
                det = d.robot if ci == 0 else d.target
                row = {"image": start + k, "bucket": s.bucket, "cls": name, "has_truth": bool(gt),
                       "detected": det is not None, "score": det.score if det else np.nan,
                       "iou": np.nan, "err_px": np.nan, "err_cm": np.nan, "ambiguous": d.candidates.get(name, 0) > 1}
                if gt and det:
                    o = gt[0]
                    row["iou"] = iou(det.box, o[3:])
                    row["err_px"] = float(np.hypot(det.center[0] - o[1], det.center[1] - o[2]))
                    row["err_cm"] = row["err_px"] / ppc if ppc else np.nan
                rows.append(row)
    df = pd.DataFrame(rows)
    df["tp"] = df.detected & df.has_truth & (df.iou >= 0.5)
    return df


def average_precision(df: pd.DataFrame) -> float:
    """All-point interpolated AP of one class's rows (from :func:`match_rows`)."""
    n_gt = int(df.has_truth.sum())
    d = df[df.detected].sort_values("score", ascending=False)
    if n_gt == 0:
        return float("nan")
    tp = d.tp.to_numpy().astype(float)
    ctp, cfp = np.cumsum(tp), np.cumsum(1 - tp)
    rec, prec = ctp / n_gt, ctp / np.maximum(ctp + cfp, 1e-9)
    mrec = np.concatenate([[0.0], rec, [1.0]])
    mpre = np.concatenate([[1.0], prec, [0.0]])
    for i in range(len(mpre) - 2, -1, -1):
        mpre[i] = max(mpre[i], mpre[i + 1])
    idx = np.nonzero(mrec[1:] != mrec[:-1])[0]
    return float(np.sum((mrec[idx + 1] - mrec[idx]) * mpre[idx + 1]))


def summarise(df: pd.DataFrame) -> dict:
    """Key numbers per class and overall: recall, precision, AP50, false detections on empty frames,
    centre error mean/p95/max in px and cm."""
    out = {}
    for name in CLASSES:
        d = df[df.cls == name]
        n_gt, n_det = int(d.has_truth.sum()), int(d.detected.sum())
        tp = int(d.tp.sum())
        e = d[d.tp]
        out[name] = {
            "n_truth": n_gt, "n_absent": int((~d.has_truth).sum()),
            "recall": tp / n_gt if n_gt else float("nan"),
            "precision": tp / n_det if n_det else 1.0,
            "ap50": average_precision(d),
            "false_on_absent": int((d.detected & ~d.has_truth).sum()),
            "err_px_mean": float(e.err_px.mean()) if len(e) else float("nan"),
            "err_px_p95": float(np.percentile(e.err_px, 95)) if len(e) else float("nan"),
            "err_px_max": float(e.err_px.max()) if len(e) else float("nan"),
            "err_cm_mean": float(e.err_cm.mean()) if len(e) else float("nan"),
            "err_cm_p95": float(np.percentile(e.err_cm, 95)) if len(e) else float("nan"),
            "err_cm_max": float(e.err_cm.max()) if len(e) else float("nan"),
        }
    return out


def bucket_table(df: pd.DataFrame) -> pd.DataFrame:
    """Recall, precision and centre error (cm) per randomisation bucket and class."""
    rows = []
    for (bucket, name), d in df.groupby(["bucket", "cls"]):
        if name not in CLASSES:
            continue
        s = summarise(d.assign(cls=name))[name]
        rows.append({"bucket": bucket, "class": name, "n": s["n_truth"], "recall": s["recall"],
                     "precision": s["precision"], "err_cm_mean": s["err_cm_mean"], "err_cm_p95": s["err_cm_p95"],
                     "err_cm_max": s["err_cm_max"]})
    return pd.DataFrame(rows)


def latency_ms(detector: Detector, frames: list[np.ndarray], repeats: int = 3) -> dict:
    """Detector time per 800x600 frame (shrink + CNN + decode), ms: median and p95 over the calls."""
    detector.detect(frames[0])
    ts = []
    for _ in range(repeats):
        for f in frames:
            t = time.perf_counter()
            detector.detect(f)
            ts.append((time.perf_counter() - t) * 1000)
    return {"median": float(np.median(ts)), "p95": float(np.percentile(ts, 95))}


def draw_detections(frame: np.ndarray, dets) -> np.ndarray:
    """Boxes, centres and scores drawn on a copy of the frame (Figure 19)."""
    img = frame.copy()
    for det, col in ((dets.robot, (255, 0, 255)), (dets.target, (0, 200, 255))):
        if det is None:
            continue
        x0, y0, x1, y1 = (int(round(v)) for v in det.box)
        cv2.rectangle(img, (x0, y0), (x1, y1), col, 2)
        cv2.drawMarker(img, tuple(int(round(v)) for v in det.center), col, cv2.MARKER_CROSS, 10, 2)
        # large enough to read when six frames share one figure: dark outline, then the colour
        label = f"{det.cls} {det.score:.2f}"
        (tw, _), _ = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, 1.0, 5)
        org = (min(x0, img.shape[1] - tw - 4), max(26, y0 - 8))  # kept inside the frame
        cv2.putText(img, label, org, cv2.FONT_HERSHEY_SIMPLEX, 1.0, (0, 0, 0), 5, cv2.LINE_AA)
        cv2.putText(img, label, org, cv2.FONT_HERSHEY_SIMPLEX, 1.0, col, 2, cv2.LINE_AA)
    return img
