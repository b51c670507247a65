"""The "widened" detector training recipe, the recipe of the kit's default weights: the
first shipped recipe's buckets plus the stress-condition families of :mod:`hsp_lib.vision.stress`
and frames through random tilted, distorted cameras (:func:`hsp_lib.vision.scene.sample_camera`), as
fine-tune phases of the first shipped weights (:data:`WIDENED_PHASES`, :func:`fit_widened_detector`;
notebook 04's ``train_recipe="widened"``), then the decoding rules tuned on renders of their own
(:class:`DominanceTuning`, :data:`DEFAULT_DECODING`: the ``dominance`` ratio and ``rig_match`` of
:mod:`hsp_lib.vision.detector`). ``bench/detector_widened.py`` compares the default weights with the
first shipped ones (``detector_shipped_v1.pt``) on held-out frames.

A module of its own: it renders (scene, stress, floorcal_eval) and runs the perception cycle's auto
gain, which :mod:`hsp_lib.vision.detector` (the inference path, also on the real rig) must not import.
"""
from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from ..kit.machine import torch_settings
from . import floorcal_eval, scene, stress
from .detector import (
    DEFAULT_THRESHOLD,
    DEFAULT_WEIGHTS,
    SHIPPED_V1_WEIGHTS,
    CenterNet,
    Detector,
    Sample,
    fit_shipped_detector,
    load_detector,
    make_dataset,
    preprocess,
    save_detector,
    train,
    truth_objects,
)
from .perception import auto_gain

WIDEN_CAMERA_TAG = 14_015
"""First word of every training camera's and camera scene's seed sequence
(``default_rng([WIDEN_CAMERA_TAG, k])``, ``default_rng([WIDEN_CAMERA_TAG, k, i])``): the measuring
code draws its hidden cameras from ``default_rng([cs, 23])`` and their scenes from
``default_rng([seed, i, 41])`` (:mod:`hsp_lib.vision.floorcal_eval`, ``SimCamera``), sequences that
never start with this tag, so no training camera or scene is a measured one."""

WIDEN_FAMILIES = tuple(f for f in ("shadow", "highlight", "occluder", "out_of_frame", "rim_parts", "dark", "bright",
                                   "wood", "lookalike", "combined"))
"""The stress families the widened recipe trains on: every non-extreme family but ``clean`` (the
buckets hold the clean renders). The extreme families (``dark_extreme``: gain under 0.2;
``out_of_frame_extreme``: more than half the plate out of view) are left out, neither positives nor
negatives: there a refusal is the right answer, and refusing is the heading's and the perception
cycle's job (the rig-triangle checks, the frame check), not the detector's. Labelling a robot that is
plainly there as absent would teach the detector to miss robots in the neighbouring non-extreme
ranges (gain 0.2-0.3, 30-50 % out of view), where the goal is recall 0.98; labelling it present
would teach boxes around a sliver of plate that the heading then has to refuse anyway."""


