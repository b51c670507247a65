"""Finds the robot and the target in a top-view frame (Section 5.1, Figures 17-19) with a small CNN.

The paper fine-tuned EfficientDet-D0 (3.9 M parameters, 2.5 GFLOPs at 512 px, 820-920 ms per frame
on its laptop). No pretrained weights can be downloaded here, so this kit trains a much smaller
CenterNet-style network from scratch on rendered frames (:mod:`hsp_lib.vision.scene`): the 800x600 frame
is shrunk 4x to 200x150, a few strided convolutions give a 50x38 map, and three 1x1 heads give, per
cell, a heatmap per class (robot, target), the sub-cell offset of the object centre and the box as
distances from the centre (left, top, right, bottom; boxes of objects partly past the border are
clipped, their centres are not). Each class is one object: the highest peak above ``threshold`` is
the detection; no peak is "not found"; two separate peaks of the same class (two robots) is reported
as not found with the reason, never as a guess. The one exception is a weights file's ``dominance``
(:data:`DOMINANCE`): when every other peak of the class scores below ``dominance`` times the best
one, the best is the detection (a clear winner, not two comparable candidates; the other peaks stay
in ``alternatives`` and a note says so); weights without the field keep the strict rule. And a
weights file's ``rig_match`` (:data:`RIG_MATCH`): of several robot peaks still ambiguous, the best
is the robot if only it holds the rig's plate and triangle and the others are clearly weaker
(:func:`resolve_by_rig`; two real robots both match, or score alike, and stay ambiguous).

Pixel convention: OpenCV's, pixel i has its centre at coordinate i. Heatmap cell k has its centre
at full-frame coordinate 16 k + 7.5 (``_to_cell``/``_from_cell``).

Real photos: a folder with the images and one ``labels.json``::

    {"images": [{"file": "img_001.jpg", "split": "train",            # or "test"
                 "objects": [{"class": "robot",  "box": [x0, y0, x1, y1], "center": [cx, cy]},
                             {"class": "target", "box": [x0, y0, x1, y1]}]}]}

in the image's own pixels (``center`` optional: the box centre is used). :func:`load_folder` reads
it, resizing every image to 800x600 and its labels with it; :func:`save_folder` writes renders in
the same format, so the paper-style 117/32 split is a folder a user fills with their own photos.

Checkpoints: ``<name>.pt`` holds the ``state_dict``, ``<name>.json`` the config; :func:`load_detector`
reads them with ``weights_only=True`` and names the file when it is missing, corrupt or foreign.
"""
from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from ..kit.machine import torch_settings
from .frames import check_frame
from .heading import RIG_TRIANGLE_CHECK, robust_heading
from .rig import RIG

if TYPE_CHECKING:
    from .scene import Truth

CLASSES = ("robot", "target")
DOWN = 4                     # frame -> network input
STRIDE = 4                   # network input -> heatmap
CELL = DOWN * STRIDE         # 16 full-frame px per heatmap cell
IN_W, IN_H = RIG.image_w // DOWN, RIG.image_h // DOWN
BOX_UNIT = 32.0              # box distances are regressed in units of 32 full-frame px
DEFAULT_WEIGHTS = Path(__file__).resolve().parents[2] / "data" / "detector" / "detector.pt"
"""The kit's default weights: the widened recipe's (:data:`hsp_lib.vision.widened.WIDENED_PHASES`,
fine-tuned from :data:`SHIPPED_V1_WEIGHTS`) with the tuned ``dominance`` and ``rig_match`` decoding."""
SHIPPED_V1_WEIGHTS = DEFAULT_WEIGHTS.with_name("detector_shipped_v1.pt")
"""The first shipped weights (:func:`fit_shipped_detector`, :data:`PHASES`; strict decoding):
the widened recipe's starting point and ``bench/detector_widened.py``'s reference."""


