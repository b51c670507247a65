"""The default detector (issue 14's widened recipe) against the first shipped weights, side by side, held-out seeds only.

    python bench/detector_widened.py [--shipped data/detector/detector_shipped_v1.pt]
                                     [--widened data/detector/detector.pt] [--eval-images 600]
                                     [--stress-frames 60] [--cameras 3] [--scenes 100] [--skip-floor]

"shipped" is the first shipped weights (``detector_shipped_v1.pt``, strict decoding), "widened" the
kit's default (``detector.pt``: the widened recipe's weights with their tuned ``dominance`` and
``rig_match`` decoding); each is decoded as its json says. Every frame goes through
``Detector.detect``, the whole inference path.

(a) notebook 04's evaluation on held-out renders of the existing buckets (seed
``detector_eval.EVAL_SEED`` = 10 000, never a training seed): per class and per bucket, recall,
precision, false detections on frames without the object, centre error (cm).
(b) the stress table (``hsp_lib.vision.stress.stress_rows``, seeds from ``HELD_OUT_START`` =
1 000 000 up: the widened recipe trains on seeds below it): robot recall, target recall (plain and
resolved by the known target position), heading p99 and flips among returned headings, refusals,
wrong cell or direction; and the issue's goals per family.
(c) recall through hidden tilted, distorted cameras (``floorcal_eval.compare``, the 'found %' of
``bench/floor_calibration.py``; cameras ``default_rng([cs, 23])``, scenes from seed 7000: the widened
recipe's cameras come from sequences tagged ``WIDEN_CAMERA_TAG``).
Then the verdict on "the existing families at least as good" (recall and precision not lower,
false detections not more, centre error p95 not more than ``--err-tol-cm`` worse, per class and per
bucket). A benchmark, not a test; one torch thread.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import pandas as pd
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from hsp_lib.vision import detector as D  # noqa: E402
from hsp_lib.vision import detector_eval as E  # noqa: E402
from hsp_lib.vision import floorcal_eval, stress  # noqa: E402

WIDENED = D.DEFAULT_WEIGHTS
NAMES = ("shipped", "widened")


def side(tables: dict[str, pd.DataFrame], keys: list[str], cols: list[str]) -> pd.DataFrame:
    """One table: the ``keys`` columns, then each of ``cols`` for shipped and widened next to each other."""
    a, b = (tables[n].set_index(keys) for n in NAMES)
    out = pd.DataFrame(index=a.index)
    for c in cols:
        out[f"{c} shipped"], out[f"{c} widened"] = a[c], b[c]
    return out.reset_index()


def show(title: str, df: pd.DataFrame) -> None:
    print(f"\n{title}")
    with pd.option_context("display.width", 260, "display.max_columns", 40):
        print(df.round(3).to_string(index=False))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shipped", default=str(D.SHIPPED_V1_WEIGHTS))
    ap.add_argument("--widened", default=str(WIDENED))
    ap.add_argument("--eval-images", type=int, default=600, help="held-out bucket renders (notebook 04: 600)")
    ap.add_argument("--stress-frames", type=int, default=60, help="held-out frames per stress family")
    ap.add_argument("--cameras", type=int, default=3, help="hidden tilted cameras (seeds 0..n-1)")
    ap.add_argument("--scenes", type=int, default=100, help="held-out scenes per hidden camera")
    ap.add_argument("--skip-floor", action="store_true", help="leave out (c)")
    ap.add_argument("--err-tol-cm", type=float, default=0.1, help="centre error p95 may be this much worse")
    ap.add_argument("--out", default="", help="folder for the tables as CSV (empty: none)")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    dets = {"shipped": D.load_detector(a.shipped), "widened": D.load_detector(a.widened)}
    t0 = time.perf_counter()
    for n, d in dets.items():
        print(f"{n}: {a.shipped if n == 'shipped' else a.widened} (dominance {d.dominance or 'none'}, "
              f"rig_match {d.rig_match})")
    print(f"torch threads = {torch.get_num_threads()}")

    # (a) the existing buckets
    test, frames = D.make_dataset(a.eval_images, E.EVAL_SEED, p_robot=0.85, p_target=0.85, keep_frames=True)
    rows = {n: E.match_rows(d, test, frames=frames) for n, d in dets.items()}
    del frames
    summ = {n: pd.DataFrame([{"class": k, **v} for k, v in E.summarise(r).items()]) for n, r in rows.items()}
    by_bucket = {n: E.bucket_table(r) for n, r in rows.items()}
    overall = side(summ, ["class"], ["recall", "precision", "ap50", "false_on_absent", "err_cm_mean", "err_cm_p95",
                                     "err_cm_max"])
    buckets = side(by_bucket, ["bucket", "class"], ["recall", "precision", "err_cm_mean", "err_cm_p95"])
    show(f"(a) held-out bucket renders (seed {E.EVAL_SEED}, {a.eval_images} frames): overall", overall)
    show("(a) by bucket", buckets)

    # (b) the stress families
    seeds = stress.held_out_seeds(a.stress_frames)
    st = {n: stress.stress_table(stress.stress_rows(d, seeds=seeds)) for n, d in dets.items()}
    stress_side = side(st, ["family", "extreme"], ["robot_recall", "robot_precision", "target_recall",
                                                   "target_recall_known", "heading_p99_deg", "flips", "refused_headings",
                                                   "wrong_cell_or_dir"])
    show(f"(b) stress families (held-out seeds {seeds.start}..{seeds.stop - 1}, {a.stress_frames} frames each)",
         stress_side)
    goals = {n: stress.goals(t) for n, t in st.items()}
    g = side(goals, ["family"], ["recall_ok", "zero_flips", "p99_ok", "all"])
    show("(b) issue 14's goals per family (recall >= 0.98 but in the extreme families, zero flips, p99 <= 3 deg)", g)

    # (c) hidden tilted, distorted cameras
    fl = None
    if not a.skip_floor:
        fl = {n: floorcal_eval.compare(d, tuple(range(a.cameras)), a.scenes)[0] for n, d in dets.items()}
        floor_side = side(fl, ["camera"], ["found_pct", "wrong_cell_pct", "wrong_direction_pct", "heading_err_p99_deg"])
        show(f"(c) through hidden cameras (tilt 6-8 deg, k1 -0.2..-0.3; {a.cameras} cameras x {a.scenes} "
             "held-out scenes)", floor_side)

    # the verdict on the existing families
    worse = []
    for key, tab in (("overall", overall), ("bucket", buckets)):
        for _, r in tab.iterrows():
            name = f"{key} {r.get('bucket', '')} {r['class']}".replace("  ", " ")
            if r["recall widened"] < r["recall shipped"]:
                worse.append(f"{name}: recall {r['recall shipped']:.3f} -> {r['recall widened']:.3f}")
            if r["precision widened"] < r["precision shipped"]:
                worse.append(f"{name}: precision {r['precision shipped']:.3f} -> {r['precision widened']:.3f}")
            if r["err_cm_p95 widened"] > r["err_cm_p95 shipped"] + a.err_tol_cm:
                worse.append(f"{name}: centre err p95 {r['err_cm_p95 shipped']:.3f} -> {r['err_cm_p95 widened']:.3f} cm")
        if key == "overall":
            for _, r in tab.iterrows():
                if r["false_on_absent widened"] > r["false_on_absent shipped"]:
                    worse.append(f"overall {r['class']}: false detections {r['false_on_absent shipped']} -> "
                                 f"{r['false_on_absent widened']}")
    print("\nexisting families at least as good (recall, precision, false detections; centre p95 within "
          f"{a.err_tol_cm:g} cm): " + ("yes" if not worse else "NO: " + "; ".join(worse)))
    better = stress_side[~stress_side.extreme]
    n_up = int((better["robot_recall widened"] > better["robot_recall shipped"]).sum())
    n_down = int((better["robot_recall widened"] < better["robot_recall shipped"]).sum())
    prec_down = [f"{r.family}: {r['robot_precision shipped']:.3f} -> {r['robot_precision widened']:.3f}"
                 for _, r in stress_side.iterrows() if r["robot_precision widened"] < r["robot_precision shipped"]]
    print("stress families: robot precision at least as good in every family: "
          + ("yes" if not prec_down else "NO: " + "; ".join(prec_down)))
    print(f"stress families (non-extreme): robot recall higher in {n_up}, lower in {n_down} of {len(better)}; "
          f"families meeting every goal: shipped {int(goals['shipped']['all'].sum())}, "
          f"widened {int(goals['widened']['all'].sum())} of {len(g)}")
    if fl is not None:
        f_s, f_w = (fl[n].found_pct.tolist() for n in NAMES)
        print("found % through cameras, shipped -> widened: " + "; ".join(
            f"{c}: {s:.1f} -> {w:.1f}" for c, s, w in zip(fl["shipped"].camera, f_s, f_w)))
    if a.out:
        out = Path(a.out)
        out.mkdir(parents=True, exist_ok=True)
        for name, df in (("eval_overall", overall), ("eval_by_bucket", buckets), ("stress", stress_side), ("goals", g)) + \
                ((("floor", floor_side),) if fl is not None else ()):
            df.to_csv(out / f"{name}.csv", index=False)
    print(f"\nwall {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