@dataclass(frozen=True)
class WidenedRecipe:
    """One phase of the "widened" detector training recipe (``train_recipe="widened"``,
    :data:`WIDENED_PHASES`): a fine-tune from ``base`` weights on a mix of the shipped recipe's buckets, the stress families and frames
    seen through random tilted, distorted cameras.

    Seeds (training only; :func:`widened_seed_plan` lists them, and a test checks them against the
    measuring code's): bucket frames from ``make_dataset(..., bucket_seed)`` (the shipped phases use
    seeds 0 and 1, notebook 04's held-out renders 10 000, ``detector_eval``/notebook 05 their own
    eval seeds); stress frames from :func:`hsp_lib.vision.stress.training_seeds` (``stress_offset`` up,
    always below :data:`hsp_lib.vision.stress.HELD_OUT_START` = 1 000 000, where the held-out
    measurement seeds of the stress table start); cameras and camera scenes from sequences tagged
    :data:`WIDEN_CAMERA_TAG` (the floor-calibration measurement uses ``[cs, 23]`` and ``[7000 + ..., i, 41]``)."""

    n_train: int = 4400
    """Training frames rendered in all (the shares below split them)."""
    share_stress: float = 0.35
    """Share of ``n_train`` drawn from the stress families (:data:`WIDEN_FAMILIES`, equal parts)."""
    share_camera: float = 0.15
    """Share of ``n_train`` from the buckets seen through a random training camera
    (:func:`hsp_lib.vision.scene.sample_camera`, tilt up to ``camera_tilt_max_deg``, barrel distortion)."""
    p_family_camera: float = 0.25
    """Probability that a stress-family frame is seen through a random training camera too."""
    families: tuple = WIDEN_FAMILIES
    """The stress families trained on (no extreme family: see :data:`WIDEN_FAMILIES`)."""
    n_cameras: int = 64
    """Distinct training cameras the camera frames cycle through."""
    camera_tilt_max_deg: float = 10.0
    """Largest training camera tilt off vertical (a little past the 8 degrees the goals name)."""
    bucket_seed: int = 2
    """Seed of the bucket frames (``make_dataset``), distinct from every measuring seed."""
    stress_offset: int = 0
    """First stress training seed (:func:`hsp_lib.vision.stress.training_seeds`)."""
    camera_offset: int = 0
    """First camera-scene index (scene ``i`` is drawn from ``[WIDEN_CAMERA_TAG, i % n_cameras, i]``)."""
    share_decoy: float = 0.0
    """Share of ``n_train`` from the decoy family (:func:`decoy_frame`): robot-like things that are not
    the robot (empty plates with something across them, plates with a non-rig mark, marks of the
    triangle's colour without a plate) beside the robot, labelled as nothing: hard negatives."""
    decoy_offset: int = 0
    """First decoy-frame index (frame ``i`` is drawn from ``[WIDEN_CAMERA_TAG, 3, i]``)."""
    gain_like_perceive: bool = True
    """Stress and camera frames pass through :func:`hsp_lib.vision.perception.auto_gain` first, so
    the detector trains on a dim frame as the perception cycle shows it to the detector."""
    p_all: float = 0.6
    """Bucket frames: probability of the "all" bucket (as the shipped phase 1)."""
    p_robot: float = 0.85
    """Bucket frames: probability the robot is in view (the rest are negatives)."""
    p_target: float = 0.85
    """Bucket frames: probability the target is in view."""
    base: str = "shipped"
    """Weights the phase starts from: "shipped" (``base_weights`` of :func:`fit_widened_detector`,
    default :data:`hsp_lib.vision.detector.SHIPPED_V1_WEIGHTS`, the shipped recipe's result), "retrain" (run the shipped recipe's phases first), "scratch" (fresh weights) or
    "previous" (the previous phase's result, :data:`WIDENED_PHASES`)."""
    steps: int = 1500
    """Optimiser steps of the phase (AdamW, cosine schedule)."""
    lr: float = 1e-3
    """Peak learning rate (the shipped fine-tune phase's)."""
    batch: int = 16
    """Frames per minibatch."""
    seed: int = 2
    """Seeds the batch order and, with ``base="scratch"``, the initial weights."""
    threshold: float = DEFAULT_THRESHOLD
    """Detection threshold saved with the weights."""
    time_limit_s: float | None = 900.0
    """Wall seconds after which the phase stops early (the log says at which step); None: no limit."""

    def __post_init__(self):
        for k in ("n_train", "n_cameras", "steps", "batch"):
            if int(getattr(self, k)) < 1:
                raise ValueError(f"widened recipe: {k} must be a positive integer, got {getattr(self, k)!r}")
        for k in ("share_stress", "share_camera", "share_decoy", "p_family_camera", "p_all", "p_robot", "p_target"):
            if not 0.0 <= getattr(self, k) <= 1.0:
                raise ValueError(f"widened recipe: {k} must be a proportion in [0, 1], got {getattr(self, k)!r}")
        if self.share_stress + self.share_camera + self.share_decoy > 1.0:
            raise ValueError(f"widened recipe: share_stress + share_camera + share_decoy must be at most 1, got "
                             f"{self.share_stress} + {self.share_camera} + {self.share_decoy}")
        bad = [f for f in self.families if f not in stress.FAMILIES or f in stress.EXTREME]
        if bad:
            raise ValueError(f"widened recipe: families {bad} are unknown or extreme; choose from "
                             f"{[f for f in stress.FAMILIES if f not in stress.EXTREME]}")
        if self.base not in WIDEN_BASES:
            raise ValueError(f"widened recipe: base {self.base!r} unknown; choose one of {WIDEN_BASES}")

    def counts(self) -> dict:
        """Frames of each part: buckets, per stress family, through cameras."""
        n_stress = int(round(self.n_train * self.share_stress))
        per_family = n_stress // max(1, len(self.families)) if self.families else 0
        n_camera = int(round(self.n_train * self.share_camera))
        n_decoy = int(round(self.n_train * self.share_decoy))
        return {"buckets": self.n_train - per_family * len(self.families) - n_camera - n_decoy, "per_family": per_family,
                "camera": n_camera, "decoy": n_decoy}


WIDEN_BASES = ("shipped", "retrain", "scratch", "previous")
"""Where the widened phase starts (:attr:`WidenedRecipe.base`)."""

def training_camera(k: int, tilt_max_deg: float = 10.0):
    """Training camera ``k``: :func:`hsp_lib.vision.scene.sample_camera` from ``[WIDEN_CAMERA_TAG, k]``."""
    return scene.sample_camera(np.random.default_rng([WIDEN_CAMERA_TAG, int(k)]), tilt_max_deg=tilt_max_deg)


