"""One session with the robot: the port and the camera opened together, measured moves, one event log.

The live run (:mod:`hsp_lib.robot.live`), the calibration run (:mod:`hsp_lib.robot.calibration`) and
the command line all open their hardware here, so they cannot drift apart:

- :func:`open_session` starts the simulated robot when no port is given (ended by its process id),
  opens the port first (its error names it), then the camera (a device, a file, a stream, or the
  simulated camera rendering the simulator's true pose), and on *every* exit tries a stop, closes
  the port and the camera and ends the simulator.
- What the loop knows: a heading is *accepted* only when perception returned it (its
  shape checks passed) and it agrees with the last accepted heading plus the turns commanded since
  (``heading_contradiction_deg``), or, failing that (and for the first heading of a session), when
  two fresh frames agree on it (``confirm_agree_deg``). A refusal means another frame: after
  ``perception_retries`` frames without an accepted pose the session keeps re-measuring, up to
  ``remeasure_frames`` in all, as long as the camera gives usable frames (a hand or a cable across
  the robot comes and goes); a camera giving none stops the run after ``perception_retries``. The target
  does not move: several target-like detections are resolved by ``known_target`` (the first
  accepted target position). A robot near the frame edge that cannot be measured is *tracked* from
  its last accepted pose and the commanded moves (``track_*``), logged as ``pose_tracked``, never
  as a measured ``pose``. With a floor calibration the prediction moves in floor cm (the heading is
  a floor heading) and is drawn back into the image through it.
- :class:`Session` is what a run asks of the robot: :meth:`Session.observe` (a fresh pose through
  :func:`hsp_lib.vision.perception.perceive`, retried, never a guess), :meth:`Session.move` (only with
  a pose measured since the previous move), :meth:`Session.settle` (robot idle and two frames agreeing),
  :meth:`Session.stop` (the stop attempted on the way out). Each call lands in ``events`` and the
  stage times (Table 11's names) in ``timings``.
- A bump is a fault, never accepted: :meth:`Session.settle` raises :class:`Bump` (after logging a
  ``bump`` event) when a straight move of at least ``bump_min_cm`` sent with ``check_bump`` (the
  live run's forward actions) covered less than ``bump_fraction`` of its length between the
  measured poses before and after it (what the camera sees of a robot stopped by an obstacle), or when the simulated robot's bumper count (its pose
  file's ``bumps``) went up. The run then stops the robot and writes its log, as for any fault.
- With boxes on the simulated floor (``SimParams.boxes``) the simulated camera draws the same boxes;
  their placement is checked against the target and the robot's start first
  (:func:`hsp_lib.vision.boxes.check_boxes`: one ValueError naming the box).
"""
from __future__ import annotations

import json
import math
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..vision.floorcal import FloorCalibration
from ..vision.frames import check_frame
from ..vision.gridplot import GridPlot, floor_distance_cm
from ..vision.heading import METHODS, angle_error
from ..vision.perception import Perception, perceive
from ..vision.rig import RIG
from .camera import CameraError, open_camera
from .link import RobotLink

if TYPE_CHECKING:
    from .simrobot import SimRobotProcess

SENDING = "sending the motion signal"        # Table 11's name for the radio round trip of a move


class PoseUnknown(RuntimeError):
    """The camera gave no usable pose within the retries: the run stops rather than move blind."""


class Bump(RuntimeError):
    """The robot ran into something: a move stopped short (the camera) or the bumper counted a hit."""