@dataclass(frozen=True)
class DetectorConfig:
    """The detector's training and inference settings as data (one training phase; see :data:`PHASES`)."""

    width: int = 16
    """Channels of the first stage of :class:`CenterNet` (the later stages use 2x and 4x)."""
    threshold: float = 0.35
    """Heatmap score (0..1) a peak needs to count as a detection; below it the object is "not found"."""
    n_train: int = 4000
    """Frames rendered for training (seed ``seed``)."""
    steps: int = 2400
    """Optimiser steps (AdamW with a cosine schedule)."""
    seed: int = 0
    """Seeds the rendered data set, the initial weights and the batch order."""
    batch: int = 16
    """Frames per minibatch."""
    lr: float = 3e-3
    """Peak learning rate."""
    time_limit_s: float | None = 480.0
    """Wall seconds after which training stops early (the log says at which step); None: no limit."""
    p_all: float = 0.6
    """Probability a training frame draws every randomisation family at once (else one family in turn)."""
    p_robot: float = 0.9
    """Probability a training frame shows the robot (frames without it are negatives)."""
    p_target: float = 0.9
    """Probability a training frame shows the target."""

    def __post_init__(self):
        if not 0.0 < self.threshold < 1.0:
            raise ValueError(f"detector threshold must lie in (0, 1), got {self.threshold!r}")
        for k in ("width", "n_train", "steps", "batch"):
            if int(getattr(self, k)) < 1:
                raise ValueError(f"detector {k} must be a positive integer, got {getattr(self, k)!r}")
        for k in ("p_all", "p_robot", "p_target"):
            if not 0.0 <= getattr(self, k) <= 1.0:
                raise ValueError(f"detector {k} must be a probability in [0, 1], got {getattr(self, k)!r}")


DEFAULT_THRESHOLD = DetectorConfig.threshold

DOMINANCE = "dominance"
"""Field of a weights file's json: per class (``{"robot": 0.6}``), the largest ratio second-best /
best peak score at which the best peak is still taken as the detection (:func:`_decode`). A class
not named (or no field: the first shipped weights) keeps the strict rule: any second peak is ambiguous.
Chosen from tuning renders, never from measurement seeds (:func:`hsp_lib.vision.widened.tune_dominance`)."""

RIG_MATCH = "rig_match"
"""Field of a weights file's json: per class ``{"robot": ratio}`` (or absent / null: off). When the
decoding leaves the robot ambiguous, :meth:`Detector.detect` keeps the best robot peak if it is the
only one whose box holds the rig's plate with the rig's triangle on it and every other peak scores
below ``ratio`` x its score (:func:`resolve_by_rig`): a second peak nearly as strong as the best is a
second robot whatever the shape check says of it (a real robot's triangle can be refused: partly
hidden, at the border), so it stays ambiguous. It needs the full frame, so
:meth:`Detector.detect_small` (the network and the decoding alone) does not apply it. Chosen from
tuning renders (:func:`hsp_lib.vision.widened.fit_rig_match`)."""


def _to_cell(v):
    return (np.asarray(v, float) - (CELL - 1) / 2) / CELL


def _from_cell(c):
    return np.asarray(c, float) * CELL + (CELL - 1) / 2


def _conv(cin, cout, stride=1, dil=1):
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, padding=dil, dilation=dil, bias=False),
                         nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class CenterNet(nn.Module):
    """Heatmap (2), offset (2) and box (4) heads at 1/4 of a 200x150 input."""

    def __init__(self, width: int = 16):
        super().__init__()
        w = width
        self.config = {"arch": "CenterNet", "width": w, "classes": list(CLASSES), "down": DOWN, "stride": STRIDE}
        self.s1 = nn.Sequential(_conv(3, w, 2), _conv(w, w))                        # 1/2
        self.s2 = nn.Sequential(_conv(w, 2 * w, 2), _conv(2 * w, 2 * w))            # 1/4
        self.s3 = nn.Sequential(_conv(2 * w, 4 * w, 2), _conv(4 * w, 4 * w), _conv(4 * w, 4 * w, dil=2))  # 1/8
        self.fuse = _conv(6 * w, 2 * w)
        self.heat = nn.Conv2d(2 * w, len(CLASSES), 1)
        self.off = nn.Conv2d(2 * w, 2, 1)
        self.box = nn.Conv2d(2 * w, 4, 1)
        nn.init.constant_(self.heat.bias, -4.0)  # type: ignore[arg-type]  # Conv2d has a bias here

    def forward(self, x):
        a = self.s2(self.s1(x))
        b = self.s3(a)
        b = F.interpolate(b, size=a.shape[-2:], mode="bilinear", align_corners=False)
        f = self.fuse(torch.cat([a, b], 1))
        return self.heat(f), self.off(f), self.box(f)