def widened_seed_plan(r: WidenedRecipe = WidenedRecipe()) -> dict:
    """Every seed the recipe's data uses: ``bucket_seed``, the stress seeds (one range for every
    family), the camera sequences and the camera-scene sequences."""
    n = r.counts()
    return {"bucket_seed": r.bucket_seed, "stress_seeds": stress.training_seeds(n["per_family"], r.stress_offset),
            "camera_seqs": [(WIDEN_CAMERA_TAG, k) for k in range(r.n_cameras)],
            "camera_scene_seqs": [(WIDEN_CAMERA_TAG, i % r.n_cameras, i)
                                  for i in range(r.camera_offset, r.camera_offset + n["camera"])],
            "decoy_seqs": [(WIDEN_CAMERA_TAG, 3, i) for i in range(r.decoy_offset, r.decoy_offset + n["decoy"])]}


def _seen(frame: np.ndarray, r: WidenedRecipe) -> np.ndarray:
    if not r.gain_like_perceive:
        return frame
    return auto_gain(frame)[0]


def widened_dataset(r: WidenedRecipe = WidenedRecipe()) -> list[Sample]:
    """The recipe's training samples (deterministic from the recipe: the same recipe, the same
    samples), buckets first, then each stress family, then the camera frames."""
    plan, n = widened_seed_plan(r), r.counts()
    out = make_dataset(n["buckets"], r.bucket_seed, p_all=r.p_all, p_robot=r.p_robot, p_target=r.p_target)
    cams = [training_camera(k, r.camera_tilt_max_deg) for k in range(r.n_cameras)]
    for fi, fam in enumerate(r.families):
        for sd in plan["stress_seeds"]:
            s = stress.family_scene(fam, sd)
            pick = np.random.default_rng([WIDEN_CAMERA_TAG, 1_000_000 + fi, sd])   # camera or not, which one
            cam = cams[int(pick.integers(len(cams)))] if pick.random() < r.p_family_camera else None
            frame, truth = stress.render_scene(s, camera=cam)
            out.append(Sample(preprocess(_seen(frame, r)), truth_objects(truth), f"stress:{fam}" + (":camera" if cam else ""),
                              truth.robot_heading, truth.px_per_cm))
    buckets = [b for b in scene.BUCKETS if b != "scale"]     # the camera's height error is the scale change
    for seq in plan["camera_scene_seqs"]:
        cam = cams[seq[1]]
        rng = np.random.default_rng(list(seq))
        robot, target = floorcal_eval.sample_floor_scene(rng, cam)
        bucket = "all" if rng.random() < r.p_all else buckets[seq[2] % len(buckets)]
        cond = scene.sample_conditions(rng, bucket)
        cond.scale = 1.0
        show_r, show_t = rng.random() < r.p_robot, rng.random() < r.p_target
        frame, truth = scene.render(robot if show_r else None, target if show_t else None, cond, camera=cam)
        out.append(Sample(preprocess(_seen(frame, r)), truth_objects(truth), f"camera:{bucket}", truth.robot_heading,
                          truth.px_per_cm))
    for seq in plan["decoy_seqs"]:
        frame, truth = decoy_frame(np.random.default_rng(list(seq)), p_robot=r.p_robot, p_target=r.p_target)
        out.append(Sample(preprocess(_seen(frame, r)), truth_objects(truth), "decoy", truth.robot_heading,
                          truth.px_per_cm))
    return out


DECOY_KINDS = ("plate_marked", "mark")
"""The decoy family's robot-like things (:func:`decoy_frame`). No empty plate with something across
it: that is what a robot whose triangle a hand covers looks like (the ``occluder`` stress family, a
robot to find); a first try of phase 3 with such decoys lost occluded robots (held-out occluder
recall 0.98 -> 0.88)."""


