"""Stress-condition families: conditions a real room has and the kit's randomisation lacks.

Each family is a named, seeded generator of (frame, truth) pairs built on the renderer
(:func:`hsp_lib.vision.scene.render` and its ``floor`` / ``overlay`` / ``exposure`` hooks):

========================  ==================================================================
``clean``                 none of them: the reference row (the kit's clean renders)
``shadow``                a soft shadow (blurred polygon, 35-70 % light) across the plate
``highlight``             specular highlights (blurred bright ellipses) on the plate
``occluder``              a cable or a hand across the robot
``out_of_frame``          30-50 % of the plate's area past the image border
``out_of_frame_extreme``  50-80 % of the plate past the border (extreme: refusing is right)
``rim_parts``             wheels, a battery and wires at the plate's rim
``dark``                  gain 0.2-0.3 with sensor noise (a dim room)
``dark_extreme``          gain 0.08-0.2 (extreme: refusing is right)
``bright``                gain 1.25-1.6 with bloom around the over-exposed parts
``wood``                  a wooden plank floor (brown, grain, gaps)
``lookalike``             1-3 green squares of the target's size (some with its white centre)
``combined``              two or three of the non-extreme families at once
========================  ==================================================================

Every family starts from the "clean" draw of :func:`hsp_lib.vision.scene.sample_scene` (so a family
shows its own condition alone) and is deterministic from its seed: :func:`sample_family` (name,
seed) renders the same frame byte for byte, so the families can also serve as training families.
Seeds are drawn through ``default_rng([STRESS_TAG, family index, seed])``, a stream no existing
training recipe uses (the shipped detector trains on ``default_rng(0)`` and ``default_rng(1)``);
seeds from :data:`HELD_OUT_START` up are reserved for measurement (:func:`held_out_seeds`), and
:func:`stress_rows` refuses any other seed, so a table is never measured on frames a future training
run on :func:`training_seeds` could have seen.
"""
from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
import pandas as pd

from . import scene
from .gridplot import correction, plot_grid
from .heading import angle_error, robust_heading
from .rig import RIG

FAMILIES = ("clean", "shadow", "highlight", "occluder", "out_of_frame", "out_of_frame_extreme", "rim_parts", "dark",
            "dark_extreme", "bright", "wood", "lookalike", "combined")
EXTREME = ("out_of_frame_extreme", "dark_extreme")
"""Families where a refusal is the right answer (the recall goal does not apply)."""
COMBINABLE = ("shadow", "highlight", "occluder", "rim_parts", "dark", "bright", "wood", "lookalike")
"""Families ``combined`` draws from (out of frame is left out: it moves the robot)."""
STRESS_TAG = 14_014
"""First word of every family's seed sequence, so no other recipe's stream coincides."""
HELD_OUT_START = 1_000_000
"""Seeds at or above this are for measurement only; training uses :func:`training_seeds`."""


def held_out_seeds(n: int, offset: int = 0) -> range:
    """The ``n`` measurement seeds (from :data:`HELD_OUT_START` + ``offset``)."""
    return range(HELD_OUT_START + offset, HELD_OUT_START + offset + n)


def training_seeds(n: int, offset: int = 0) -> range:
    """``n`` seeds a training recipe may use (below :data:`HELD_OUT_START`)."""
    if offset + n > HELD_OUT_START:
        raise ValueError(f"training seeds must stay below {HELD_OUT_START} (the held-out seeds); got {offset}+{n}")
    return range(offset, offset + n)


@dataclass
class StressScene:
    """One family draw before rendering: the scene and the hooks that add the family's condition."""

    robot: scene.Pose
    """The robot's true pose (cm, degrees)."""
    target: tuple
    """The target's true position (cm)."""
    cond: scene.Conditions
    """The renderer's ordinary conditions (gain, noise, ...)."""
    overlays: list = field(default_factory=list)
    """Callables ``f(img, truth)`` drawing on the float32 scene before the camera (in order)."""
    exposure: Callable | None = None
    """Callable on the float32 image after illumination (bloom), or None."""
    floor: Callable | None = None
    """Callable ``f(cond)`` giving the floor, or None (the palette floor)."""
    info: dict = field(default_factory=dict)
    """What was drawn (family names, fractions, counts), for tables and figures."""