def preprocess(frame: np.ndarray) -> np.ndarray:
    """800x600 BGR uint8 frame -> 150x200x3 uint8 network input (area-averaged)."""
    return cv2.resize(frame, (IN_W, IN_H), interpolation=cv2.INTER_AREA)


def _tensor(small: np.ndarray) -> torch.Tensor:
    t = torch.from_numpy(np.ascontiguousarray(small)).float().div_(255.0).sub_(0.5)
    return t.permute(2, 0, 1) if t.ndim == 3 else t.permute(0, 3, 1, 2)


# ----------------------------------------------------------------------------------------------- data

@dataclass
class Sample:
    """One frame for training/evaluation: the shrunk image and its objects in full-frame px."""
    image: np.ndarray                       # 150x200x3 uint8 (preprocess of the 800x600 frame)
    objects: list                           # [(class index, cx, cy, x0, y0, x1, y1)]
    bucket: str = "real"
    heading: float | None = None
    px_per_cm: float | None = None          # None: measure it from the robot's box (side / 16 cm)


def truth_objects(truth: Truth) -> list:
    objs = []
    if truth.robot_center is not None and truth.robot_box is not None:
        objs.append((0, *truth.robot_center, *truth.robot_box))
    if truth.target_center is not None and truth.target_box is not None:
        objs.append((1, *truth.target_center, *truth.target_box))
    return objs


def make_dataset(n: int, seed: int, buckets=None, p_all: float = 0.5, p_robot: float = 0.9,
                 p_target: float = 0.9, keep_frames: bool = False):
    """``n`` rendered samples; each frame's bucket is "all" with probability ``p_all``, else one of
    ``buckets`` (default: every bucket of :mod:`hsp_lib.vision.scene`) in turn. Returns the samples (and
    the full frames with their truths if ``keep_frames``)."""
    from . import scene  # the renderer: training data only, never the inference path
    buckets = scene.BUCKETS if buckets is None else buckets
    rng = np.random.default_rng(seed)
    samples, frames = [], []
    for i in range(n):
        bucket = "all" if rng.random() < p_all else buckets[i % len(buckets)]
        robot, target, cond = scene.sample_scene(rng, bucket, p_robot=p_robot, p_target=p_target)
        frame, truth = scene.render(robot, target, cond)
        samples.append(Sample(preprocess(frame), truth_objects(truth), bucket, truth.robot_heading, truth.px_per_cm))
        if keep_frames:
            frames.append((frame, truth))
    return (samples, frames) if keep_frames else samples


