"""Perception of several robots in one top-view frame: every robot with its identity and heading.

:func:`perceive_fleet` is one cycle for a fleet: the detector's every robot peak (its decoding keeps
each separate peak of a class in ``alternatives``; one class, many objects), the robust heading of
:mod:`hsp_lib.vision.heading` on each robot's box, and the identity read from each plate's colour
code (:mod:`hsp_lib.vision.identity`). Each robot becomes a :class:`RobotView`; the ones whose
identity stands are in :meth:`FleetPerception.by_identity`.

Refuse rather than guess. An identity is given only when the plate's code reads as exactly that
identity's word, and is refused (the view keeps the reason in ``refusal``; asking for it raises
:class:`IdentityRefused`) when:

- it is not in the ``roster`` (the fleet's identities), when one is given;
- two or more robots in the frame read as it (each of them is refused: which one is it?);
- a :class:`FleetTracker` (the identities' positions of earlier frames) says it moved farther than
  a robot can between two frames, or it is read nearer where another tracked robot was (or was
  expected) than where it was itself: a swap between frames, or two misread codes.

A robot whose heading is refused (:class:`hsp_lib.vision.heading.TriangleCheck`) may still have its
identity read at the heading the refused measurement gave (``identity_at_refused``): the code's
check (a wrong heading reads as no word) guards it; such a view has an identity and a position, no
heading, and is not ``ok`` (it cannot be steered, only avoided).

Positions are image px; the floor is the rig's single scale (the paper's scale mode): ``floor_cm``
is px over :data:`hsp_lib.vision.rig.RIG`'s px/cm.
"""
from __future__ import annotations

import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from .detector import Detection, Detector, preprocess
from .frames import check_frame
from .heading import HeadingResult, robust_heading
from .identity import PLATE_CODE, IdentityReading, PlateCode, read_identity
from .perception import auto_gain
from .rig import RIG

DETECTION = "object detection"
HEADING = "heading of the robots"
IDENTITY = "identity of the robots"


class IdentityRefused(LookupError):
    """A robot's identity was asked for that this frame does not give (not seen, or refused: the
    message says why)."""


@dataclass
class RobotView:
    """One robot the detector found, with its heading and identity (None: refused, ``refusal`` says why)."""

    detection: Detection
    heading: HeadingResult
    reading: IdentityReading | None
    identity: int | None = None
    refusal: str = ""

    @property
    def center(self) -> tuple:
        return self.detection.center

    @property
    def floor_cm(self) -> tuple:
        """The centre on the floor, cm (the rig's single px/cm scale)."""
        return (self.center[0] / RIG.px_per_cm, self.center[1] / RIG.px_per_cm)

    @property
    def ok(self) -> bool:
        """Identity given and heading returned: a pose the robot can be steered by."""
        return self.identity is not None and self.heading.found

    def refuse(self, why: str) -> None:
        """Take the identity back, with the reason (the first reason is kept first)."""
        self.identity = None
        self.refusal = why if not self.refusal else f"{self.refusal}; {why}"


@dataclass
class FleetPerception:
    """Every robot seen in one frame and the targets (each a detector peak), with the notes."""

    robots: list[RobotView]
    targets: list[Detection]
    notes: list = field(default_factory=list)
    frame_used: np.ndarray | None = field(repr=False, default=None)

    def by_identity(self) -> dict[int, RobotView]:
        """The robots whose identity stands, by identity."""
        return {v.identity: v for v in self.robots if v.identity is not None}

    def robot(self, identity: int) -> RobotView:
        """The view of robot ``identity``; :class:`IdentityRefused` when it is not seen, or seen and
        refused (the message says why)."""
        got = self.by_identity().get(identity)
        if got is not None:
            return got
        claims = [v for v in self.robots if v.reading is not None and v.reading.identity == identity]
        if claims:
            raise IdentityRefused(f"robot {identity}: refused ({claims[0].refusal})")
        raise IdentityRefused(f"robot {identity}: not seen ({len(self.robots)} robots in view, identities "
                              f"{sorted(self.by_identity())} given)")