@dataclass
class StressFrame:
    """A rendered family frame with its truth."""

    frame: np.ndarray
    """800x600 BGR uint8."""
    truth: scene.Truth
    """The renderer's ground truth (robot centre unclipped, boxes clipped to the image)."""
    family: str
    """The family's name."""
    seed: int
    """The seed it was drawn from."""
    info: dict
    """What the family drew (:attr:`StressScene.info`)."""


R_PX = RIG.robot_diameter_cm / 2 * RIG.px_per_cm


def _centre(truth: scene.Truth) -> np.ndarray:
    assert truth.robot_center is not None
    return np.asarray(truth.robot_center, float)


def _blurred_mask(draw: Callable[[np.ndarray], object], sigma: float) -> np.ndarray:
    m = np.zeros((scene.IMAGE_H, scene.IMAGE_W), np.float32)
    draw(m)
    return np.asarray(cv2.GaussianBlur(m, (0, 0), sigma), np.float32) if sigma > 0 else m


# ----------------------------------------------------------------------------------------- the families

def _shadow(s: StressScene, rng: np.random.Generator) -> None:
    """A soft shadow: a polygon (an arm, a chair leg's shade) covering part of the plate, blurred."""
    depth, sigma = float(rng.uniform(0.35, 0.7)), float(rng.uniform(4, 20))
    ang, off = float(rng.uniform(0, 2 * np.pi)), float(rng.uniform(-0.6, 0.6))
    width = float(rng.uniform(1.0, 4.0))
    s.info.update(shadow_light=depth, shadow_sigma=sigma)

    def draw(img, truth):
        c = _centre(truth)
        n = np.array([np.cos(ang), np.sin(ang)])
        t = np.array([-n[1], n[0]])
        a = c + n * off * R_PX
        pts = np.array([a - t * 900, a + t * 900, a + t * 900 + n * width * R_PX * 3, a - t * 900 + n * width * R_PX * 3])
        m = _blurred_mask(lambda m: cv2.fillPoly(m, [pts.astype(np.int32)], 1.0), sigma)
        img *= (1.0 - (1.0 - depth) * m)[..., None]
    s.overlays.append(draw)


def _highlight(s: StressScene, rng: np.random.Generator) -> None:
    """Specular highlights: 1-2 bright blurred ellipses on the plate (may cross the triangle)."""
    spots = [(rng.uniform(0, 2 * np.pi), rng.uniform(0, 0.8), rng.uniform(0.15, 0.5), rng.uniform(0.4, 1.0),
              rng.uniform(0, 180), rng.uniform(80, 260), rng.uniform(2, 8)) for _ in range(int(rng.integers(1, 3)))]
    s.info.update(highlights=len(spots))

    def draw(img, truth):
        c = _centre(truth)
        for a, r, size, asp, rot, amp, sigma in spots:
            p = c + r * R_PX * np.array([np.cos(a), np.sin(a)])
            axes = (max(1, int(size * R_PX)), max(1, int(size * R_PX * asp)))
            def ellipse(m: np.ndarray, p=p, axes=axes, rot=rot) -> object:
                return cv2.ellipse(m, (int(p[0]), int(p[1])), axes, rot, 0, 360, 1.0, -1, cv2.LINE_AA)
            m = _blurred_mask(ellipse, sigma)
            img += (amp * m)[..., None]
    s.overlays.append(draw)


SKIN_BGR = np.array([120.0, 150.0, 210.0])