def save_folder(folder, frames, split: str = "train") -> Path:
    """Write frames [(frame, Truth)] as PNGs plus ``labels.json`` in the real-photo format."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    entries = []
    for i, (frame, truth) in enumerate(frames):
        name = f"img_{i:04d}.png"
        cv2.imwrite(str(folder / name), frame)
        objs = [{"class": CLASSES[o[0]], "box": [round(v, 2) for v in o[3:]], "center": [round(o[1], 2), round(o[2], 2)]}
                for o in truth_objects(truth)]
        entries.append({"file": name, "split": split, "objects": objs})
    (folder / "labels.json").write_text(json.dumps({"images": entries}, indent=1))
    return folder / "labels.json"


def load_folder(folder, split: str | None = None) -> list[Sample]:
    """Read a labelled folder (format in the module docstring); images are resized to 800x600."""
    folder = Path(folder)
    lf = folder / "labels.json"
    try:
        entries = json.loads(lf.read_text())["images"]
    except FileNotFoundError:
        raise ValueError(f"{lf}: no labels file (a folder of images needs labels.json, see hsp_lib.vision.detector)") from None
    except (json.JSONDecodeError, KeyError, TypeError) as e:
        raise ValueError(f"{lf}: not a labels file ({e})") from None
    out = []
    for entry in entries:
        if split is not None and entry.get("split", "train") != split:
            continue
        img = cv2.imread(str(folder / entry["file"]), cv2.IMREAD_COLOR)
        if img is None:
            raise ValueError(f"{folder / entry['file']}: cannot read image")
        sx, sy = RIG.image_w / img.shape[1], RIG.image_h / img.shape[0]
        if (sx, sy) != (1.0, 1.0):
            img = cv2.resize(img, RIG.image_wh, interpolation=cv2.INTER_AREA)
        objs = []
        for o in entry.get("objects", []):
            if o["class"] not in CLASSES:
                raise ValueError(f"{lf}: {entry['file']}: unknown class {o['class']!r}, expected one of {CLASSES}")
            x0, y0, x1, y1 = o["box"]
            cx, cy = o.get("center", [(x0 + x1) / 2, (y0 + y1) / 2])
            objs.append((CLASSES.index(o["class"]), cx * sx, cy * sy, x0 * sx, y0 * sy, x1 * sx, y1 * sy))
        out.append(Sample(preprocess(img), objs, "real"))
    return out


def _targets(samples: list[Sample], hh: int, hw: int):
    n = len(samples)
    heat = np.zeros((n, len(CLASSES), hh, hw), np.float32)
    reg = np.zeros((n, 6, hh, hw), np.float32)          # offset x, y, box l, t, r, b
    msk = np.zeros((n, 1, hh, hw), np.float32)
    ys, xs = np.mgrid[0:hh, 0:hw]
    for i, s in enumerate(samples):
        for cls, cx, cy, x0, y0, x1, y1 in s.objects:
            gx, gy = _to_cell(cx), _to_cell(cy)
            sigma = max(0.5, max(x1 - x0, y1 - y0) / CELL / 6)
            g = np.exp(-((xs - gx) ** 2 + (ys - gy) ** 2) / (2 * sigma ** 2))
            heat[i, cls] = np.maximum(heat[i, cls], g)
            kx, ky = int(np.clip(round(gx), 0, hw - 1)), int(np.clip(round(gy), 0, hh - 1))
            heat[i, cls, ky, kx] = 1.0
            reg[i, :, ky, kx] = (gx - kx, gy - ky, (cx - x0) / BOX_UNIT, (cy - y0) / BOX_UNIT,
                                 (x1 - cx) / BOX_UNIT, (y1 - cy) / BOX_UNIT)
            msk[i, 0, ky, kx] = 1.0
    return torch.from_numpy(heat), torch.from_numpy(reg), torch.from_numpy(msk)


def _flip(samples: list[Sample], rng) -> list[Sample]:
    """Random horizontal/vertical flips (labels flipped with them)."""
    out = []
    for s in samples:
        img, objs = s.image, list(s.objects)
        W, H = RIG.image_w - 1, RIG.image_h - 1
        if rng.random() < 0.5:
            img = img[:, ::-1]
            objs = [(c, W - cx, cy, W - x1, y0, W - x0, y1) for c, cx, cy, x0, y0, x1, y1 in objs]
        if rng.random() < 0.5:
            img = img[::-1]
            objs = [(c, cx, H - cy, x0, H - y1, x1, H - y0) for c, cx, cy, x0, y0, x1, y1 in objs]
        out.append(Sample(img, objs, s.bucket, s.heading, s.px_per_cm))
    return out


def loss_fn(out, heat_t, reg_t, msk):
    heat, off, box = out
    p = torch.sigmoid(heat).clamp(1e-4, 1 - 1e-4)
    pos = heat_t.eq(1).float()
    neg_w = (1 - heat_t) ** 4
    focal = -(pos * (1 - p) ** 2 * torch.log(p) + (1 - pos) * neg_w * p ** 2 * torch.log(1 - p)).sum()
    npos = pos.sum().clamp(min=1)
    l_off = (F.l1_loss(off, reg_t[:, :2], reduction="none") * msk).sum() / npos
    l_box = (F.l1_loss(box, reg_t[:, 2:], reduction="none") * msk).sum() / npos
    return focal / npos + l_off * 2.0 + l_box * 0.5, {"heat": float(focal.detach() / npos), "offset": float(l_off.detach()), "box": float(l_box.detach())}


def train(model: CenterNet, samples: list[Sample], steps: int = 1000, batch: int = 16, lr: float = 3e-3,
          seed: int = 0, log_every: int = 10, time_limit_s: float | None = None, progress=None) -> list[dict]:
    """Train ``model`` in place with Adam and a cosine schedule; returns the loss log (one row per
    ``log_every`` steps, averaged). ``time_limit_s`` stops early (the log says at which step)."""
    if not samples:
        raise ValueError("train: no samples")
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=steps, pct_start=0.1)
    model.train()
    log, acc, t0 = [], [], time.perf_counter()
    for step in range(1, steps + 1):
        idx = rng.integers(0, len(samples), batch)
        b = _flip([samples[i] for i in idx], rng)
        x = _tensor(np.stack([s.image for s in b]))
        out = model(x)
        ht, rt, mk = _targets(b, out[0].shape[2], out[0].shape[3])
        loss, parts = loss_fn(out, ht, rt, mk)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        acc.append([float(loss.detach()), parts["heat"], parts["offset"], parts["box"]])
        if step % log_every == 0 or step == steps:
            m = np.mean(acc, axis=0)
            log.append({"step": step, "loss": m[0], "heat": m[1], "offset": m[2], "box": m[3],
                        "seconds": time.perf_counter() - t0})
            acc = []
            if progress:
                progress(log[-1])
        if time_limit_s is not None and time.perf_counter() - t0 > time_limit_s:
            break
    model.eval()
    return log


# ------------------------------------------------------------------------------------------ inference

@dataclass
class Detection:
    cls: str
    score: float
    center: tuple            # full-frame px
    box: tuple               # (x0, y0, x1, y1) full-frame px

    @property
    def side(self) -> float:
        """The box side the paper's equation (2) uses: the larger of width and height."""
        return max(self.box[2] - self.box[0], self.box[3] - self.box[1])