@dataclass
class FleetTracker:
    """The identities' positions from frame to frame: refuses an identity that jumped or swapped.

    ``max_move_cm``: the farthest a robot moves between two frames (a 30 cm plot plus slip); a track
    not confirmed for ``forget_after`` frames is dropped (the next reading starts it afresh from the
    code alone). :meth:`check` takes the caller's ``expected`` positions (px; the last position plus
    the commanded move), judged within ``expected_tol_cm`` instead; without them, a robot that moves
    into the cell another robot has just left reads as nearer that robot's last place and is refused
    (give the commanded moves: refused, not guessed). ``swap_margin_cm``: how much nearer another
    track's place a reading must be to count as that robot's (ties between neighbours are not swaps)."""

    max_move_cm: float = 40.0
    expected_tol_cm: float = 15.0
    forget_after: int = 5
    swap_margin_cm: float = 10.0
    last: dict = field(default_factory=dict)
    """identity -> (x, y) px of its last accepted position."""
    age: dict = field(default_factory=dict)
    """identity -> frames since it was last accepted."""
    unknown: list = field(default_factory=list)
    """Positions (px) of the last frame's robots whose identity was not given."""

    def __post_init__(self):
        for k in ("max_move_cm", "expected_tol_cm", "swap_margin_cm"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
                raise ValueError(f"FleetTracker.{k} must be a positive number of cm, got {v!r}")
        if isinstance(self.forget_after, bool) or not isinstance(self.forget_after, int) or self.forget_after < 1:
            raise ValueError(f"FleetTracker.forget_after must be a positive integer, got {self.forget_after!r}")

    def check(self, views: list[RobotView], expected: Mapping[int, tuple] | None = None) -> None:
        """Refuse in place the identities of ``views`` that contradict the tracks, then move the tracks
        to the identities that stand. A tracked identity is refused when it is read farther than the
        tolerance from its own reference (its expected, else its last position), or more than
        ``swap_margin_cm`` nearer another track's reference (within that one's tolerance) than its
        own, or than a robot of the last frame whose identity was not given; an identity without a track, when it is read within a track's tolerance of a robot
        that this frame does not account for (a misread of that robot?)."""
        expected = dict(expected or {})
        ref = {i: np.asarray(expected.get(i, p), float) for i, p in self.last.items()}
        ref.update({i: np.asarray(p, float) for i, p in expected.items() if i not in ref})
        tol = {i: (self.expected_tol_cm if i in expected else self.max_move_cm) * RIG.px_per_cm for i in ref}
        margin = self.swap_margin_cm * RIG.px_per_cm

        def was(j: int) -> str:
            return "was expected" if j in expected else "last was"

        for v in [v for v in views if v.identity in ref]:
            i = v.identity
            assert i is not None
            p = np.asarray(v.center, float)
            d = float(np.hypot(*(p - ref[i])))
            if d > tol[i]:
                v.refuse(f"identity {i} read {d / RIG.px_per_cm:.0f} cm from where it {was(i)} (at most "
                         f"{tol[i] / RIG.px_per_cm:.0f} cm): a swap or a misread code")
                continue
            near = [j for j in ref if j != i and float(np.hypot(*(p - ref[j]))) < min(d - margin, tol[j])]
            if near:
                j = near[0]
                v.refuse(f"identity {i} read where robot {j} {was(j)} ({float(np.hypot(*(p - ref[j]))) / RIG.px_per_cm:.0f} "
                         f"cm from it, {d / RIG.px_per_cm:.0f} cm from its own): a swap between frames?")
                continue
            unknown = [q for q in self.unknown if float(np.hypot(*(p - q))) < min(d - margin, self.max_move_cm * RIG.px_per_cm)]
            if unknown:
                q = unknown[0]
                v.refuse(f"identity {i} read where a robot of unread identity stood in the last frame "
                         f"(at ({q[0]:.0f}, {q[1]:.0f}) px, {d / RIG.px_per_cm:.0f} cm from its own): a swap between frames?")
        held = {v.identity for v in views if v.identity is not None}
        for v in [v for v in views if v.identity is not None and v.identity not in ref]:
            p = np.asarray(v.center, float)
            near = [j for j in ref if j not in held and float(np.hypot(*(p - ref[j]))) <= tol[j]]
            if near:
                v.refuse(f"identity {v.identity} is new here, read where robot {near[0]} {was(near[0])} and robot "
                         f"{near[0]} is not seen: a misread code?")
        self.unknown = [np.asarray(v.center, float) for v in views if v.identity is None]
        for i in list(self.age):
            self.age[i] += 1
        for v in views:
            if v.identity is not None:
                self.last[v.identity] = tuple(float(x) for x in v.center)
                self.age[v.identity] = 0
        for i in [i for i, a in self.age.items() if a >= self.forget_after]:
            self.last.pop(i, None)
            self.age.pop(i, None)


def robot_peaks(det) -> list[Detection]:
    """Every robot peak of one frame's :class:`hsp_lib.vision.detector.Detections`, best first: the
    separate peaks in ``alternatives`` when there were several, else the one robot (or none)."""
    alts = det.alternatives.get("robot")
    return list(alts) if alts else ([det.robot] if det.robot is not None else [])


def target_peaks(det) -> list[Detection]:
    alts = det.alternatives.get("target")
    return list(alts) if alts else ([det.target] if det.target is not None else [])


def check_roster(roster, code: PlateCode = PLATE_CODE) -> frozenset | None:
    """``roster`` (identities, or None for any) as a frozenset, or one ValueError naming the bad entry."""
    if roster is None:
        return None
    if isinstance(roster, (str, bytes)) or not isinstance(roster, Iterable):
        raise ValueError(f"roster must be a collection of plate identities, got {type(roster).__name__}")
    out = []
    for i in roster:
        code.word(i)                                    # names an identity no plate carries
        out.append(int(i))
    if len(set(out)) != len(out):
        raise ValueError(f"roster names an identity twice: {sorted(out)}")
    return frozenset(out)


def perceive_fleet(frame: np.ndarray, detector: Detector, roster=None, tracker: FleetTracker | None = None,
                   expected: Mapping[int, tuple] | None = None, code: PlateCode = PLATE_CODE, gain: bool = True,
                   identity_at_refused: bool = True, timings: dict[str, list] | None = None) -> FleetPerception:
    """Every robot in ``frame`` with its heading and identity (module docstring).

    ``roster``: the fleet's identities (None: any the code carries). ``tracker``: a
    :class:`FleetTracker` of earlier frames, updated here; ``expected``: identity -> expected px (the
    last position plus the commanded move) for it. ``gain``: brighten a dim frame first
    (:func:`hsp_lib.vision.perception.auto_gain`). ``timings``: stage -> list of ms, appended.
    A frame that is not a usable BGR image raises ``ValueError``."""
    check_frame(frame)
    allowed = check_roster(roster, code)

    def timed(stage: str, t0: float) -> None:
        if timings is not None:
            timings.setdefault(stage, []).append((time.perf_counter() - t0) * 1000)

    t = time.perf_counter()
    applied = 1.0
    if gain:
        frame, applied = auto_gain(frame)
    det = detector.detect_small(preprocess(frame))[0]
    timed(DETECTION, t)
    out = FleetPerception([], target_peaks(det), [], frame)
    if applied != 1.0:
        out.notes.append(f"dim frame brightened x{applied:.2f} before detection")
    t = time.perf_counter()
    peaks = robot_peaks(det)
    headings = [robust_heading(frame, d.box, center=d.center) for d in peaks]
    timed(HEADING, t)
    t = time.perf_counter()
    for d, h in zip(peaks, headings):
        r_px = max(d.box[2] - d.box[0], d.box[3] - d.box[1]) / 2
        at = h.heading if h.found else (h.refused_heading if identity_at_refused else None)
        reading = read_identity(frame, d.center, at, r_px, code) if at is not None else None
        v = RobotView(d, h, reading, reading.identity if reading is not None else None)
        if reading is None:
            v.refusal = f"identity not read: no heading ({h.reason})"
        elif not reading.read:
            v.refusal = f"identity {reading.reason}"
        elif allowed is not None and reading.identity not in allowed:
            v.refuse(f"identity {reading.identity} is not in the fleet ({sorted(allowed)})")
        out.robots.append(v)
    claims: dict[int, list[RobotView]] = {}
    for v in out.robots:
        if v.identity is not None:
            claims.setdefault(v.identity, []).append(v)
    for i, vs in claims.items():
        if len(vs) > 1:
            where = ", ".join(f"({v.center[0]:.0f}, {v.center[1]:.0f})" for v in vs)
            for v in vs:
                v.refuse(f"identity {i} read on {len(vs)} robots (at {where} px): refused on each")
    if tracker is not None:
        tracker.check(out.robots, expected)
    timed(IDENTITY, t)
    for v in out.robots:
        if v.identity is None:
            out.notes.append(f"robot at ({v.center[0]:.0f}, {v.center[1]:.0f}) px: {v.refusal}")
        elif not v.heading.found:
            out.notes.append(f"robot {v.identity}: heading {v.heading.reason}")
    return out