@dataclass
class SessionConfig:
    """How a session measures and moves the robot; the defaults are the paper profile."""
    heading_method: str = "robust"     # "robust" or "paper" (Figure 21 as printed)
    pwm: int = 255                     # Figure 15
    standby_ms: int = 250              # Figure 15
    perception_retries: int = 12       # frames tried before the pose counts as unknown
    remeasure_frames: int = 150
    """Frames tried in all when the camera gave at least one usable image in the first
    ``perception_retries`` frames but no pose could be accepted (a hand or a cable across the
    robot, in another place in every frame, leaves a frame with the whole triangle now and then):
    re-measuring, never guessing. A camera giving no usable image (gone, black) still gives up
    after ``perception_retries``."""
    settle_cm: float = 0.6             # two frames within this (and settle_deg) = the robot has stopped
    settle_deg: float = 1.5
    max_settle_frames: int = 12
    idle_timeout_s: float = 30.0
    heading_contradiction_deg: float = 30.0
    """A measured heading further than this from the last accepted heading plus the commanded turns
    is not accepted unless two fresh frames agree on it (the turn calibration may be 15 % off: 13.5
    degrees on a quarter turn; a flip is 180)."""
    confirm_agree_deg: float = 3.0
    """Two fresh frames agree on a heading within this (and on the position within ``confirm_agree_cm``)."""
    confirm_agree_cm: float = 3.0
    """Two fresh frames that confirm a heading must also agree on the robot's centre within this."""
    confirm_first: bool = True
    """The first heading of a session (nothing to compare with) needs two agreeing frames too."""
    track_edge_cm: float = 16.0
    """A robot predicted within this of the frame's border (one plate diameter) that cannot be
    measured is tracked from its last accepted pose and the commanded moves."""
    track_near_cm: float = 4.0
    """A robot the detector finds within this of its predicted position but whose heading is refused
    (partly hidden: a cable, a hand) is tracked too, at the detected centre with the predicted heading."""
    track_max_moves: int = 1
    """Moves in a row allowed on a tracked pose before a measured one is needed (0: never track)."""
    bump_min_cm: float = 10.0
    """Straight moves at least this long, sent with ``check_bump``, are checked for a bump."""
    bump_fraction: float = 0.5
    """A checked move that covered less than this fraction of its length is a bump."""

    def __post_init__(self):
        if self.heading_method not in METHODS:
            raise ValueError(f"heading_method must be one of {sorted(METHODS)}, got {self.heading_method!r}")


@dataclass
class Observation:
    """One measured pose: robot centre and box (px), heading (degrees), target centre when seen."""
    t: float
    center: tuple
    box: tuple
    heading: float
    target: tuple | None
    frame: np.ndarray | None = field(repr=False, default=None)
    perception: Perception | None = field(repr=False, default=None)
    tracked: bool = False
    """True: not measured, predicted from the last accepted pose and the commanded moves."""

    @property
    def cell(self) -> tuple[int, int]:
        """The plot the robot is on, when the pose was located on a grid."""
        if self.perception is None or self.perception.grid is None:
            raise ValueError("this observation was not located on a grid")
        return self.perception.grid.robot_cell

    @property
    def px_per_cm(self) -> float:
        """Scale from the robot's own box (equation 2's ruler)."""
        return max(self.box[2] - self.box[0], self.box[3] - self.box[1]) / RIG.robot_diameter_cm