@dataclass
class Detections:
    robot: Detection | None
    target: Detection | None
    notes: list = field(default_factory=list)     # why something is reported not found
    candidates: dict = field(default_factory=dict)
    alternatives: dict = field(default_factory=dict)
    """Class name -> every separate peak of that class as a :class:`Detection`, best first, when there
    were two or more (the ambiguous case; the caller may resolve it, e.g. by a known position; or a
    best peak that dominated the others, :data:`DOMINANCE`, then the first is the detection)."""


def check_dominance(dominance, where: str = "dominance", upto_one: bool = False) -> dict[str, float]:
    """``dominance`` ({class: ratio}, or None for none) as a dict, or one ValueError naming ``where``:
    class names from :data:`CLASSES`, each ratio a number strictly between 0 and 1 (``upto_one``: 1 allowed)."""
    if dominance is None:
        return {}
    if not isinstance(dominance, dict):
        raise ValueError(f"{where}: a dict {{class: ratio}} (e.g. {{\"robot\": 0.6}}), got {type(dominance).__name__}")
    for k, v in dominance.items():
        if k not in CLASSES:
            raise ValueError(f"{where}: unknown class {k!r}, expected one of {CLASSES}")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0 < v <= 1 if upto_one else 0 < v < 1):
            raise ValueError(f"{where}: ratio of {k!r} = {v!r} must be a number between 0 and 1")
    return {k: float(v) for k, v in dominance.items()}


def _decode(heat, off, box, threshold: float, min_sep_cells: float = 2.5,
            dominance: dict[str, float] | None = None) -> Detections:
    """Peaks of one image's maps -> Detections (heat is sigmoid'ed, shape (C, h, w)). ``dominance``
    ({class: ratio}, :data:`DOMINANCE`): a class whose other peaks all score below ratio x the best
    peak gets the best as its detection instead of "ambiguous"."""
    dominance = dominance or {}
    pooled = F.max_pool2d(heat[None], 5, 1, 2)[0]
    peaks = (heat == pooled) & (heat >= threshold)
    found: dict[str, Detection | None] = {}
    notes: list[str] = []
    cands: dict[str, int] = {}
    alts: dict[str, list[Detection]] = {}
    for ci, name in enumerate(CLASSES):
        ky, kx = torch.nonzero(peaks[ci], as_tuple=True)
        scores = heat[ci, ky, kx]
        order = torch.argsort(scores, descending=True)
        ky_np, kx_np, scores_np = ky[order].numpy(), kx[order].numpy(), scores[order].numpy()
        dets: list[tuple] = []
        for y, x, s in zip(ky_np, kx_np, scores_np):
            gx, gy = x + float(off[0, y, x]), y + float(off[1, y, x])
            if any(np.hypot(gx - d[0], gy - d[1]) < min_sep_cells for d in dets):
                continue
            dets.append((gx, gy, float(s), y, x))
        cands[name] = len(dets)
        if not dets:
            found[name] = None
            continue
        if len(dets) > 1:
            alts[name] = [_detection(name, d, box) for d in dets]
            ratio = dominance.get(name)
            if ratio is not None and dets[1][2] < ratio * dets[0][2]:
                found[name] = alts[name][0]
                notes.append(f"{len(dets)} {name} peaks (scores {', '.join(f'{d[2]:.2f}' for d in dets)}); the best "
                             f"dominates (others below {ratio:g} x its score), taken as the {name}")
                continue
            found[name] = None
            notes.append(f"{len(dets)} {name}s found (scores {', '.join(f'{d[2]:.2f}' for d in dets)}); "
                         f"ambiguous, reporting the {name} as not found")
            continue
        found[name] = _detection(name, dets[0], box)
    return Detections(found["robot"], found["target"], notes, cands, alts)