def decoy_frame(rng: np.random.Generator, p_robot: float = 0.85, p_target: float = 0.85,
                ) -> tuple[np.ndarray, scene.Truth]:
    """A hard-negative training frame: a bucket scene ("all", "distractors" or "clean") with 1-3
    robot-like decoys (:data:`DECOY_KINDS`), none of them the robot: ``plate_marked`` an empty plate
    of the robot's size with a small mark that is not the rig's triangle (a rectangle or a disc of
    any colour, 0.35-0.7 of the plate's radius), ``mark`` a rectangle, disc or triangle of a warm colour (the triangle's red,
    orange, pink, magenta) on the bare floor. 40 % of the decoys lie beside the robot (1.4-3 plate
    diameters from its centre), 30 % at an image border, partly out of view (what a robot mostly
    out of frame looks like, without its triangle), the rest anywhere clear of the robot and the
    target. The truth holds only the real robot and target."""
    bucket = ("all", "distractors", "clean")[int(rng.integers(3))]
    robot, target, cond = scene.sample_scene(rng, bucket, p_robot=p_robot, p_target=p_target)
    cond.scale = 1.0 if bucket == "all" else cond.scale
    R = scene.ROBOT_DIAMETER_CM / 2 * scene.PX_PER_CM * cond.scale
    items = [(str(DECOY_KINDS[int(rng.integers(len(DECOY_KINDS)))]), rng.uniform(0, 1, 8),
              np.clip(np.asarray(cond.plate_bgr) + rng.uniform(-25, 10, 3), 0, 255),
              np.array([rng.uniform(0, 200), rng.uniform(0, 180), rng.uniform(150, 255)]), rng.uniform(0, 255, 3))
             for _ in range(int(rng.integers(1, 4)))]

    def draw(img, truth):
        placed = [(np.asarray(truth.robot_center, float), 2.3 * R)] if truth.robot_center is not None else []
        if truth.target_center is not None:
            placed.append((np.asarray(truth.target_center, float), R + 0.75 * scene.TARGET_SIDE_CM * scene.PX_PER_CM))
        for kind, u, plate, red, col in items:
            where = "beside" if truth.robot_center is not None and u[0] < 0.4 else ("border" if u[0] < 0.7 else "anywhere")
            for _t in range(40):
                if where == "beside":
                    a, d = 2 * np.pi * u[1], (2.8 + 3.2 * u[2]) * R
                    p = np.asarray(truth.robot_center, float) + d * np.array([np.cos(a), np.sin(a)])
                elif where == "border":                 # centre from 0.3 R outside to 0.6 R inside an edge
                    inset = (-0.3 + 0.9 * u[2]) * R
                    along = u[1] * np.array([scene.IMAGE_W, scene.IMAGE_H])
                    edge = int(4 * u[7]) % 4            # left, right, top, bottom
                    p = np.array([[inset, along[1]], [scene.IMAGE_W - 1 - inset, along[1]],
                                  [along[0], inset], [along[0], scene.IMAGE_H - 1 - inset]][edge])
                else:
                    p = np.array([R + u[1] * (scene.IMAGE_W - 2 * R), R + u[2] * (scene.IMAGE_H - 2 * R)])
                inside = -R < p[0] < scene.IMAGE_W + R and -R < p[1] < scene.IMAGE_H + R
                if all(np.hypot(*(p - q)) > m for q, m in placed) and inside:
                    break
                u = (u + 0.618) % 1.0
            else:
                continue
            placed.append((p, 2.2 * R))
            c = (int(p[0]), int(p[1]))
            rad = R * (0.85 + 0.25 * u[3])
            ang = 180 * u[4]
            if kind != "mark":
                cv2.circle(img, c, int(rad), tuple(float(v) for v in plate), -1, cv2.LINE_AA)
            mark = col if kind == "plate_marked" else red
            size = rad * ((0.35 + 0.35 * u[5]) if kind == "plate_marked" else (0.5 + 0.5 * u[5]))
            shape = int(u[6] * (3 if kind == "mark" else 2))
            if shape == 0:
                rect = ((float(p[0]), float(p[1])), (size, size * (0.3 + 0.7 * u[7])), float(ang))
                cv2.fillPoly(img, [cv2.boxPoints(rect).astype(np.int32)], tuple(float(v) for v in mark), cv2.LINE_AA)
            elif shape == 1:
                cv2.circle(img, c, int(size / 2), tuple(float(v) for v in mark), -1, cv2.LINE_AA)
            else:                                   # a triangle of the triangle's colour, no plate
                k = np.deg2rad(ang + np.array([0.0, 140.0, 220.0]))
                pts = p + 0.6 * size * np.column_stack([np.cos(k), np.sin(k)]) * np.array([[1.3], [1.0], [1.0]])
                cv2.fillPoly(img, [pts.astype(np.int32)], tuple(float(v) for v in mark), cv2.LINE_AA)

    return scene.render(robot, target, cond, overlay=draw)


def _repo_relative(path) -> str:
    p, root = Path(path).resolve(), DEFAULT_WEIGHTS.parents[2]
    return str(p.relative_to(root)) if p.is_relative_to(root) else str(p)


WIDENED_PHASES = (WidenedRecipe(),
                  WidenedRecipe(n_train=1600, share_stress=0.3, share_camera=0.1, p_all=0.8, p_robot=0.7, p_target=0.8,
                                bucket_seed=3, stress_offset=1000, camera_offset=10_000, base="previous", steps=600,
                                lr=5e-4, seed=3))
"""The widened recipe's two phases, like the shipped recipe's: the widening phase from the shipped
weights, then a hard-negative fine-tune at half the rate on frames with more "all"-bucket
distractors and more frames without the robot (the shipped phase 2's proportions), with a smaller
share of the stress families and cameras so that they are not forgotten. Phase 1 alone
(``data/detector/detector_widened_phase1.pt``) lost robots on notebook 04's held-out bucket renders
that the shipped weights found (recall 0.994 against 1.0, one false robot detection; the
"distractors" bucket the worst): the shipped recipe's remedy for that is its hard-negative phase.
After phase 2 the false detection is gone but 2 of 515 robots are still lost, both to a second
robot-like peak (an empty white plate under a coloured rectangle, a red-orange rectangle on a pale
floor: what an occluded robot looks like), which the detector reports as ambiguous
(``bench/detector_widened.py``). The default weights (``data/detector/detector.pt``) are these two
phases' weights with the decoding rules tuned (:data:`DEFAULT_DECODING`): the rig-match step resolves
both. A third phase of decoy hard negatives (``share_decoy``, :func:`decoy_frame`) is not part of
the recipe: it resolves one of the two on its own but loses occluded robots (held-out
occluder recall 0.98 -> 0.88 with empty plates crossed by a cable or a hand as decoys, 0.93 without).
The phases draw disjoint training seeds (bucket seeds 2 and 3, stress seeds 0-153 and 1000-1047,
camera scenes 0-659 and 10 000-10 159)."""