class Session:
    """An open link and camera plus the detector; see the module docstring."""

    def __init__(self, link: RobotLink, camera, detector, config: SessionConfig | None = None, truth=None,
                 floor: FloorCalibration | None = None):
        self.link, self.camera, self.detector = link, camera, detector
        self.floor = floor                   # the camera's floor calibration (None: scale mode)
        self.cfg = config or SessionConfig()
        self.truth = truth                   # callable -> true pose dict (simulator only; for the trajectory figure)
        self.events: list[dict] = []
        self.timings: dict[str, list] = {}
        self.trajectory: list[dict] = []
        self.last: Observation | None = None
        self.pose_fresh = False
        self.sim: SimRobotProcess | None = None   # the SimRobotProcess when the robot is simulated
        self.report: dict | None = None      # the simulator's report, once it has ended
        self.t0 = time.monotonic()
        self._stopped: bool | None = None
        self.known_target: tuple | None = None     # px: the target's known position (set by the live run's start)
        self.predicted: tuple | None = None        # (centre px, heading) from the last accepted pose + commands
        self._ppc: float = RIG.px_per_cm
        self._tracked_moves = 0                    # moves in a row made on tracked poses
        self._on_tracked = False                   # the pose a move would act on is a tracked one
        self._checked_move: tuple | None = None    # (measured centre px before, commanded cm) of a straight move
        self._bumps_seen = 0                       # the simulated bumper's count at the last check
        self.bumps = 0                             # bumps this session reported

    # ----------------------------------------------------------------------------- bookkeeping
    def event(self, ev: str, **kw):
        self.events.append({"t": round(time.monotonic() - self.t0, 4), "ev": ev, **kw})

    def timed(self, stage: str, t0: float):
        """Record the milliseconds since ``perf_counter()`` was ``t0`` under Table 11's ``stage``."""
        self.timings.setdefault(stage, []).append((time.perf_counter() - t0) * 1000)

    # ----------------------------------------------------------------------------- measuring
    def observe(self, grid: GridPlot | None = None, retries: int | None = None) -> Observation:
        """A fresh accepted pose of the robot (and the target, when seen), located on ``grid`` when
        given; a tracked pose near the frame edge (see the module docstring); else PoseUnknown after
        ``retries`` frames (default ``perception_retries``)."""
        n_frames = self.cfg.perception_retries if retries is None else int(retries)
        reasons = []
        pending: Observation | None = None           # a heading waiting for a second frame to agree
        seen: tuple | None = None                    # a robot found near the prediction, heading refused
        c = self.cfg
        usable = False                               # the camera gave a usable image
        tried = 0
        for attempt in range(max(n_frames, c.remeasure_frames)):
            if attempt == n_frames:
                if not usable:
                    break
                self.event("remeasuring", after_frames=n_frames, up_to=c.remeasure_frames,
                           why="frames usable, no pose accepted yet")
            tried = attempt + 1
            try:
                frame = self.camera.read()
                check_frame(frame)
            except (CameraError, ValueError) as e:
                reasons.append(str(e).split(":")[0][:60])
                self.event("frame_bad", reason=str(e)[:120])
                continue
            usable = True
            try:
                p = perceive(frame, self.detector, c.heading_method, grid=grid, timings=self.timings,
                             floor=self.floor, known_target=self.known_target)
            except Exception as e:          # a perception failure on one frame: no answer from it, logged
                reasons.append("perception error")
                self.event("perception_error", error=f"{type(e).__name__}: {e}"[:160])
                continue
            det = p.detections
            if det.robot is None:
                reasons.append("robot not found")
                self.event("robot_not_found", notes=det.notes[:2])
                continue
            if p.heading is None or p.heading.heading is None:
                refused = p.heading is not None and p.heading.refused
                if self.predicted is not None and math.dist(det.robot.center, self.predicted[0]) <= \
                        c.track_near_cm * self._ppc:
                    seen = det.robot.center
                reasons.append("heading refused" if refused else "heading not found")
                self.event("heading_refused" if refused else "heading_not_found",
                           reason=p.heading.reason[:160] if p.heading else "")
                continue
            obs = Observation(time.monotonic() - self.t0, det.robot.center, det.robot.box, p.heading.heading,
                              det.target.center if det.target is not None else None, frame, p)
            expect = None if self.predicted is None else self.predicted[1]
            if (expect is None and c.confirm_first) or (expect is not None and
                                                        angle_error(obs.heading, expect) > c.heading_contradiction_deg):
                if pending is not None and self._agree(pending, obs, grid):
                    self.event("heading_confirmed", heading=round(obs.heading, 2),
                               expected=None if expect is None else round(expect, 2))
                else:
                    pending = obs
                    reasons.append("heading unconfirmed")
                    self.event("heading_unconfirmed", heading=round(obs.heading, 2),
                               expected=None if expect is None else round(expect, 2))
                    continue
            return self._accept(obs, grid, frames=tried)
        tracked = self._track(grid, seen)
        if tracked is not None:
            return tracked
        self.pose_fresh = False
        raise PoseUnknown(f"no usable robot pose in {tried} frames "
                          f"({'; '.join(sorted(set(reasons)))}); not moving blind")

    def _agree(self, a: Observation, b: Observation, grid: GridPlot | None) -> bool:
        ppc = grid.px_per_cm if grid is not None else b.px_per_cm
        moved = floor_distance_cm(grid.floor if grid is not None else self.floor, a.center, b.center, ppc)
        return angle_error(a.heading, b.heading) <= self.cfg.confirm_agree_deg and moved <= self.cfg.confirm_agree_cm

    def _accept(self, obs: Observation, grid: GridPlot | None, frames: int = 1) -> Observation:
        p = obs.perception
        assert p is not None
        self.last, self.pose_fresh, self._tracked_moves, self._on_tracked = obs, True, 0, False
        self.predicted = (obs.center, obs.heading)
        self._ppc = grid.px_per_cm if grid is not None else obs.px_per_cm
        rec = {"t": round(obs.t, 3), "x_px": obs.center[0], "y_px": obs.center[1], "heading": obs.heading}
        if self.truth is not None:
            tp = self.truth()
            rec.update(true_x_cm=tp["x"], true_y_cm=tp["y"], true_heading=tp["heading"])
        self.trajectory.append(rec)
        self.event("pose", x_px=round(obs.center[0], 1), y_px=round(obs.center[1], 1), heading=round(obs.heading, 2),
                   confidence=None if p.confidence is None else round(p.confidence, 3),
                   cell=list(p.grid.robot_cell) if grid is not None and p.grid is not None else None, frames=frames)
        return obs

    def _track(self, grid: GridPlot | None, seen: tuple | None = None) -> Observation | None:
        """The predicted pose as a tracked observation, when allowed (see ``track_*``; ``seen``: the
        detected centre of a partly hidden robot near the prediction); else None."""
        c = self.cfg
        if self.predicted is None or self.last is None or self._tracked_moves >= c.track_max_moves:
            return None
        (x, y), hd = self.predicted
        edge = c.track_edge_cm * self._ppc
        if seen is not None:
            x, y = seen
        elif min(x, y, RIG.image_w - 1 - x, RIG.image_h - 1 - y) > edge:
            return None
        from ..vision.detector import Detections
        from ..vision.gridplot import locate
        px = (float(np.clip(x, 0, RIG.image_w - 1)), float(np.clip(y, 0, RIG.image_h - 1)))
        r = RIG.robot_radius_cm * self._ppc
        p = Perception(Detections(None, None), notes=["tracked: predicted from the last accepted pose and the commanded moves"])
        if grid is not None:
            p.grid = locate(grid, px)
        obs = Observation(time.monotonic() - self.t0, px, (px[0] - r, px[1] - r, px[0] + r, px[1] + r), float(hd),
                          self.known_target, None, p, tracked=True)
        self.pose_fresh, self._on_tracked = True, True
        self.event("pose_tracked", x_px=round(px[0], 1), y_px=round(px[1], 1), heading=round(float(hd), 2),
                   why="partly hidden" if seen is not None else "near the frame edge",
                   cell=list(p.grid.robot_cell) if p.grid is not None else None)
        return obs

    def settle(self, grid: GridPlot | None = None) -> Observation:
        """Wait until the robot says it is idle and two consecutive frames agree on its pose; then
        check the move for a bump (:class:`Bump`, see the module docstring)."""
        self.link.wait_idle(timeout_s=self.cfg.idle_timeout_s)
        prev = self.observe(grid)
        for _ in range(self.cfg.max_settle_frames):
            cur = self.observe(grid)
            moved = floor_distance_cm(grid.floor if grid is not None else self.floor, prev.center, cur.center,
                                      grid.px_per_cm if grid is not None else cur.px_per_cm)
            if moved <= self.cfg.settle_cm and angle_error(cur.heading, prev.heading) <= self.cfg.settle_deg:
                self._check_bump(cur, grid)
                return cur
            prev = cur
        self.event("not_settled")
        self._check_bump(prev, grid)
        return prev

    def _check_bump(self, obs: Observation, grid: GridPlot | None) -> None:
        """Raise :class:`Bump` (logged) when the last straight move stopped short or the simulated bumper counted a hit."""
        checked, self._checked_move = self._checked_move, None
        if self.truth is not None:
            n = int(self.truth().get("bumps", 0))
            if n > self._bumps_seen:
                self._bumps_seen = n
                self.bumps += 1
                self.event("bump", source="bumper", count=n)
                raise Bump(f"the robot bumped into an obstacle (its bumper counted {n}); stopping")
        if checked is None or obs.tracked:
            return
        before, cm = checked
        moved = floor_distance_cm(grid.floor if grid is not None else self.floor, before, obs.center,
                                  grid.px_per_cm if grid is not None else obs.px_per_cm)
        if moved < self.cfg.bump_fraction * cm:
            self.bumps += 1
            self.event("bump", source="camera", commanded_cm=round(cm, 2), moved_cm=round(moved, 2))
            raise Bump(f"a {cm:.0f} cm move covered {moved:.1f} cm: the robot ran into something; stopping")

    # ----------------------------------------------------------------------------- moving
    def sync(self):
        """Learn the robot's sequence and state (the protocol's first step after opening the port)."""
        return self.link.sync()

    def move(self, moves: list[str], linear: int = 0, rotation: int = 0, why: str = "", turn_deg: float = 0.0,
             shift_cm: tuple[float, float] = (0.0, 0.0), check_bump: bool = True):
        """Send one move packet; refused (PoseUnknown) unless a pose was accepted (or tracked) since
        the previous move. ``turn_deg`` (+ = clockwise) and ``shift_cm`` (forward, right in the
        robot's frame) are what the move is meant to do: the prediction the next heading is checked
        against and a tracked pose is drawn from; with ``check_bump`` the next :meth:`settle` checks
        that it covered its length (see the module docstring)."""
        if not self.pose_fresh:
            raise PoseUnknown("internal: a move was about to be sent without a fresh pose")
        on_tracked, self._on_tracked = self._on_tracked, False
        self._tracked_moves += int(on_tracked)
        length = math.hypot(*shift_cm)
        self._checked_move = (self.last.center, length) if (check_bump and self.last is not None and not on_tracked
                                                            and length >= self.cfg.bump_min_cm) else None
        self.pose_fresh = False
        if self.predicted is not None:
            (x, y), hd = self.predicted
            th = math.radians(hd)
            fwd, rgt = shift_cm
            dx, dy = fwd * math.cos(th) - rgt * math.sin(th), fwd * math.sin(th) + rgt * math.cos(th)   # cm
            if isinstance(self.floor, FloorCalibration):      # the heading is a floor heading: move on the floor
                f = self.floor.to_floor([(x, y)])[0] + np.array([dx, dy])
                x, y = (float(v) for v in self.floor.to_pixel([f])[0])
            else:
                x, y = x + dx * self._ppc, y + dy * self._ppc
            self.predicted = ((x, y), (hd + turn_deg) % 360.0)
        t = time.perf_counter()
        r = self.link.move(moves, linear=linear, rotation=rotation, standby_ms=self.cfg.standby_ms, pwm=self.cfg.pwm)
        self.timed(SENDING, t)
        self.event("move", seq=r.seq, moves=list(moves), linear=int(linear), rotation=int(rotation), why=why,
                   ack=r.payload, turn_deg=round(float(turn_deg), 2), on_tracked=on_tracked)

    def stop(self, outcome: str = "") -> bool:
        """Try a stop and close the port (once; later calls return the first answer). Logged as ``exit``."""
        if self._stopped is None:
            self._stopped = bool(self.link.close())
            self.event("exit", stop_acknowledged=self._stopped, outcome=outcome)
        return self._stopped

    def close(self):
        """Stop (if not done yet) and release the camera."""
        try:
            self.stop()
        finally:
            self.camera.close()