def _detection(name: str, peak: tuple, box) -> Detection:
    gx, gy, s, y, x = peak
    cx = float(np.clip(_from_cell(gx), 0, RIG.image_w - 1))
    cy = float(np.clip(_from_cell(gy), 0, RIG.image_h - 1))
    l, t, r, b = (float(v) * BOX_UNIT for v in box[:, y, x])
    bx = (max(0.0, cx - l), max(0.0, cy - t), min(float(RIG.image_w), cx + r), min(float(RIG.image_h), cy + b))
    return Detection(name, s, (cx, cy), bx)


def resolve_by_rig(frame: np.ndarray, dets: Detections, max_ratio: float = 1.0) -> bool:
    """When ``dets`` leaves the robot ambiguous (no robot, two or more robot peaks in
    ``alternatives``, best first), keep the best peak if its box holds the rig's plate and triangle
    (the robust heading with the rig's shape checks, :data:`hsp_lib.vision.heading.RIG_TRIANGLE_CHECK`:
    area, side ratios, apex angle, agreement with the plate, accepts it), no other peak's does, and
    every other peak scores below ``max_ratio`` x its score (:data:`RIG_MATCH`). ``dets`` is updated
    in place (the robot, a note); returns whether it resolved."""
    alts = dets.alternatives.get("robot") or []
    if dets.robot is not None or len(alts) < 2 or alts[1].score >= max_ratio * alts[0].score:
        return False
    ok = [a for a in alts if robust_heading(frame, a.box, center=a.center, check=RIG_TRIANGLE_CHECK).heading is not None]
    if ok != [alts[0]]:
        return False
    dets.robot = alts[0]
    dets.notes = [n for n in dets.notes if "robots found" not in n]
    dets.notes.append(f"{len(alts)} robot peaks; only the best, at ({alts[0].center[0]:.0f}, {alts[0].center[1]:.0f}) px, "
                      "holds the rig's plate and triangle: taken as the robot")
    return True


class Detector:
    """A trained :class:`CenterNet` with its threshold, its ``dominance`` rule (:data:`DOMINANCE`;
    None or {}: any second peak is ambiguous) and ``rig_match`` (:data:`RIG_MATCH`);
    ``detect(frame)`` -> :class:`Detections`."""

    def __init__(self, model: CenterNet, threshold: float = DEFAULT_THRESHOLD, dominance: dict | None = None,
                 rig_match: dict | None = None):
        self.model = model.eval()
        self.threshold = threshold
        self.dominance = check_dominance(dominance)
        self.rig_match = check_dominance(rig_match, "rig_match", upto_one=True)

    @torch.no_grad()
    def detect(self, frame: np.ndarray, check: bool = True) -> Detections:
        """Find the robot and the target in an 800x600 BGR frame (``check``: refuse bad frames first;
        with ``rig_match``, an ambiguous robot is resolved by :func:`resolve_by_rig`)."""
        if check:
            check_frame(frame)
        d = self.detect_small(preprocess(frame))[0]
        if "robot" in self.rig_match:
            resolve_by_rig(frame, d, self.rig_match["robot"])
        return d

    @torch.no_grad()
    def detect_small(self, images) -> list[Detections]:
        """Detect on already-shrunk inputs (one 150x200x3 image or a stack of them): the network and
        the decoding only (``rig_match`` needs the full frame: :meth:`detect`)."""
        images = np.asarray(images)
        if images.ndim == 3:
            images = images[None]
        heat, off, box = self.model(_tensor(images))
        heat = torch.sigmoid(heat)
        return [_decode(heat[i], off[i], box[i], self.threshold, dominance=self.dominance) for i in range(len(images))]