@torch_settings(threads=1, flush_denormal=None)  # one thread while it trains, the caller's setting after
def fit_widened_detector(recipe: WidenedRecipe | Sequence[WidenedRecipe] = WIDENED_PHASES,
                         out: str | Path | None = None, progress=None,
                         base_weights: str | Path = SHIPPED_V1_WEIGHTS, samples: list[Sample] | None = None,
                         resume: tuple[int, str | Path] | None = None, tune_decoding: DominanceTuning | None = None):
    """Train the widened recipe (one :class:`WidenedRecipe` or phases of them, default
    :data:`WIDENED_PHASES`): the first phase from its ``base`` (``base_weights`` for "shipped"),
    each "previous" phase from the one before, on :func:`widened_dataset` (or ``samples``, for every
    phase); saved to ``out`` (never the file it starts from) with the phases and the steps run in its
    json and the loss log as ``<out>.log.csv``. ``resume`` = (k, weights): skip phases before ``k``
    and start phase ``k`` from ``weights`` (a saved result of phases 0..k-1). ``tune_decoding``: tune
    the decoding's rules on the trained weights with these tuning renders (:func:`fit_decoding`: the
    dominance ratio, then the ``rig_match`` ratio), both saved
    in the json, as the kit's default weights were made (:data:`DEFAULT_DECODING`); None: the strict
    rule. Returns (Detector, log rows; steps and seconds counted on across phases, ``phase`` 1, 2, ...)."""
    phases = (recipe,) if isinstance(recipe, WidenedRecipe) else tuple(recipe)
    if out is not None and Path(out).resolve() in {Path(base_weights).resolve()} | (
            {Path(resume[1]).resolve()} if resume else set()):
        raise ValueError(f"{out}: the widened recipe does not overwrite the weights it starts from")
    first = 0 if resume is None else int(resume[0])
    model: CenterNet | None = None if resume is None else load_detector(resume[1]).model
    log: list[dict] = []
    t0 = time.perf_counter()
    for k, r in enumerate(phases):
        if k < first:
            continue
        if model is None or r.base != "previous":
            if r.base == "shipped":
                model = load_detector(base_weights).model
            elif r.base == "retrain":
                model = fit_shipped_detector(time_limit_s=r.time_limit_s)[0].model
            elif r.base == "scratch":
                torch.manual_seed(r.seed)
                model = CenterNet()
            else:
                raise ValueError("widened recipe: phase 1 cannot start from 'previous' (no phase before it)")
        data = widened_dataset(r) if samples is None else samples
        lg = train(model, data, steps=r.steps, batch=r.batch, lr=r.lr, seed=r.seed, time_limit_s=r.time_limit_s,
                   progress=progress)
        base = log[-1]["step"] if log else 0
        sec = log[-1]["seconds"] if log else 0.0
        log += [dict(row, step=row["step"] + base, seconds=row["seconds"] + sec, phase=k + 1) for row in lg]
    assert model is not None
    det = Detector(model, phases[-1].threshold)
    dom_summary: dict = {}
    if tune_decoding is not None:
        det, dom_summary = fit_decoding(det, tune_decoding)
    if out is not None:
        steps_run = [max(row["step"] for row in log if row["phase"] == i + 1) - (
            max([row["step"] for row in log if row["phase"] == i] or [0])) for i in range(first, len(phases))]
        save_detector(model, out, {"threshold": phases[-1].threshold, "recipe": "widened",
                                   "widened_phases": [asdict(p) for p in phases],
                                   "base_weights": _repo_relative(base_weights) if phases[0].base == "shipped" else phases[0].base,
                                   "resumed": None if resume is None else [first, _repo_relative(resume[1])],
                                   "steps_run": steps_run, "train_seconds": round(time.perf_counter() - t0, 1),
                                   **dom_summary})
        import pandas as pd
        pd.DataFrame(log).to_csv(Path(out).with_suffix(".log.csv"), index=False)
    return det, log


# ------------------------------------------------------------------------------ the dominance rule