def write_log(out_dir, **sections) -> Path | None:
    """Write ``live_log.json`` (the given sections) to ``out_dir`` (None: nowhere)."""
    if out_dir is None:
        return None
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    p = out / "live_log.json"
    tmp = p.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(sections, indent=1, default=float) + "\n")
    tmp.replace(p)
    return p


@contextmanager
def open_session(port: str | None = None, camera: str | None = None, *, detector=None, sim=None,
                 target_cm=None, sim_camera: dict | None = None, config: SessionConfig | None = None,
                 robot_id: int = 1, link_kw: dict | None = None, workdir=None,
                 floor: FloorCalibration | None = None) -> Iterator[Session]:
    """Open a session. ``port`` None starts the simulated robot (``sim``: SimParams) and, with
    ``camera`` None, the simulated camera (target at ``target_cm``, None: no target in view). A real
    robot needs a real camera. On every exit the robot is told to stop, the port and the camera are
    closed and the simulator is ended; its report is then ``session.report``. ``floor``: the
    camera's floor calibration the session measures with (None: scale mode)."""
    from ..vision.detector import load_detector

    if camera is None and port is not None:
        raise ValueError("a real robot (port) needs a real camera: the simulated camera can only see the simulated robot")
    proc = None
    placed: tuple = ([], None)
    if port is None:
        from ..vision import boxes as box_mod
        from .simrobot import SimParams, SimRobotProcess
        sim = sim or SimParams(robot_id=robot_id)
        placed = box_mod.from_json(sim.boxes)
        box_mod.check_boxes(placed[0], target_cm, (sim.x, sim.y), placed[1], name="SimParams.boxes")
    detector = detector or load_detector()
    if port is None:
        proc = SimRobotProcess(sim, workdir=workdir)
        port = proc.port
    session = None
    try:
        link = RobotLink(port, robot_id, **(link_kw or {}))      # the port first: its error names it
        try:
            if camera is None:
                assert proc is not None                 # no port and no camera: checked above
                from .camera import SimCamera
                cam = SimCamera(proc.pose_file, target_cm, **{"boxes": placed[0], "box_spec": placed[1],
                                                              **(sim_camera or {})})
            else:
                cam = open_camera(camera)
        except BaseException:
            link.close()
            raise
        session = Session(link, cam, detector, config, truth=proc.pose if proc else None, floor=floor)
        session.sim = proc
        try:
            yield session
        finally:
            session.close()
    finally:
        report = proc.stop() if proc is not None else None
        if session is not None:
            session.report = report
