"""The stress families with a fleet in view: identity recall, wrong identities, headings, cycle time.

:func:`fleet_rows` renders each family's held-out frames with several robots
(:func:`hsp_lib.vision.fleet_scene.fleet_family_scene`) and perceives them
(:func:`hsp_lib.vision.fleet.perceive_fleet`): one row per robot in the truth (found or not, its
identity given, right or wrong, its heading error) plus one row per detection that matches no robot
(a false robot; wrong if it was given an identity). With ``swaps`` each frame is followed by a
second one with two robots' plates exchanged and a :class:`hsp_lib.vision.fleet.FleetTracker` of the
first: an identity the first frame gave one robot and the second gives the other is a swap given. :func:`fleet_table` sums them per family.
"""
from __future__ import annotations

import time
from collections.abc import Iterable, Sequence

import numpy as np
import pandas as pd

from . import stress
from .fleet import FleetTracker, perceive_fleet
from .fleet_scene import fleet_family_scene, render_fleet_scene
from .heading import angle_error
from .identity import PLATE_CODE, PlateCode


def _iou(a, b) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def _match(views, robots) -> dict[int, int]:
    """Truth robot index -> view index: the best IoU (at least 0.5), each view used once."""
    pairs = sorted(((_iou(v.detection.box, r.box), k, j) for k, r in enumerate(robots) for j, v in enumerate(views)),
                   reverse=True)
    out: dict[int, int] = {}
    used: set[int] = set()
    for iou, k, j in pairs:
        if iou < 0.5:
            break
        if k not in out and j not in used:
            out[k] = j
            used.add(j)
    return out


def _given(p, truth) -> dict[int, int | None]:
    """Truth robot index -> the identity the perception gave it (None: not found or refused)."""
    match = _match(p.robots, truth.robots)
    return {k: p.robots[match[k]].identity if k in match else None for k in range(len(truth.robots))}


def _rows_of(fam: str, seed: int, kind: str, p, truth, ms: float, before: dict | None = None) -> list[dict]:
    """Rows of one perceived frame; ``before``: what the previous frame gave each robot (a swap is an
    identity given here that the previous frame gave another robot)."""
    rows = []
    match = _match(p.robots, truth.robots)
    for k, r in enumerate(truth.robots):
        row = {"family": fam, "seed": seed, "frame": kind, "robot": k, "true_identity": r.identity, "found": False,
               "identity": None, "identity_ok": False, "identity_wrong": False, "heading_err": np.nan,
               "heading_refused": False, "refusal": "", "ms": ms, "swap_given": False}
        if k in match:
            v = p.robots[match[k]]
            row.update(found=True, identity=v.identity, identity_ok=v.identity == r.identity,
                       identity_wrong=v.identity is not None and v.identity != r.identity,
                       heading_refused=not v.heading.found, refusal=v.refusal[:90])
            if before is not None and v.identity is not None:
                row["swap_given"] = v.identity in before.values() and before.get(k) != v.identity
            if v.heading.found and v.identity == r.identity:
                row["heading_err"] = angle_error(v.heading.heading, r.heading)
        rows.append(row)
    for j, v in enumerate(p.robots):
        if j not in match.values():
            rows.append({"family": fam, "seed": seed, "frame": kind, "robot": -1, "true_identity": None, "found": False,
                         "identity": v.identity, "identity_ok": False, "identity_wrong": v.identity is not None,
                         "heading_err": np.nan, "heading_refused": False, "refusal": v.refusal[:90], "ms": ms,
                         "swap_given": False})
    return rows


def fleet_rows(detector, families: Sequence[str] = stress.FAMILIES, seeds: Iterable[int] = stress.held_out_seeds(30),
               n_robots: int = 3, swaps: bool = False, code: PlateCode = PLATE_CODE) -> pd.DataFrame:
    """Perceive every family's fleet frame of ``seeds`` (held-out seeds only; module docstring)."""
    seeds = list(seeds)
    bad = [s for s in seeds if s < stress.HELD_OUT_START]
    if bad:
        raise ValueError(f"fleet stress tables use held-out seeds only (>= {stress.HELD_OUT_START}); got {bad[:3]}")
    rows: list[dict] = []
    for fam in families:
        for sd in seeds:
            fs = fleet_family_scene(fam, sd, n_robots, code)
            frame, truth = render_fleet_scene(fs, code)
            tracker = FleetTracker() if swaps else None
            t0 = time.perf_counter()
            p = perceive_fleet(frame, detector, roster=fs.identities, tracker=tracker, code=code)
            ms = (time.perf_counter() - t0) * 1000
            rows += _rows_of(fam, sd, "single", p, truth, ms)
            if swaps and n_robots >= 2:
                ids = list(fs.identities)
                ids[0], ids[1] = ids[1], ids[0]
                frame2, truth2 = render_fleet_scene(fs, code, ids)
                p2 = perceive_fleet(frame2, detector, roster=fs.identities, tracker=tracker, code=code)
                rows += _rows_of(fam, sd, "swapped", p2, truth2, np.nan, _given(p, truth))
    return pd.DataFrame(rows)


def fleet_table(rows: pd.DataFrame) -> pd.DataFrame:
    """Per family (single frames): robots in view, robot recall (found), identity recall (the right
    identity given), wrong identities (given to the wrong robot, or to no robot: the goal is 0),
    heading mean / p99 / max and flips (> 90 degrees) of the robots given their right identity,
    headings refused, identities refused for two claims, and the median cycle ms per frame (every
    robot in it); with swapped frames, of the two robots whose plates were exchanged, how many were
    given an identity the first frame had given the other one (``swap_given``, the goal is 0) and how
    many were refused as a swap (an identity the first frame gave no robot is no swap to the tracker)."""
    out = []
    for fam, d in rows.groupby("family", sort=False):
        s = d[d.frame == "single"]
        real = s[s.robot >= 0]
        e = real.heading_err.dropna()
        row = {"family": fam, "extreme": fam in stress.EXTREME, "frames": int(s.seed.nunique()), "robots": len(real),
               "robot_recall": float(real.found.mean()), "identity_recall": float(real.identity_ok.mean()),
               "wrong_identities": int(s.identity_wrong.sum()),
               "false_robots": int((s.robot < 0).sum()),
               "heading_mean_deg": float(e.mean()) if len(e) else float("nan"),
               "heading_p99_deg": float(np.percentile(e, 99)) if len(e) else float("nan"),
               "heading_max_deg": float(e.max()) if len(e) else float("nan"),
               "flips": int((e > 90).sum()), "heading_refused": int(real.heading_refused.sum()),
               "double_claims": int(real.refusal.str.contains("read on").sum()),
               "ms_median": float(s.drop_duplicates("seed").ms.median())}
        w = d[(d.frame == "swapped") & (d.robot.isin([0, 1]))]
        if len(w):
            row.update(swap_robots=len(w), swap_given=int(w.swap_given.sum()),
                       swap_refused=int(w.refusal.str.contains("swap|misread code|new here", regex=True).sum()))
        out.append(row)
    return pd.DataFrame(out)