@dataclass(frozen=True)
class DominanceTuning:
    """How the detector's ``dominance`` ratio (:data:`hsp_lib.vision.detector.DOMINANCE`) is chosen
    (:func:`tune_dominance`): on tuning renders that no recipe trains on and no measurement uses,
    every frame where a class has two or more separate peaks is a case; the ratio is ``margin``
    times the smallest second/best score ratio among the cases that must stay ambiguous (the best
    peak is not the object, the object is absent, or two robots are really in view), so that no
    such tuning case would have been resolved, with room to spare."""

    n_buckets: int = 1500
    """Bucket renders (``make_dataset(n_buckets, bucket_seed)``, the eval table's proportions)."""
    bucket_seed: int = 20
    """Seed of the bucket renders (not a training seed 0-3, not the eval seed 10 000)."""
    n_stress: int = 40
    """Frames per non-extreme stress family (:data:`WIDEN_FAMILIES` and ``clean``), through auto gain."""
    stress_offset: int = 5000
    """First stress seed (:func:`hsp_lib.vision.stress.training_seeds`; the recipe trains on 0-153 and 1000-1047)."""
    n_two_robots: int = 200
    """Frames with two robots in view (the case the strict rule exists for: it must stay ambiguous)."""
    two_robot_seed: int = 21
    """Seed of the two-robot frames (``default_rng([WIDEN_CAMERA_TAG, 2, seed])``)."""
    classes: tuple = ("robot",)
    """Classes the rule is tuned for. The target is left strict: a look-alike square can score close
    to the target (the perception cycle resolves two targets by the known target position instead)."""
    margin: float = 0.8
    """The ratio chosen is this fraction of the smallest must-stay-ambiguous ratio."""

    def __post_init__(self):
        from .detector import CLASSES
        for k in ("n_buckets", "n_stress", "n_two_robots"):
            if int(getattr(self, k)) < 0:
                raise ValueError(f"dominance tuning: {k} must be a non-negative integer, got {getattr(self, k)!r}")
        if not 0 < self.margin <= 1:
            raise ValueError(f"dominance tuning: margin must lie in (0, 1], got {self.margin!r}")
        bad = [c for c in self.classes if c not in CLASSES]
        if bad:
            raise ValueError(f"dominance tuning: unknown classes {bad}; choose from {CLASSES}")
        if self.stress_offset + self.n_stress > stress.HELD_OUT_START:
            raise ValueError(f"dominance tuning: stress seeds must stay below {stress.HELD_OUT_START}")


def two_robot_frame(rng: np.random.Generator) -> tuple[np.ndarray, scene.Truth]:
    """A frame of the "all" bucket with a second robot in view, at least one plate apart from the first."""
    robot, target, cond = scene.sample_scene(rng, "all", p_robot=1.0, p_target=float(rng.random() < 0.85))
    assert robot is not None
    d = scene.ROBOT_DIAMETER_CM
    for _ in range(100):
        x, y = rng.uniform(d, scene.VIEW_W_CM - d), rng.uniform(d, scene.VIEW_H_CM - d)
        far = np.hypot(x - robot.x, y - robot.y) > 1.6 * d
        if far and (target is None or np.hypot(x - target[0], y - target[1]) > d + scene.TARGET_SIDE_CM):
            break
    return scene.render(robot, target, cond, extra_robots=[scene.Pose(float(x), float(y), float(rng.uniform(0, 360)))])


def tuning_frames(t: DominanceTuning = DominanceTuning()):
    """The tuning renders of ``t`` one at a time, as (bucket, frame, truth): buckets
    (``make_dataset``'s draws), stress families (as the perception cycle shows them, after auto
    gain), two-robot frames (bucket ``"two_robots"``)."""
    rng = np.random.default_rng(t.bucket_seed)
    buckets = scene.BUCKETS
    for i in range(t.n_buckets):                    # make_dataset(n_buckets, bucket_seed, p_robot=0.85, p_target=0.85)
        bucket = "all" if rng.random() < 0.5 else buckets[i % len(buckets)]
        robot, target, cond = scene.sample_scene(rng, bucket, p_robot=0.85, p_target=0.85)
        frame, truth = scene.render(robot, target, cond)
        yield bucket, frame, truth
    for fam in ("clean",) + WIDEN_FAMILIES:
        for sd in stress.training_seeds(t.n_stress, t.stress_offset):
            f = stress.render_family(fam, sd)
            yield f"stress:{fam}", auto_gain(f.frame)[0], f.truth
    for i in range(t.n_two_robots):
        frame, truth = two_robot_frame(np.random.default_rng([WIDEN_CAMERA_TAG, 2, t.two_robot_seed, i]))
        yield "two_robots", frame, truth


def tuning_samples(t: DominanceTuning = DominanceTuning()) -> list[Sample]:
    """:func:`tuning_frames` as detector samples (the shrunk images and their objects)."""
    return [Sample(preprocess(frame), truth_objects(truth), bucket, truth.robot_heading, truth.px_per_cm)
            for bucket, frame, truth in tuning_frames(t)]


