"""Sweeping the heading methods over headings, randomisation buckets and detector-box jitter.

Used by notebook ``05_angle_algorithm`` and the tests. Each frame is rendered once and every method
runs on the same frame and the same jittered box, so the methods are compared on identical input.
The box is the true robot box with each edge moved by up to ``jitter`` x its side (what an imperfect
detector gives) or, with a ``detector``, the detector's own box. Errors are the smallest angle
between measured and true heading; "not found" counts as a 180-degree error (and as a flip).
"""
from __future__ import annotations

import time

import numpy as np
import pandas as pd

from . import scene
from .heading import METHODS, angle_error


def sweep(headings, buckets=scene.BUCKETS, methods=tuple(METHODS), jitter: float = 0.1, seed: int = 0,
          detector=None, method_kwargs: dict | None = None) -> pd.DataFrame:
    """One row per (bucket, heading, method): error in degrees, found, time per call in ms.
    ``method_kwargs`` maps a method name to keyword arguments for it (e.g. the paper's ``colour_tol``)."""
    kw = method_kwargs or {}
    rng = np.random.default_rng(seed)
    rows = []
    for bucket in buckets:
        for hd in headings:
            robot, target, cond = scene.sample_scene(rng, bucket, heading=float(hd))
            frame, truth = scene.render(robot, target, cond)
            x0, y0, x1, y1 = truth.robot_box
            j = rng.uniform(-jitter, jitter, 4) * (x1 - x0)
            box = (x0 + j[0], y0 + j[1], x1 + j[2], y1 + j[3])
            source = "jittered truth"
            if detector is not None:
                det = detector.detect(frame).robot
                if det is None:
                    for m in methods:
                        rows.append({"bucket": bucket, "heading": float(hd), "method": m, "box": "detector",
                                     "found": False, "error": 180.0, "ms": np.nan})
                    continue
                box, source = det.box, "detector"
            for m in methods:
                t = time.perf_counter()
                r = METHODS[m](frame, box, **kw.get(m, {}))
                ms = (time.perf_counter() - t) * 1000
                err = 180.0 if r.heading is None else angle_error(r.heading, truth.robot_heading)
                rows.append({"bucket": bucket, "heading": float(hd), "method": m, "box": source,
                             "found": r.found, "error": err, "ms": ms})
    return pd.DataFrame(rows)


def summarise(df: pd.DataFrame, by=("method",)) -> pd.DataFrame:
    """Mean, p99 and max error, flip rate (error over 90 degrees, not-found included) and time per call."""
    g = df.groupby(list(by))
    out = pd.DataFrame({
        "n": g.error.size(),
        "mean_deg": g.error.mean(),
        "p99_deg": g.error.quantile(0.99),
        "max_deg": g.error.max(),
        "flip_rate": g.error.apply(lambda e: float((e > 90).mean())),
        "not_found_rate": g.found.apply(lambda f: float((~f.astype(bool)).mean())),
        "ms_per_call": g.ms.median(),
    })
    return out.reset_index()