def _occluder(s: StressScene, rng: np.random.Generator) -> None:
    """A cable (a dark or coloured line 3-10 px wide) or a hand (palm and fingers) across the robot."""
    kind = "cable" if rng.random() < 0.5 else "hand"
    ang, off = float(rng.uniform(0, np.pi)), float(rng.uniform(-0.6, 0.6))
    col = (np.array([30.0, 30.0, 30.0]) + rng.uniform(0, 40, 3)) if rng.random() < 0.6 else rng.uniform(0, 255, 3)
    width = int(rng.integers(3, 11))
    skin = np.clip(SKIN_BGR + rng.uniform(-40, 40, 3), 0, 255)
    reach = float(rng.uniform(0.3, 1.0))                   # how far the hand reaches over the plate, in R
    s.info.update(occluder=kind)

    def draw(img, truth):
        c = _centre(truth)
        d = np.array([np.cos(ang), np.sin(ang)])
        n = np.array([-d[1], d[0]])
        if kind == "cable":
            a, b = c + n * off * R_PX - d * 900, c + n * off * R_PX + d * 900
            cv2.line(img, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])), tuple(float(v) for v in col), width,
                     cv2.LINE_AA)
            return
        # the hand comes in along -d: palm beyond the rim, fingers reaching ``reach`` R over the plate
        palm = c - d * (1.0 + 0.9 - reach) * R_PX * 1.0 - d * 0.6 * R_PX
        cv2.ellipse(img, (int(palm[0]), int(palm[1])), (int(1.1 * R_PX), int(0.9 * R_PX)),
                    float(np.degrees(ang)), 0, 360, tuple(float(v) for v in skin), -1, cv2.LINE_AA)
        for k in range(4):
            base = palm + n * (k - 1.5) * 0.4 * R_PX + d * 0.8 * R_PX
            tip = base + d * (0.6 + reach) * R_PX
            cv2.line(img, (int(base[0]), int(base[1])), (int(tip[0]), int(tip[1])), tuple(float(v) for v in skin),
                     max(3, int(0.32 * R_PX)), cv2.LINE_AA)
    s.overlays.append(draw)


def _segment_fraction(d: float) -> float:
    """Area fraction of a unit disc beyond a line at signed distance ``d`` (in R) from its centre."""
    d = float(np.clip(d, -1.0, 1.0))
    return float((np.arccos(d) - d * np.sqrt(1 - d * d)) / np.pi)


def _distance_for_fraction(f: float) -> float:
    lo, hi = -1.0, 1.0                                      # fraction decreases with d
    for _ in range(50):
        mid = (lo + hi) / 2
        if _segment_fraction(mid) > f:
            lo = mid
        else:
            hi = mid
    return (lo + hi) / 2


def _out_of_frame(lo: float, hi: float):
    def apply(s: StressScene, rng: np.random.Generator) -> None:
        """The plate partly past one image border (``lo``-``hi`` of its area out of view)."""
        f = float(rng.uniform(lo, hi))
        side = int(rng.integers(4))                         # 0 left, 1 right, 2 top, 3 bottom
        d = _distance_for_fraction(f) * RIG.robot_radius_cm  # centre this far inside the border (negative: outside)
        w, h = RIG.view_w_cm, RIG.view_h_cm
        r = RIG.robot_radius_cm
        along = float(rng.uniform(2 * r, (w if side >= 2 else h) - 2 * r))
        x, y = {0: (d, along), 1: (w - d, along), 2: (along, d), 3: (along, h - d)}[side]
        s.robot = scene.Pose(float(x), float(y), s.robot.heading)
        tx, ty = s.target
        for _ in range(100):                                # keep the target clear of the robot
            if np.hypot(tx - x, ty - y) > 30:
                break
            tx, ty = float(rng.uniform(20, w - 20)), float(rng.uniform(20, h - 20))
        s.target = (tx, ty)
        s.info.update(out_fraction=f, border=("left", "right", "top", "bottom")[side])
    return apply