def rig_match_cases(detector: Detector, t: DominanceTuning = DominanceTuning(), frames=None):
    """Every tuning frame (:func:`tuning_frames`) whose robot ``detector``'s decoding (its dominance
    rule, no rig match) leaves ambiguous, with what :func:`hsp_lib.vision.detector.resolve_by_rig`
    (no ratio limit) makes of it: one row with the bucket, the number of peaks, the second/best
    score ``ratio``, ``resolved``, ``right`` (the robot kept is the true one, IoU >= 0.5) and
    ``wrong`` (resolved to a peak that is not the robot, or resolved at all with two robots in view).
    ``frames``: (index, bucket, frame, truth) of the tuning frames to look at instead of all of them
    (:func:`fit_decoding` passes those with two or more robot peaks, the only ones that can be ambiguous)."""
    import pandas as pd

    from .detector import resolve_by_rig
    from .detector_eval import iou
    plain = Detector(detector.model, detector.threshold, detector.dominance)
    rows = []
    items = ((k, *f) for k, f in enumerate(tuning_frames(t))) if frames is None else frames
    for k, bucket, frame, truth in items:
        d = plain.detect(frame, check=False)
        alts = d.alternatives.get("robot") or []
        if d.robot is not None or len(alts) < 2:
            continue
        ratio = alts[1].score / alts[0].score
        ok = resolve_by_rig(frame, d)
        right = ok and d.robot is not None and bucket != "two_robots" and truth.robot_box is not None and \
            iou(d.robot.box, truth.robot_box) >= 0.5
        rows.append({"frame": k, "bucket": bucket, "peaks": len(alts), "ratio": ratio, "resolved": ok,
                     "right": bool(right), "wrong": bool(ok and not right)})
    return pd.DataFrame(rows, columns=["frame", "bucket", "peaks", "ratio", "resolved", "right", "wrong"])


def fit_rig_match(detector: Detector, t: DominanceTuning = DominanceTuning(), frames=None) -> tuple[Detector, dict]:
    """``detector`` with its ``rig_match`` ratio (:data:`hsp_lib.vision.detector.RIG_MATCH`) tuned on
    :func:`rig_match_cases`: ``t.margin`` x the smallest ratio among the cases the rig check would
    resolve wrongly (rounded down to 0.01; 1.0 when there is none), so that no tuning case is resolved
    wrongly; off when that is not above the dominance ratio (it would add nothing). Returns
    (detector, {"rig_match": {...} or None, "rig_match_cases": counts})."""
    c = rig_match_cases(detector, t, frames)
    bad = c[c.wrong]
    ratio = float(np.floor(t.margin * float(bad.ratio.min()) * 100 + 1e-9) / 100) if len(bad) else 1.0
    on = ratio > detector.dominance.get("robot", 0.0)
    use = c.resolved & (c.ratio < ratio) if on else c.resolved & False
    summary = {"ambiguous": int(len(c)), "would_resolve": int(c.resolved.sum()),
               "would_resolve_wrong": int(c.wrong.sum()), "min_wrong_ratio": float(bad.ratio.min()) if len(bad) else None,
               "resolved": int(use.sum()), "right": int((use & c.right).sum()), "wrong": int((use & c.wrong).sum()),
               "two_robot_frames": int((c.bucket == "two_robots").sum()),
               "two_robot_frames_resolved": int((use & (c.bucket == "two_robots")).sum())}
    rig = {"robot": ratio} if on else None
    return Detector(detector.model, detector.threshold, detector.dominance, rig_match=rig), {
        "rig_match": rig, "rig_match_cases": summary}


def peak_cases(detector: Detector, samples: Sequence[Sample], batch: int = 32):
    """Every (sample, class) with two or more separate peaks under the strict rule: one row with the
    bucket, class, best and second score, their ratio, whether the best peak is the object (IoU >= 0.5)
    and ``must_stay_ambiguous`` (the best is not the object, or two robots are in view)."""
    import pandas as pd

    from .detector_eval import iou
    strict = Detector(detector.model, detector.threshold)
    rows = []
    for start in range(0, len(samples), batch):
        chunk = list(samples[start:start + batch])
        for k, (s, d) in enumerate(zip(chunk, strict.detect_small(np.stack([x.image for x in chunk])))):
            for ci, name in enumerate(("robot", "target")):
                alts = d.alternatives.get(name)
                if not alts:
                    continue
                gt = [o for o in s.objects if o[0] == ci]
                best_true = bool(gt) and iou(alts[0].box, gt[0][3:]) >= 0.5
                two = s.bucket == "two_robots" and name == "robot"
                rows.append({"sample": start + k, "bucket": s.bucket, "cls": name, "present": bool(gt),
                             "best": alts[0].score, "second": alts[1].score, "ratio": alts[1].score / alts[0].score,
                             "best_true": best_true, "must_stay_ambiguous": two or not best_true})
    return pd.DataFrame(rows, columns=["sample", "bucket", "cls", "present", "best", "second", "ratio", "best_true",
                                       "must_stay_ambiguous"])


