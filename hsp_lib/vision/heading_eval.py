"""Sweeping the heading methods over headings, randomisation buckets and detector-box jitter.

Used by notebook ``05_angle_algorithm`` and the tests. Each frame is rendered once and every method
runs on the same frame and the same jittered box, so the methods are compared on identical input.
The box is the true robot box with each edge moved by up to ``jitter`` x its side (what an imperfect
detector gives) or, with a ``detector``, the detector's own box. Errors are the smallest angle
between measured and true heading; "not found" is counted apart (:func:`summarise`).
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
            assert truth.robot_box is not None and truth.robot_heading is not None     # sample_scene draws a robot
            x0, y0, x1, y1 = truth.robot_box
            j = rng.uniform(-jitter, jitter, 4) * (x1 - x0)
            box = (x0 + j[0], y0 + j[1], x1 + j[2], y1 + j[3])
            source = "jittered truth"
            if detector is not None:
                try:
                    det = detector.detect(frame).robot
                except ValueError:            # a frame check refused it (blown out): not found
                    det = None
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
    """Per group: mean, p99 and max error and the flip rate (error over 90 degrees) over the frames
    where the method gave a heading, the rate of "not found" (which never hides among the errors:
    both are reported), and the median time per call."""
    rows = []
    for key, d in df.groupby(list(by)):
        key = key if isinstance(key, tuple) else (key,)
        e = d.error[d.found.astype(bool)]
        rows.append({**dict(zip(by, key)), "n": len(d),
                     "mean_deg": float(e.mean()) if len(e) else float("nan"),
                     "p99_deg": float(e.quantile(0.99)) if len(e) else float("nan"),
                     "max_deg": float(e.max()) if len(e) else float("nan"),
                     "flip_rate": float((e > 90).sum() / len(d)),
                     "not_found_rate": float(1 - len(e) / len(d)),
                     "ms_per_call": float(d.ms.median())})
    return pd.DataFrame(rows)