def save_detector(model: CenterNet, path, extra: dict | None = None) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(model.state_dict(), path)
    cfg = dict(model.config, **(extra or {}))
    path.with_suffix(".json").write_text(json.dumps(cfg, indent=2, sort_keys=True) + "\n")
    return path


def check_detector_config(cfg, cfg_path) -> None:
    """A detector config (``detector.json``) that ``load_detector`` can use, or one ValueError naming
    the file and the field: a JSON object, ``arch`` CenterNet, ``width`` an integer 1..256 (channels of
    the first layer), ``threshold`` (if given) a number strictly between 0 and 1 (a heatmap score),
    ``dominance`` (if given and not null) {class: ratio} with ratios strictly between 0 and 1 (:data:`DOMINANCE`),
    ``rig_match`` (if given and not null) {class: ratio} with ratios in (0, 1] (:data:`RIG_MATCH`)."""
    if not isinstance(cfg, dict):
        raise ValueError(f"{cfg_path}: a detector config is a JSON object, got {type(cfg).__name__}")
    if cfg.get("arch") != "CenterNet":
        raise ValueError(f"{cfg_path}: not a hsp-kit detector config (arch={cfg.get('arch')!r})")
    w = cfg.get("width", 16)
    if isinstance(w, bool) or not isinstance(w, int) or not 1 <= w <= 256:
        raise ValueError(f"{cfg_path}: field 'width' = {w!r} must be an integer 1..256")
    if "threshold" in cfg:
        t = cfg["threshold"]
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not 0 < t < 1:
            raise ValueError(f"{cfg_path}: field 'threshold' = {t!r} must be a number between 0 and 1 (a score)")
    check_dominance(cfg.get(DOMINANCE), f"{cfg_path}: field {DOMINANCE!r}")
    check_dominance(cfg.get(RIG_MATCH), f"{cfg_path}: field {RIG_MATCH!r}", upto_one=True)


def load_detector(path=DEFAULT_WEIGHTS, threshold: float | None = None, dominance: dict | None = None,
                  rig_match: dict | None = None) -> Detector:
    """Load ``<path>`` (state_dict) and ``<path>.json`` (config, with its ``threshold``, ``dominance``
    and ``rig_match`` unless given here; ``dominance={}, rig_match={}``: the strict rule). Clear
    errors name the file."""
    path = Path(path)
    cfg_path = path.with_suffix(".json")
    try:
        cfg = json.loads(cfg_path.read_text())
    except FileNotFoundError:
        raise ValueError(f"{cfg_path}: detector config missing (expected next to {path.name})") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"{cfg_path}: not a JSON detector config ({e})") from None
    check_detector_config(cfg, cfg_path)
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise ValueError(f"{path}: detector weights missing") from None
    except Exception as e:  # corrupt or foreign pickles raise many types
        raise ValueError(f"{path}: not a readable torch state_dict ({type(e).__name__}: {e})") from None
    model = CenterNet(width=int(cfg.get("width", 16)))
    if not isinstance(state, dict):
        raise ValueError(f"{path}: holds a {type(state).__name__}, not a state_dict")
    try:
        model.load_state_dict(state)
    except RuntimeError as e:
        raise ValueError(f"{path}: weights do not fit the CenterNet in {cfg_path.name} ({str(e)[:200]})") from None
    return Detector(model, threshold if threshold is not None else float(cfg.get("threshold", DEFAULT_THRESHOLD)),
                    dominance if dominance is not None else cfg.get(DOMINANCE),
                    rig_match if rig_match is not None else cfg.get(RIG_MATCH))