def tune_dominance(cases, t: DominanceTuning = DominanceTuning()) -> dict[str, float]:
    """The ``dominance`` ratios ({class: ratio}) from :func:`peak_cases` rows: per class of
    ``t.classes``, ``t.margin`` x the smallest ratio among its must-stay-ambiguous cases, rounded
    down to 0.01; a class without such a case (no evidence where the rule would fail) stays strict."""
    out = {}
    for name in t.classes:
        must = cases[(cases.cls == name) & cases.must_stay_ambiguous]
        if len(must):
            out[name] = float(np.floor(t.margin * float(must.ratio.min()) * 100 + 1e-9) / 100)
    return out


def fit_dominance(detector: Detector, t: DominanceTuning = DominanceTuning(), samples: Sequence[Sample] | None = None,
                  ) -> tuple[Detector, dict]:
    """``detector`` with its ``dominance`` ratios tuned on :func:`tuning_samples` (or ``samples``);
    returns (the detector with the rule, a summary: the ratios, the tuning, counts of the cases,
    how many the rule resolves and how many it resolves wrongly: zero by construction)."""
    cases = peak_cases(detector, tuning_samples(t) if samples is None else samples)
    dom = tune_dominance(cases, t)
    resolved = cases[np.array([dom.get(c) is not None and r < dom[c] for c, r in zip(cases.cls, cases.ratio)], dtype=bool)]
    summary = {"dominance": dom, "dominance_tuning": asdict(t),
               "dominance_cases": {c: {"cases": int((cases.cls == c).sum()),
                                       "must_stay_ambiguous": int(((cases.cls == c) & cases.must_stay_ambiguous).sum()),
                                       "min_must_ratio": (float(cases[(cases.cls == c) & cases.must_stay_ambiguous].ratio.min())
                                                          if ((cases.cls == c) & cases.must_stay_ambiguous).any() else None),
                                       "resolved": int((resolved.cls == c).sum()),
                                       "resolved_wrong": int(((resolved.cls == c) & resolved.must_stay_ambiguous).sum())}
                                   for c in ("robot", "target")}}
    return Detector(detector.model, detector.threshold, dom), summary


def fit_decoding(detector: Detector, t: DominanceTuning = DominanceTuning()) -> tuple[Detector, dict]:
    """Both decoding rules of ``detector`` tuned on one pass over :func:`tuning_frames`: the
    ``dominance`` ratio (:func:`fit_dominance`), then the ``rig_match`` ratio (:func:`fit_rig_match`,
    on the frames where the strict decoding finds two or more robot peaks, the only ones it can
    touch). Returns (the detector with both rules, their summary for the weights' json)."""
    strict = Detector(detector.model, detector.threshold)
    samples, multi = [], []
    for k, (bucket, frame, truth) in enumerate(tuning_frames(t)):
        s = Sample(preprocess(frame), truth_objects(truth), bucket, truth.robot_heading, truth.px_per_cm)
        samples.append(s)
        if len(strict.detect_small(s.image)[0].alternatives.get("robot") or []) >= 2:
            multi.append((k, bucket, frame, truth))
    det, summary = fit_dominance(strict, t, samples)
    det, rig = fit_rig_match(det, t, multi)
    summary.update(rig)
    return det, summary


def save_with_decoding(weights: str | Path, out: str | Path, t: DominanceTuning = DominanceTuning(),
                       samples: Sequence[Sample] | None = None) -> tuple[Detector, dict]:
    """Tune the decoding rules of the weights at ``weights`` on the tuning renders of ``t``: the
    ``dominance`` ratio (:func:`fit_dominance`, on ``samples`` if given) and ``rig_match``
    (:func:`fit_rig_match`); save them with it to ``out`` (the same state_dict; the json gains the
    rules and their tuning counts and keeps every other field). Never overwrites ``weights``."""
    import json
    import shutil
    src, dst = Path(weights), Path(out)
    if dst.resolve() == src.resolve():
        raise ValueError(f"{out}: save_with_decoding does not overwrite the weights it starts from")
    if samples is None:
        det, summary = fit_decoding(load_detector(src, dominance={}, rig_match={}), t)
    else:
        det, summary = fit_dominance(load_detector(src, dominance={}, rig_match={}), t, samples)
        det, rig = fit_rig_match(det, t)
        summary.update(rig)
    cfg = json.loads(src.with_suffix(".json").read_text())
    cfg.update(summary, decoding_of=_repo_relative(src))
    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, dst)
    dst.with_suffix(".json").write_text(json.dumps(cfg, indent=2, sort_keys=True) + "\n")
    if src.with_suffix(".log.csv").exists():
        shutil.copyfile(src.with_suffix(".log.csv"), dst.with_suffix(".log.csv"))
    return det, summary


DEFAULT_DECODING = DominanceTuning()
"""The tuning of the default weights' decoding rules (``fit_widened_detector(tune_decoding=...)``,
notebook 04's widened recipe)."""
