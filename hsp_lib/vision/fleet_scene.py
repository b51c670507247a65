"""The simulated top-view camera with several robots, each with its identity on its plate.

:func:`render_fleet` draws every robot as :func:`hsp_lib.vision.scene.render` draws the one robot
(plate, rim, heading triangle) and, on each plate, the colour code of its identity
(:func:`hsp_lib.vision.identity.draw_code`), through the renderer's ``overlay`` hook, before the
camera's imperfections; so everything the renderer does to a frame (randomisation, a tilted
camera, the stress families' hooks) reaches the codes too. A robot without an identity (None) is
drawn with a plain plate, as :func:`hsp_lib.vision.scene.render` draws it: one robot without an
identity renders the single-robot frame byte for byte.

:func:`fleet_family_scene` puts the stress families of :mod:`hsp_lib.vision.stress` on a fleet: the
family's own draw (robot, target, condition) is the first robot; the others are placed from a stream
of their own at least :data:`MIN_APART_CM` from every robot and clear of the target, and the
family's condition is applied at every robot (a shadow, a cable, a highlight, parts at the rim
around each one; the lookalike squares once, kept off every plate).
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from . import scene, stress
from .identity import PLATE_CODE, PlateCode, draw_code
from .rig import RIG

MIN_APART_CM = 30.0
"""Least distance between two robots' centres in a sampled fleet scene: one plot of the grid (the
planner keeps robots in different plots), 14 cm of floor between their plates."""
FLEET_TAG = 33_033
"""Second word of every fleet scene's seed sequence (after :data:`hsp_lib.vision.stress.STRESS_TAG`)."""
RANDOMISED = "randomised"
"""The family name of fleet scenes under the renderer's every randomisation at once (its "all"
bucket: floor, gain, cast, gradient, noise, blur, JPEG, scale, colour jitter, distractors, border)
instead of a stress family's condition."""


@dataclass
class RobotTruth:
    """One robot of a rendered fleet frame, in px of that frame (boxes clipped to the image)."""

    identity: int | None
    center: tuple
    box: tuple
    heading: float
    """The floor heading, degrees (the convention of :mod:`hsp_lib.vision.heading`)."""
    floor_cm: tuple
    """Where it stands on the floor, cm."""


@dataclass
class FleetTruth:
    """Ground truth of a fleet frame: every robot, the target and the renderer's own truth."""

    robots: list[RobotTruth]
    target_center: tuple | None
    target_box: tuple | None
    px_per_cm: float
    truth: scene.Truth = field(repr=False)


def check_fleet(robots: Sequence[scene.Pose], identities: Sequence[int | None], code: PlateCode = PLATE_CODE) -> None:
    """One ValueError naming the problem: robots that are not :class:`hsp_lib.vision.scene.Pose`, a
    different number of identities, an identity no plate can carry, or one identity on two robots."""
    if len(robots) != len(identities):
        raise ValueError(f"{len(robots)} robots but {len(identities)} identities: one identity (or None) per robot")
    for k, p in enumerate(robots):
        if not isinstance(p, scene.Pose):
            raise ValueError(f"robot {k} must be a scene.Pose (x, y cm, heading deg), got {type(p).__name__}")
    seen: dict[int, int] = {}
    for k, i in enumerate(identities):
        if i is None:
            continue
        code.word(i)                                                 # names a bad identity
        if i in seen:
            raise ValueError(f"identity {i} is on robots {seen[i]} and {k}: each plate's identity must be unique")
        seen[i] = k


def render_fleet(robots: Sequence[scene.Pose], identities: Sequence[int | None], target: tuple | None,
                 cond: scene.Conditions | None = None, camera: scene.CameraModel | None = None, *,
                 code: PlateCode = PLATE_CODE, floor: Callable | None = None,
                 overlays: Sequence[Callable] = (), once: Sequence[Callable] = (),
                 exposure: Callable | None = None) -> tuple[np.ndarray, FleetTruth]:
    """Render a frame with ``robots`` (poses, cm and degrees), robot k carrying ``identities[k]`` (None:
    a plain plate), and the target (cm, or None), with :func:`hsp_lib.vision.scene.render`'s
    conditions, ``camera`` and hooks. ``overlays`` (``f(img, truth)``) are drawn at every robot in
    turn, each call seeing a truth whose ``robot_center``, ``robot_heading`` and ``robot_box`` are
    that robot's; ``once`` are drawn once (with the first robot's truth) and kept off every plate."""
    check_fleet(robots, identities, code)
    c = cond or scene.Conditions()
    first, rest = (robots[0], list(robots[1:])) if robots else (None, [])
    s = RIG.px_per_cm * c.scale
    r_px = RIG.robot_radius_cm * s

    def per_robot(truth: scene.Truth) -> list[scene.Truth]:
        out = []
        for p in robots:
            cx, cy = scene.cm_to_px(p.x, p.y, c.scale)
            out.append(replace(truth, robot_center=(cx, cy), robot_heading=float(p.heading % 360),
                               robot_box=(cx - r_px, cy - r_px, cx + r_px, cy + r_px)))
        return out

    def overlay(img: np.ndarray, truth: scene.Truth) -> None:
        if not robots:
            return
        views = per_robot(truth)
        for p, i, t in zip(robots, identities, views):
            if i is not None:
                draw_code(img, t.robot_center, p.heading, r_px, i, code, plate_bgr=c.plate_bgr)
        for f in overlays:
            for t in views:
                f(img, t)
        if once:
            before = img.copy()
            for f in once:
                f(img, views[0])
            plates = np.zeros(img.shape[:2], bool)
            yy, xx = np.mgrid[0:img.shape[0], 0:img.shape[1]]
            for p in robots:
                cx, cy = scene.cm_to_px(p.x, p.y, c.scale)
                plates |= (xx - cx) ** 2 + (yy - cy) ** 2 <= (r_px + 3) ** 2
            img[plates] = before[plates]

    plain = all(i is None for i in identities) and not overlays and not once
    frame, truth = scene.render(first, target, c, rest, camera, floor=floor, overlay=None if plain else overlay,
                                exposure=exposure)
    return frame, FleetTruth(_robot_truths(robots, identities, truth, c, camera), truth.target_center,
                             truth.target_box, truth.px_per_cm, truth)