@torch_settings(threads=1, flush_denormal=None)  # one thread while it trains, the caller's setting after
def fit_detector(config: DetectorConfig = DetectorConfig(), *, out: str | Path | None = None,
                 extra_samples: Sequence[Sample] = (), progress=None, init: Detector | None = None):
    """Render ``config.n_train`` frames, train a detector (fresh, or continuing ``init``), optionally
    save it to ``out`` (with the loss log as ``<out>.log.csv``). ``extra_samples`` (for example real
    photos from :func:`load_folder`) are mixed in. Returns (Detector, log rows)."""
    c = config
    samples = make_dataset(c.n_train, c.seed, p_all=c.p_all, p_robot=c.p_robot, p_target=c.p_target) + list(extra_samples)
    torch.manual_seed(c.seed)
    model = init.model if init is not None else CenterNet(c.width)
    log = train(model, samples, steps=c.steps, batch=c.batch, lr=c.lr, seed=c.seed, time_limit_s=c.time_limit_s,
                progress=progress)
    if out is not None:
        save_detector(model, out, {"threshold": c.threshold, "steps_run": log[-1]["step"], "config": asdict(c)})
        import pandas as pd
        pd.DataFrame(log).to_csv(Path(out).with_suffix(".log.csv"), index=False)
    return Detector(model, c.threshold), log


# The two phases that made the first shipped weights (SHIPPED_V1_WEIGHTS; the widened recipe starts
# from them): a full training, then a fine-tune at a lower rate on frames with more "all"-bucket
# distractors and more frames without the robot (hard negatives).
PHASES = (DetectorConfig(n_train=4000, steps=2400, seed=0, lr=3e-3, p_all=0.6, p_robot=0.9, p_target=0.9),
          DetectorConfig(n_train=2500, steps=1500, seed=1, lr=1e-3, p_all=0.8, p_robot=0.7, p_target=0.8))


def fit_shipped_detector(out: str | Path | None = None, phases=PHASES, time_limit_s: float | None = 480.0,
                         progress=None):
    """Both phases of :data:`PHASES` (each with ``time_limit_s``); the log rows of phase 2 continue
    phase 1's step count."""
    det: Detector | None = None
    log: list[dict] = []
    for k, ph in enumerate(phases):
        last = k == len(phases) - 1
        det, lg = fit_detector(replace(ph, time_limit_s=time_limit_s), init=det, progress=progress)
        base = log[-1]["step"] if log else 0
        t0 = log[-1]["seconds"] if log else 0.0
        log += [dict(r, step=r["step"] + base, seconds=r["seconds"] + t0, phase=k + 1) for r in lg]
        if last and out is not None:
            steps_run = [max(r["step"] for r in log if r["phase"] == i + 1) for i in range(len(phases))]
            save_detector(det.model, out, {"threshold": ph.threshold, "phases": [asdict(p) for p in phases],
                                           "steps_run": steps_run})
            import pandas as pd
            pd.DataFrame(log).to_csv(Path(out).with_suffix(".log.csv"), index=False)
    return det, log


def count_macs(model: nn.Module, shape=(1, 3, IN_H, IN_W)) -> int:
    """Multiply-accumulates of one forward pass (convolutions only; they are nearly all of it)."""
    total = [0]

    def hook(mod, inp, out):
        k = mod.kernel_size[0] * mod.kernel_size[1] * (mod.in_channels // mod.groups)
        total[0] += int(out.numel() * k)

    hs = [m.register_forward_hook(hook) for m in model.modules() if isinstance(m, nn.Conv2d)]
    with torch.no_grad():
        model.eval()(torch.zeros(shape))
    for h in hs:
        h.remove()
    return total[0]


TRAIN_RECIPES = ("shipped", "single", "widened")
"""Notebook 04's ``train_recipe`` values: "shipped", the first shipped weights' two phases from scratch
(:data:`PHASES`, :data:`SHIPPED_V1_WEIGHTS`); "single", one phase; "widened", the recipe of the
default weights (:data:`hsp_lib.vision.widened.WIDENED_PHASES` from :data:`SHIPPED_V1_WEIGHTS`, then
the decoding rules tuned: :func:`hsp_lib.vision.widened.fit_widened_detector`)."""


def check_recipe(name) -> str:
    """``name`` if it is one of :data:`TRAIN_RECIPES`, else one clear ValueError."""
    if name not in TRAIN_RECIPES:
        raise ValueError(f"unknown detector training recipe {name!r}; choose one of {TRAIN_RECIPES}")
    return name