def _rim_parts(s: StressScene, rng: np.random.Generator) -> None:
    """Omni-wheels (3-4 dark blocks straddling the rim), a battery pack over the rim, loose wires."""
    n_w = int(rng.integers(3, 5))
    w0 = float(rng.uniform(0, 360))
    wheel_col = rng.uniform(20, 70)
    batt = (float(rng.uniform(0, 2 * np.pi)), float(rng.uniform(0.65, 0.95)), float(rng.uniform(0.5, 0.9)),
            float(rng.uniform(0.3, 0.5)), np.clip(np.array([40.0, 40, 40]) + rng.uniform(-20, 60, 3), 0, 255))
    wires = [(rng.uniform(0, 2 * np.pi), rng.uniform(0.2, 0.9), rng.uniform(0.75, 1.2),
              (np.array([40, 40, 200.0]), np.array([30, 30, 30.0]), np.array([40, 200, 230.0]),
               np.array([200, 80, 40.0]))[int(rng.integers(4))], int(rng.integers(1, 4))) for _ in range(int(rng.integers(1, 4)))]
    s.info.update(wheels=n_w, wires=len(wires))

    def draw(img, truth):
        c = _centre(truth)
        hd = np.deg2rad(truth.robot_heading or 0.0)
        for k in range(n_w):
            a = hd + np.deg2rad(w0 + 360.0 * k / n_w)
            p = c + np.array([np.cos(a), np.sin(a)]) * R_PX * 0.98
            rect = ((float(p[0]), float(p[1])), (0.55 * R_PX, 0.22 * R_PX), float(np.degrees(a)) + 90)
            cv2.fillPoly(img, [cv2.boxPoints(rect).astype(np.int32)], (wheel_col,) * 3, cv2.LINE_AA)
        a, r, ln, wd, col = batt
        p = c + np.array([np.cos(a), np.sin(a)]) * R_PX * (0.6 + r * 0.5)
        rect = ((float(p[0]), float(p[1])), (ln * R_PX, wd * R_PX), float(np.degrees(a)) + 90)
        cv2.fillPoly(img, [cv2.boxPoints(rect).astype(np.int32)], tuple(float(v) for v in col), cv2.LINE_AA)
        for a0, span, rr, col, th in wires:
            ts = np.linspace(a0, a0 + span, 12)
            pts = c + np.column_stack([np.cos(ts), np.sin(ts)]) * R_PX * rr
            cv2.polylines(img, [pts.astype(np.int32)], False, tuple(float(v) for v in col), int(th), cv2.LINE_AA)
    s.overlays.append(draw)


def _dark(lo: float, hi: float):
    def apply(s: StressScene, rng: np.random.Generator) -> None:
        """A dim room: gain ``lo``-``hi`` and the sensor noise that comes with it."""
        s.cond.gain = float(rng.uniform(lo, hi))
        s.cond.noise_sigma = max(s.cond.noise_sigma, float(rng.uniform(1.5, 4.0)))
        s.info.update(gain=s.cond.gain)
    return apply


def _bright(s: StressScene, rng: np.random.Generator) -> None:
    """Over-exposure: gain 1.25-1.6 (the white plate clips, the floor does not), and bloom (the clipped
    light bleeding into its neighbourhood)."""
    s.cond.gain = float(rng.uniform(1.25, 1.6))
    sigma, k = float(rng.uniform(3, 9)), float(rng.uniform(0.4, 1.0))
    s.info.update(gain=s.cond.gain, bloom_sigma=sigma)

    def bloom(img):
        excess = np.maximum(img - 255.0, 0).mean(axis=2)
        glow = cv2.GaussianBlur(excess, (0, 0), sigma) * k
        return img + glow[..., None]
    s.exposure = bloom