def _robot_truths(robots, identities, truth: scene.Truth, c: scene.Conditions,
                  camera: scene.CameraModel | None) -> list[RobotTruth]:
    out = []
    ring = np.linspace(0, 2 * np.pi, 72, endpoint=False)
    rad = RIG.robot_radius_cm
    for p, i, ctr in zip(robots, identities, truth.robot_centers):
        if camera is None:
            r = rad * RIG.px_per_cm * c.scale
            box = (max(0.0, ctr[0] - r), max(0.0, ctr[1] - r), min(float(RIG.image_w), ctr[0] + r),
                   min(float(RIG.image_h), ctr[1] + r))
        else:
            rim = camera.floor_to_px(np.column_stack([p.x + rad * np.cos(ring), p.y + rad * np.sin(ring)]))
            (x0, y0), (x1, y1) = rim.min(0), rim.max(0)
            box = (max(0.0, float(x0)), max(0.0, float(y0)), min(float(RIG.image_w), float(x1)),
                   min(float(RIG.image_h), float(y1)))
        out.append(RobotTruth(i, (float(ctr[0]), float(ctr[1])), box, float(p.heading % 360), (p.x, p.y)))
    return out


@dataclass
class FleetScene:
    """A stress family's draw with a fleet: every robot's pose and identity, the target, the hooks."""

    robots: list[scene.Pose]
    identities: list[int]
    base: stress.StressScene
    """The family's own draw (its robot is the first robot)."""


def place_robots(rng: np.random.Generator, n: int, fixed: Sequence[scene.Pose] = (), target: tuple | None = None,
                 min_apart_cm: float = MIN_APART_CM, margin_cm: float = 15.0) -> list[scene.Pose]:
    """``n`` more poses (uniform headings) inside the view, ``margin_cm`` from its border, at least
    ``min_apart_cm`` from every robot in ``fixed`` and each other and clear of the target; ValueError
    when 1000 draws find no room."""
    out: list[scene.Pose] = []
    tgt_clear = RIG.robot_radius_cm + RIG.target_side_cm * 0.75 + 4
    for _ in range(1000):
        if len(out) == n:
            return out
        x = float(rng.uniform(margin_cm, RIG.view_w_cm - margin_cm))
        y = float(rng.uniform(margin_cm, RIG.view_h_cm - margin_cm))
        h = float(rng.uniform(0, 360))
        if any(np.hypot(x - p.x, y - p.y) < min_apart_cm for p in list(fixed) + out):
            continue
        if target is not None and np.hypot(x - target[0], y - target[1]) < tgt_clear:
            continue
        out.append(scene.Pose(x, y, h))
    raise ValueError(f"no room for {n} robots {min_apart_cm} cm apart in the view (placed {len(out)})")


def fleet_family_scene(name: str, seed: int, n_robots: int = 3, code: PlateCode = PLATE_CODE) -> FleetScene:
    """Family ``name``'s draw for ``seed`` with ``n_robots`` robots (module docstring), each with a
    distinct identity drawn from the code's; deterministic from (name, seed, n_robots). ``name`` may
    also be :data:`RANDOMISED`: the renderer's every randomisation at once, no stress condition."""
    if name != RANDOMISED:
        stress.check_family(name)
    if isinstance(n_robots, bool) or not isinstance(n_robots, int) or not 1 <= n_robots <= len(code.identities):
        raise ValueError(f"n_robots must be an integer 1..{len(code.identities)}, got {n_robots!r}")
    if name == RANDOMISED:
        robot, target, cond = scene.sample_scene(np.random.default_rng([stress.STRESS_TAG, FLEET_TAG, int(seed)]), "all")
        assert robot is not None and target is not None
        base = stress.StressScene(robot, target, cond, info={"families": [RANDOMISED]})
    else:
        base = stress.family_scene(name, seed)
    k = stress.FAMILIES.index(name) if name != RANDOMISED else len(stress.FAMILIES)
    rng = np.random.default_rng([stress.STRESS_TAG, FLEET_TAG, k, int(seed), n_robots])
    others = place_robots(rng, n_robots - 1, [base.robot], base.target)
    ids = [int(i) for i in rng.choice(np.asarray(code.identities), size=n_robots, replace=False)]
    return FleetScene([base.robot] + others, ids, base)


def render_fleet_scene(fs: FleetScene, code: PlateCode = PLATE_CODE,
                       identities: Sequence[int | None] | None = None) -> tuple[np.ndarray, FleetTruth]:
    """Render a :class:`FleetScene` (``identities``: others than the scene's, e.g. two swapped)."""
    b = fs.base
    once = [f for f in b.overlays if "lookalike" in getattr(f, "__qualname__", "")]
    each = [f for f in b.overlays if f not in once]
    return render_fleet(fs.robots, fs.identities if identities is None else identities, b.target, b.cond, code=code,
                        floor=b.floor, overlays=each, once=once, exposure=b.exposure)