def _wood(s: StressScene, rng: np.random.Generator) -> None:
    """A plank floor: planks 8-20 cm wide, per-plank tone, grain stripes, dark gaps."""
    plank = float(rng.uniform(8, 20)) * RIG.px_per_cm
    vertical = bool(rng.random() < 0.5)
    base = np.array([50.0, 95.0, 150.0]) + rng.uniform(-25, 35, 3)
    tex_seed = int(rng.integers(1 << 30))
    s.info.update(plank_cm=plank / RIG.px_per_cm)

    def floor(c):
        r = np.random.default_rng(tex_seed)
        H, W = scene.IMAGE_H, scene.IMAGE_W
        ys, xs = np.mgrid[0:H, 0:W].astype(np.float32)
        across, along = (xs, ys) if vertical else (ys, xs)
        k = np.floor(across / plank).astype(int)
        n_planks = int(k.max()) + 1
        tone = r.uniform(0.75, 1.15, n_planks).astype(np.float32)[k]
        phase = r.uniform(0, 2 * np.pi, n_planks).astype(np.float32)[k]
        freq = r.uniform(0.15, 0.5, n_planks).astype(np.float32)[k]
        warp = cv2.resize(r.normal(0, 1, (H // 25 + 1, W // 25 + 1)).astype(np.float32), (W, H),
                          interpolation=cv2.INTER_CUBIC)
        grain = 1.0 + 0.10 * np.sin(across * freq + phase + 3.0 * warp) + 0.04 * r.normal(0, 1, (H, W)).astype(np.float32)
        img = base[None, None, :].astype(np.float32) * (tone * grain)[..., None]
        gaps = (across % plank) < 1.5
        img[gaps] *= 0.45
        ends = r.uniform(0, 600, n_planks)[k]
        img[(np.abs((along + ends) % 600 - 300) < 1.0)] *= 0.55
        return img
    s.floor = floor


def _lookalike(s: StressScene, rng: np.random.Generator) -> None:
    """1-3 green squares of about the target's size, half of them with its white centre."""
    items = [(rng.uniform(11, 17), np.clip(np.array(scene.Conditions.target_bgr) + rng.uniform(-35, 35, 3), 0, 255),
              bool(rng.random() < 0.5), rng.uniform(0, 90), rng.uniform(0, 1, 2)) for _ in range(int(rng.integers(1, 4)))]
    s.info.update(lookalikes=len(items))

    def draw(img, truth):
        placed = [np.asarray(p, float) for p in (truth.robot_center, truth.target_center) if p is not None]
        for side_cm, col, centre, rot, u in items:
            side = side_cm * RIG.px_per_cm
            for _t in range(50):                            # away from the robot, the target and each other
                p = np.array([60 + u[0] * (scene.IMAGE_W - 120), 60 + u[1] * (scene.IMAGE_H - 120)])
                if all(np.hypot(*(p - q)) > 2.2 * R_PX + side for q in placed):
                    break
                u = (u + np.array([0.618, 0.382])) % 1.0
            else:
                continue
            placed.append(p)
            rect = ((float(p[0]), float(p[1])), (side, side), float(rot))
            cv2.fillPoly(img, [cv2.boxPoints(rect).astype(np.int32)], tuple(float(v) for v in col), cv2.LINE_AA)
            if centre:
                cv2.circle(img, (int(p[0]), int(p[1])), int(side / 2 * 0.45), (245.0, 245.0, 245.0), -1, cv2.LINE_AA)
    s.overlays.append(draw)


_APPLY: dict[str, Callable[[StressScene, np.random.Generator], None]] = {
    "shadow": _shadow, "highlight": _highlight, "occluder": _occluder,
    "out_of_frame": _out_of_frame(0.30, 0.50), "out_of_frame_extreme": _out_of_frame(0.50, 0.80),
    "rim_parts": _rim_parts, "dark": _dark(0.2, 0.3), "dark_extreme": _dark(0.08, 0.2), "bright": _bright,
    "wood": _wood, "lookalike": _lookalike,
}


def check_family(name: str) -> str:
    if name not in FAMILIES:
        raise ValueError(f"unknown stress family {name!r}; choose one of {FAMILIES}")
    return name


def family_scene(name: str, seed: int) -> StressScene:
    """The scene (pose, target, conditions, hooks) family ``name`` draws from ``seed``."""
    check_family(name)
    rng = np.random.default_rng([STRESS_TAG, FAMILIES.index(name), int(seed)])
    robot, target, cond = scene.sample_scene(rng, "clean", p_robot=1.0, p_target=1.0)
    assert robot is not None and target is not None
    s = StressScene(robot, target, cond, info={"families": [name]})
    if name == "clean":
        pass
    elif name == "combined":
        picks = [str(f) for f in rng.choice(COMBINABLE, size=int(rng.integers(2, 4)), replace=False)]
        if "dark" in picks and "bright" in picks:
            picks.remove("bright")
        s.info["families"] = picks
        for f in picks:
            _APPLY[f](s, rng)
    else:
        _APPLY[name](s, rng)
    return s


def render_scene(s: StressScene, robot: scene.Pose | None = None, target: tuple | None = None,
                 camera: scene.CameraModel | None = None):
    """Render a family draw (frame, truth), optionally with another robot pose and target (the
    simulated camera's: the robot where it truly is, the family's condition around it) and through
    a tilted, distorted ``camera`` (:func:`hsp_lib.vision.scene.render`'s; None: the perfect camera)."""
    def overlay(img, truth):
        if truth.robot_center is None:
            return
        for f in s.overlays:
            f(img, truth)
    return scene.render(robot or s.robot, target if target is not None else s.target, s.cond, camera=camera,
                        floor=s.floor, overlay=overlay, exposure=s.exposure)


def render_family(name: str, seed: int) -> StressFrame:
    """Render family ``name``'s frame for ``seed`` (deterministic: the same seed, the same bytes)."""
    s = family_scene(name, seed)
    frame, truth = render_scene(s)
    return StressFrame(frame, truth, name, int(seed), s.info)


def sample_family(name: str, seed: int) -> tuple[np.ndarray, scene.Truth]:
    """(frame, truth) of family ``name`` for ``seed``: the training-family interface."""
    f = render_family(name, seed)
    return f.frame, f.truth


# ------------------------------------------------------------------------------------------- measuring

def _true_correction(truth: scene.Truth):
    """The grid and corrections the frame's truth gives (full-size robot box, even past the border)."""
    assert truth.robot_center is not None and truth.target_center is not None and truth.robot_heading is not None
    r = RIG.robot_radius_cm * truth.px_per_cm
    cx, cy = truth.robot_center
    g = plot_grid((cx - r, cy - r, cx + r, cy + r), truth.robot_center, truth.target_center)
    return g, correction(g, truth.robot_heading)


def stress_rows(detector, families: Sequence[str] = FAMILIES, seeds: Iterable[int] = held_out_seeds(100),
                method: str = "robust") -> pd.DataFrame:
    """Perceive every family frame of ``seeds`` (held-out seeds only) with ``detector``: one row per frame."""
    from .detector_eval import iou
    from .perception import perceive

    seeds = list(seeds)
    bad = [s for s in seeds if s < HELD_OUT_START]
    if bad:
        raise ValueError(f"stress tables use held-out seeds only (>= {HELD_OUT_START}); got {bad[:3]}")
    rows = []
    for fam in families:
        for sd in seeds:
            f = render_family(fam, sd)
            t = f.truth
            assert t.robot_heading is not None and t.target_center is not None and t.robot_box is not None
            assert t.robot_center is not None
            row: dict = {"family": fam, "seed": sd, "frame_refused": "", "robot_detected": False, "robot_tp": False,
                         "target_detected": False, "target_tp": False, "target_known_tp": False, "err_cm": np.nan,
                         "heading_returned": False, "heading_refused": False, "heading_err": np.nan,
                         "correction": False, "wrong_cell": False, "wrong_direction": False,
                         "wrong_cell_rig_scale": False, "reason": "",
                         "confidence": np.nan, "ms": np.nan, "heading_err_unchecked": np.nan,
                         "robot_tp_no_gain": False}
            t0 = time.perf_counter()
            try:
                p = perceive(f.frame, detector, method)
            except ValueError as e:                       # the frame check refused the frame
                row.update(frame_refused=str(e)[:60], reason=str(e)[:60])
                rows.append(row)
                continue
            row["ms"] = (time.perf_counter() - t0) * 1000
            plain = detector.detect(f.frame, check=False).robot if p.frame_used is not f.frame else p.detections.robot
            row["robot_tp_no_gain"] = plain is not None and iou(plain.box, t.robot_box) >= 0.5
            tk = perceive(f.frame, detector, method, known_target=t.target_center) if (
                p.detections.target is None and p.detections.candidates.get("target", 0) > 1) else p
            d = p.detections
            if d.robot is not None:
                row["robot_detected"] = True
                row["robot_tp"] = iou(d.robot.box, t.robot_box) >= 0.5
                if row["robot_tp"]:
                    row["err_cm"] = float(np.hypot(d.robot.center[0] - t.robot_center[0],
                                                   d.robot.center[1] - t.robot_center[1])) / RIG.px_per_cm
            for key, dd in (("target", d.target), ("target_known", tk.detections.target)):
                if dd is not None:
                    if key == "target":
                        row["target_detected"] = True
                    row[f"{key}_tp"] = iou(dd.box, t.target_box) >= 0.5
            if d.robot is not None and method == "robust":   # the same box without the shape checks
                u = robust_heading(p.frame_used if p.frame_used is not None else f.frame, d.robot.box, check=None)
                if u.heading is not None:
                    row["heading_err_unchecked"] = angle_error(u.heading, t.robot_heading)
            h = p.heading
            if h is not None:
                row["confidence"] = h.confidence if h.confidence is not None else np.nan
                if h.heading is not None:
                    row["heading_returned"] = True
                    row["heading_err"] = angle_error(h.heading, t.robot_heading)
                else:
                    row["heading_refused"] = True
            row["reason"] = "; ".join(p.notes)[:80]
            if p.correction is not None and p.grid is not None and d.robot is not None and d.target is not None:
                row["correction"] = True
                g, c = _true_correction(t)
                row["wrong_cell"] = tuple(p.grid.robot_offset) != tuple(g.robot_offset)
                row["wrong_direction"] = p.correction.turn.direction != c.turn.direction
                # the same answer with the grid's step from the rig's scale instead of the robot's box
                # (equation 2): how much of the wrong cells the box's size causes
                rc, tc = d.robot.center, d.target.center
                r = RIG.robot_radius_cm * RIG.px_per_cm
                g2 = plot_grid((rc[0] - r, rc[1] - r, rc[0] + r, rc[1] + r), rc, tc)
                row["wrong_cell_rig_scale"] = tuple(g2.robot_offset) != tuple(g.robot_offset)
            rows.append(row)
    return pd.DataFrame(rows)


def stress_table(rows: pd.DataFrame) -> pd.DataFrame:
    """Per family: robot recall and precision, target recall (plain, and resolved by the known
    target position), robot centre error (cm, the rig's single px/cm scale), heading error
    mean/p99/max and flips (> 90 degrees) among the returned headings, refusal rate (frames refused,
    headings refused), and wrong cell or direction among the corrections returned
    (``unchecked_*``: the robust heading without its shape checks on the same boxes;
    ``robot_recall_no_gain``: the detector on the frame as it came, without auto gain; ``wrong_cell_rig_scale``: the wrong cells had the grid's step come from the rig's px/cm instead
    of the robot's box, equation 2: how many of them the box's size causes)."""
    out = []
    for fam, d in rows.groupby("family", sort=False):
        n = len(d)
        e = d.heading_err[d.heading_returned]
        given = d[d.correction]
        n_det = int(d.robot_detected.sum())
        out.append({
            "family": fam, "extreme": fam in EXTREME, "n": n,
            "robot_recall": float(d.robot_tp.mean()),
            "robot_recall_no_gain": float(d.robot_tp_no_gain.mean()),
            "robot_precision": float(d.robot_tp.sum() / n_det) if n_det else float("nan"),
            "target_recall": float(d.target_tp.mean()),
            "target_recall_known": float((d.target_tp | d.target_known_tp).mean()),
            "centre_err_cm_mean": float(d.err_cm.mean()), "centre_err_cm_max": float(d.err_cm.max()),
            "returned": int(len(e)),
            "heading_mean_deg": float(e.mean()) if len(e) else float("nan"),
            "heading_p99_deg": float(np.percentile(e, 99)) if len(e) else float("nan"),
            "heading_max_deg": float(e.max()) if len(e) else float("nan"),
            "flips": int((e > 90).sum()),
            "unchecked_returned": int(d.heading_err_unchecked.notna().sum()),
            "unchecked_p99_deg": float(np.nanpercentile(d.heading_err_unchecked, 99)) if d.heading_err_unchecked.notna().any()
            else float("nan"),
            "unchecked_flips": int((d.heading_err_unchecked > 90).sum()),
            "refused_frames": int((d.frame_refused != "").sum()),
            "refused_headings": int(d.heading_refused.sum()),
            "corrections": int(len(given)),
            "wrong_cell_or_dir": float((given.wrong_cell | given.wrong_direction).mean()) if len(given) else float("nan"),
            "wrong_cell": int(given.wrong_cell.sum()), "wrong_dir": int(given.wrong_direction.sum()),
            "wrong_cell_rig_scale": int(given.wrong_cell_rig_scale.sum()),
            "ms_median": float(d.ms.median()),
        })
    return pd.DataFrame(out)


def goals(table: pd.DataFrame, recall: float = 0.98, p99_deg: float = 3.0) -> pd.DataFrame:
    """The stress goals per family, checked on a :func:`stress_table`: zero flips among the returned
    headings, p99 of the returned headings at most ``p99_deg``, robot and target (known position)
    recall at least ``recall`` except in the extreme families."""
    g = pd.DataFrame({"family": table.family,
                      "zero_flips": table.flips == 0,
                      "p99_ok": (table.heading_p99_deg <= p99_deg) | (table.returned == 0),
                      "recall_ok": table.extreme | ((table.robot_recall >= recall) & (table.target_recall_known >= recall))})
    g["all"] = g.zero_flips & g.p99_ok & g.recall_ok
    return g
