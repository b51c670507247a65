"""Several robots to their targets from the top-view camera: camera -> every robot's pose -> fleet plan -> radio.

``FleetLiveRun(fleet, camera, detector, planner, targets, calibration).run()`` drives robots that
share one RF controller (a :class:`~hsp_lib.robot.fleet.Fleet` on one port) to their target cells:

1. Every robot's pose from the frames: :func:`hsp_lib.vision.fleet.perceive_fleet` gives each robot
   its identity (the plate's colour code, which is its radio id) and the floor calibration turns
   its centre into floor cm and measures its heading on the floor
   (:func:`hsp_lib.vision.floorcal.heading_on_floor`). A pose is *accepted* only when two frames in a
   row agree on it (within ``agree_cm`` and ``agree_deg``) and the heading is within
   ``heading_contradiction_deg`` of the last accepted heading plus the turns commanded since
   (else a third agreeing frame is needed). A robot whose pose is not accepted within
   ``perception_retries`` frames (a hand over it for good, a robot out of view) stops the run:
   :class:`FleetPoseUnknown` names it.
2. Alignment: each robot turned to its nearest grid direction and moved onto its cell's centre,
   re-measured after every correction (a correction stays inside the robot's own cell).
3. The plan: :class:`~hsp_lib.robot.fleet_plan.FleetPlanner` (the network's paths, conflict-based
   search). The steps run in lockstep: in step ``t`` each robot gets its action (nothing for a
   wait), the host waits until every robot that moved reports idle, measures every robot and aligns
   it, and replans from the measured poses when one is not where the plan said
   (:meth:`FleetPlanner.replan <hsp_lib.robot.fleet_plan.FleetPlanner.replan>`).

Safety: no move goes to a robot without a pose of that robot accepted since its previous move (the
log's ``blind_moves`` count, per robot, stays 0); every frame carries its robot's id (the fleet's
links), so no command to one robot can move another. On any failure (a robot not answering, a pose
not found, no plan) every robot is stopped by the fleet's emergency stop, which confirms each robot
from its status; a robot it cannot confirm is reported so (``stop_confirmed`` False for it, and the
error names it), never as stopped. A finished run stops every robot the same way.

The grid is fixed on the floor: ``shape`` cells of ``cell_cm`` from ``origin_cm`` (floor cm of the
first cell's corner). :func:`run_fleet_live` starts the simulated fleet (one simulator process, one
pty) and its camera, or opens a real controller's port and a real camera; it writes
``fleet_log.json`` on every exit. The command line is :func:`hsp_lib.robot.fleet_cli.main`.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..vision.fleet import FleetTracker, perceive_fleet
from ..vision.floorcal import FloorCalibration, floor_patch, heading_on_floor
from ..vision.heading import METHODS, angle_error
from ..vision.identity import read_identity
from ..vision.perception import plate_box
from ..vision.rig import RIG
from .calibration import Calibration
from .camera import CameraError
from .fleet import EStopIncomplete, Fleet
from .fleet_grid import DIRS, WAIT
from .fleet_plan import STEP_NAMES, FleetPlan, FleetPlanner, GaveUp
from .link import LinkError
from .session import PoseUnknown, write_log

LOG_NAME = "fleet_log.json"


class FleetPoseUnknown(PoseUnknown):
    """No accepted pose of ``robots`` within the frames tried: the run stops rather than move blind."""

    def __init__(self, robots: list[int], why: str):
        super().__init__(f"robot{'s' if len(robots) > 1 else ''} {', '.join(map(str, robots))}: {why}")
        self.robots = list(robots)


@dataclass
class FleetLiveConfig:
    """How the fleet run measures and moves; the defaults suit the paper's rig."""
    pwm: int = 255
    standby_ms: int = 250
    heading_method: str = "robust"
    perception_retries: int = 24      # frames tried for every robot's pose before giving up
    agree_cm: float = 1.0             # two frames within this (and agree_deg) = an accepted pose
    agree_deg: float = 2.0
    heading_contradiction_deg: float = 30.0
    turn_tolerance_deg: float = 5.0   # accept a heading within this of the grid direction
    position_tolerance_cm: float = 4.0
    max_corrections: int = 4          # correction rounds per alignment
    max_steps: int = 40               # lockstep steps before giving up
    idle_timeout_s: float = 30.0
    cell_cm: float = RIG.cell_cm
    origin_cm: tuple = (0.0, 0.0)
    shape: tuple = (7, 5)

    def __post_init__(self):
        if self.heading_method not in METHODS:
            raise ValueError(f"heading_method must be one of {sorted(METHODS)}, got {self.heading_method!r}")
        for k in ("agree_cm", "agree_deg", "cell_cm", "turn_tolerance_deg", "position_tolerance_cm"):
            if not getattr(self, k) > 0:
                raise ValueError(f"FleetLiveConfig.{k} must be positive, got {getattr(self, k)!r}")


@dataclass
class RobotPose:
    """One robot's accepted pose: floor cm, floor heading (degrees), the px centre, when (s)."""
    x: float
    y: float
    heading: float
    center_px: tuple
    t: float


class FleetLiveRun:
    """One fleet run (module docstring). ``targets``: robot id -> target cell (x, y)."""

    def __init__(self, fleet: Fleet, camera, detector, planner: FleetPlanner, targets: dict,
                 calibration: Calibration, config: FleetLiveConfig | None = None, truth=None):
        self.fleet, self.camera, self.detector, self.fp = fleet, camera, detector, planner
        self.cfg = config or FleetLiveConfig()
        self.cal = calibration
        self.floor: FloorCalibration | None = calibration.floor
        self.ids = list(fleet.robot_ids)
        if set(targets) != set(self.ids):
            raise ValueError(f"targets name robots {sorted(targets)}, the fleet is robots {self.ids}: one target per robot")
        self.targets = {int(r): (int(c[0]), int(c[1])) for r, c in targets.items()}
        for r, c in self.targets.items():
            if not (0 <= c[0] < self.cfg.shape[0] and 0 <= c[1] < self.cfg.shape[1]):
                raise ValueError(f"robot {r}: target cell {c} is outside the {self.cfg.shape[0]}x{self.cfg.shape[1]} grid")
        if len(set(self.targets.values())) != len(self.targets):
            raise ValueError(f"two robots have one target cell: {self.targets}")
        if tuple(planner.shape) != tuple(self.cfg.shape):
            raise ValueError(f"the planner's grid {planner.shape} is not the run's {self.cfg.shape}")
        self.truth = truth                      # callable -> {robot: (x, y, heading)} (simulator only)
        self.t0 = time.monotonic()
        self.events: list[dict] = []
        self.tracks: dict[int, list[dict]] = {r: [] for r in self.ids}
        self.poses: dict[int, RobotPose] = {}
        self.fresh = {r: False for r in self.ids}
        self.predicted: dict[int, float] = {}   # heading: the last accepted plus the turns commanded since
        self.tracker = FleetTracker()
        self.timings: dict[str, list] = {}
        self.first_plan: FleetPlan | None = None
        self.outcome: str = "not started"
        self.error: str | None = None
        self.failed_robot: int | None = None
        self.stops: dict[int, bool] = {}
        self.steps = 0
        self.replans = 0
        self.step_s: list[float] = []
        self.frames: list[np.ndarray] = []      # a frame per accepted round (the animation)
        self.sim_report: dict | None = None     # the simulator's report once it has ended (simulator only)

    # ----------------------------------------------------------------------------- bookkeeping
    def event(self, ev: str, **kw):
        self.events.append({"t": round(time.monotonic() - self.t0, 4), "ev": ev, **kw})

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        ox, oy = self.cfg.origin_cm
        return int(math.floor((x - ox) / self.cfg.cell_cm)), int(math.floor((y - oy) / self.cfg.cell_cm))

    def centre_of(self, cell) -> tuple[float, float]:
        ox, oy = self.cfg.origin_cm
        return ox + (cell[0] + 0.5) * self.cfg.cell_cm, oy + (cell[1] + 0.5) * self.cfg.cell_cm

    def grid_pose(self, r: int) -> tuple[int, int, int]:
        p = self.poses[r]
        cx, cy = self.cell_of(p.x, p.y)
        return cx, cy, int(round(p.heading / 90.0)) % 4

    # ----------------------------------------------------------------------------- measuring
    def _measure(self, frame, v) -> tuple[float, float, float] | None:
        if self.floor is None:
            h = v.heading.heading if v.heading.found else None
            fx, fy = v.floor_cm
        else:
            res = heading_on_floor(frame, plate_box(self.floor, v.center), self.floor, METHODS[self.cfg.heading_method],
                                   center=v.center)
            h = res.heading
            fx, fy = (float(c) for c in self.floor.to_floor([v.center])[0])
        return None if h is None else (fx, fy, float(h) % 360.0)

    def perceive(self, frame):
        """Every robot of ``frame`` with its identity: :func:`perceive_fleet`, and, through the floor
        calibration, a plate whose code the image does not read (stretched by the lens near the
        border) read again on the floor as a perfect camera would see it; then one identity on two
        robots is refused on both and the tracker refuses jumps and swaps."""
        fp = perceive_fleet(frame, self.detector, self.ids, None, timings=self.timings)
        if self.floor is not None:
            s = RIG.px_per_cm
            for v in fp.robots:
                if v.identity is not None or v.reading is None or v.reading.read or not v.heading.found:
                    continue
                c = self.floor.to_floor([v.center])[0]
                patch, origin = floor_patch(frame, self.floor, c, 1.8 * RIG.robot_diameter_cm)
                h = heading_on_floor(frame, plate_box(self.floor, v.center), self.floor, METHODS[self.cfg.heading_method],
                                     center=v.center)
                if h.heading is None:
                    continue
                rd = read_identity(patch, tuple((c - origin) * s), h.heading, RIG.robot_radius_cm * s)
                if rd.read and rd.identity in self.ids:
                    v.reading, v.identity, v.refusal = rd, rd.identity, ""
        claims: dict[int, list] = {}
        for v in fp.robots:
            if v.identity is not None:
                claims.setdefault(v.identity, []).append(v)
        for i, vs in claims.items():
            if len(vs) > 1:
                for v in vs:
                    v.refuse(f"identity {i} read on {len(vs)} robots: refused on each")
        self.tracker.check(fp.robots)
        return fp

    def observe(self, robots=None) -> dict[int, RobotPose]:
        """Accepted poses of ``robots`` (default: every robot); see the module docstring."""
        want = set(self.ids if robots is None else robots)
        c = self.cfg
        runs: dict[int, list] = {r: [] for r in want}      # consecutive agreeing readings of each robot
        got: dict[int, RobotPose] = {}
        reasons: dict[int, str] = {}
        last_frame = None
        for _ in range(c.perception_retries):
            try:
                frame = self.camera.read()
                t = time.perf_counter()
                fp = self.perceive(frame)
                self.timings.setdefault("fleet perception", []).append((time.perf_counter() - t) * 1000)
            except (CameraError, ValueError) as e:
                self.event("frame_bad", reason=str(e)[:120])
                continue
            last_frame = frame
            seen = fp.by_identity()
            for r in want - set(got):
                v = seen.get(r)
                m = self._measure(frame, v) if v is not None and v.heading.found else None
                if m is None:
                    reasons[r] = "not seen" if v is None else "heading refused"
                    runs[r] = []
                    continue
                run = runs[r]
                if run and not (math.dist(run[-1][:2], m[:2]) <= c.agree_cm and angle_error(run[-1][2], m[2]) <= c.agree_deg):
                    run.clear()
                run.append(m)
                need = 2
                if r in self.predicted and angle_error(m[2], self.predicted[r]) > c.heading_contradiction_deg:
                    need = 3
                if len(run) >= need:
                    x, y, h = (float(np.mean([q[0] for q in run])), float(np.mean([q[1] for q in run])), m[2])
                    got[r] = RobotPose(x, y, h, tuple(float(u) for u in v.center), time.monotonic() - self.t0)
                else:
                    reasons[r] = "frames disagree" if need == 2 else "heading contradicts the commanded turns"
            if set(got) == want:
                break
        missing = sorted(want - set(got))
        for r, p in got.items():
            self._accept(r, p)
        if last_frame is not None:
            self.frames.append(last_frame)
        if missing:
            raise FleetPoseUnknown(missing, f"no accepted pose in {c.perception_retries} frames ("
                                   + "; ".join(f"robot {r}: {reasons.get(r, 'no usable frame')}" for r in missing)
                                   + "); not moving blind")
        return got

    def _accept(self, r: int, p: RobotPose):
        self.poses[r], self.fresh[r], self.predicted[r] = p, True, p.heading
        rec = {"t": round(p.t, 3), "x_cm": p.x, "y_cm": p.y, "heading": p.heading}
        if self.truth is not None:
            tx, ty, th = self.truth()[r]
            rec.update(true_x_cm=tx, true_y_cm=ty, true_heading=th)
        self.tracks[r].append(rec)
        self.event("pose", robot=r, x_cm=round(p.x, 2), y_cm=round(p.y, 2), heading=round(p.heading, 2),
                   cell=list(self.cell_of(p.x, p.y)))

    # ----------------------------------------------------------------------------- moving
    def counts(self, cm: float = 0.0, deg: float = 0.0) -> int:
        return min(int(round(abs(cm) * self.cal.counts_per_cm + abs(deg) * self.cal.counts_per_deg)), 9999)

    def send(self, r: int, moves: list[str], linear: int = 0, rotation: int = 0, why: str = "", turn_deg: float = 0.0):
        """One move to robot ``r``; refused (PoseUnknown) unless its pose was accepted since its last move."""
        if not self.fresh[r]:
            raise FleetPoseUnknown([r], "internal: a move was about to be sent without a fresh pose")
        self.fresh[r] = False
        self.predicted[r] = (self.predicted.get(r, 0.0) + turn_deg) % 360.0
        t = time.perf_counter()
        ack = self.fleet.move(r, moves, linear=linear, rotation=rotation, standby_ms=self.cfg.standby_ms, pwm=self.cfg.pwm)
        self.timings.setdefault("sending the motion signal", []).append((time.perf_counter() - t) * 1000)
        self.event("move", robot=r, seq=ack.seq, moves=list(moves), linear=int(linear), rotation=int(rotation), why=why)

    def act(self, r: int, a: int):
        name = STEP_NAMES[a]
        if name == "forward":
            self.send(r, ["forward"], linear=self.counts(cm=self.cfg.cell_cm), why="action")
        else:
            right = name == "turn_right"
            self.send(r, [name], rotation=self.counts(deg=90), why="action", turn_deg=90.0 if right else -90.0)

    def settle(self, moved) -> None:
        if moved:
            self.fleet.wait_idle(moved, timeout_s=self.cfg.idle_timeout_s)

    def correction(self, r: int, cell) -> tuple[str, list[str], dict, float] | None:
        """The next correction of robot ``r`` onto ``cell``'s centre facing a grid direction, or None."""
        c, p = self.cfg, self.poses[r]
        d = int(round(p.heading / 90.0)) % 4
        turn = ((d * 90.0 - p.heading + 180.0) % 360.0) - 180.0
        if abs(turn) > c.turn_tolerance_deg:
            n = self.counts(deg=turn)
            return ("rotation correction", ["turn_right" if turn > 0 else "turn_left"], {"rotation": n}, turn) if n else None
        cx, cy = self.centre_of(cell)
        th = math.radians(p.heading)
        dx, dy = cx - p.x, cy - p.y
        fwd, rgt = dx * math.cos(th) + dy * math.sin(th), -dx * math.sin(th) + dy * math.cos(th)
        if math.hypot(fwd, rgt) <= c.position_tolerance_cm:
            return None
        if abs(fwd) >= abs(rgt):
            mv, cm = ("forward" if fwd > 0 else "backward"), fwd
        else:
            mv, cm = ("strafe_right" if rgt > 0 else "strafe_left"), rgt
        n = self.counts(cm=cm)
        return ("position correction", [mv], {"linear": n}, 0.0) if n else None

    def align(self, cells: dict) -> None:
        """Correct every robot onto its cell (``cells``: robot -> cell), all at once, re-measuring after each round."""
        for _ in range(self.cfg.max_corrections):
            moved = []
            for r, cell in cells.items():
                fix = self.correction(r, cell)
                if fix is not None:
                    why, moves, kw, turn = fix
                    self.send(r, moves, why=why, turn_deg=turn, **kw)
                    moved.append(r)
            if not moved:
                return
            self.settle(moved)
            self.observe(moved)
        self.event("align_gave_up", robots=[r for r in cells if self.correction(r, cells[r]) is not None])

    # ----------------------------------------------------------------------------- the run
    def run(self) -> dict:
        """The whole run; always stops every robot and records whether each stop was seen."""
        try:
            self.fleet.status_all()
            self.observe()
            self.align({r: self.cell_of(self.poses[r].x, self.poses[r].y) for r in self.ids})
            plan = self.fp.plan({r: self.grid_pose(r) for r in self.ids}, self.targets)
            self._planned(plan, first=True)
            assert isinstance(plan, FleetPlan)
            while True:
                if all(self.grid_pose(r)[:2] == self.targets[r] for r in self.ids):
                    self.outcome = "reached"
                    break
                if self.steps >= self.cfg.max_steps:
                    self.outcome = "gave up: too many steps"
                    break
                t_step = time.monotonic()
                step = plan.step(0)
                moved = [r for r, a in step.items() if a != WAIT]
                for r in moved:
                    self.act(r, step[r])
                self.steps += 1
                self.settle(moved)
                self.observe()
                self.align({r: plan.at(r, 1)[:2] if self.cell_of(self.poses[r].x, self.poses[r].y) == plan.at(r, 1)[:2]
                            else self.cell_of(self.poses[r].x, self.poses[r].y) for r in self.ids})
                fresh = {r: self.grid_pose(r) for r in self.ids}
                off = {r: list(fresh[r]) for r in self.ids if fresh[r] != plan.at(r, 1)}
                if off:
                    self.event("deviation", got=off, expected={r: list(plan.at(r, 1)) for r in off})
                nxt = self.fp.replan(fresh, self.targets, plan, 1)
                if off:
                    self.replans += 1
                self._planned(nxt)
                assert isinstance(nxt, FleetPlan)
                plan = nxt
                self.step_s.append(time.monotonic() - t_step)
        except BaseException as e:
            self.error = f"{type(e).__name__}: {e}" if str(e) else type(e).__name__
            self.failed_robot = getattr(e, "robot_id", None)
            if self.failed_robot is None and isinstance(e, FleetPoseUnknown):
                self.failed_robot = e.robots[0]
            self.outcome = "failed"
            raise
        finally:
            self.stop_all()
        return self.summary()

    def _planned(self, plan, first: bool = False):
        if isinstance(plan, GaveUp):
            self.event("gave_up", robots=list(plan.robots), reason=plan.reason, exhausted=plan.exhausted)
            self.outcome = f"gave up: {plan}"
            raise FleetPlanGaveUp(plan)
        if first:
            self.first_plan = plan
        self.event("plan", first=first, nodes=plan.nodes,
                   plan={r: [STEP_NAMES[a] for a in p.actions] for r, p in plan.robots.items()},
                   source={r: p.source for r, p in plan.robots.items()})

    def stop_all(self) -> dict[int, bool]:
        """Every robot stopped: the fleet's emergency stop, each robot confirmed from its status."""
        try:
            how = self.fleet.emergency_stop()
            self.stops = {r: True for r in how}
            self.fleet.release()
        except EStopIncomplete as e:
            self.stops = {r: r in e.confirmed for r in self.ids}
            self.event("estop_incomplete", unconfirmed={str(r): w for r, w in e.unconfirmed.items()})
        except LinkError as e:
            self.stops = {r: False for r in self.ids}
            self.event("stop_failed", error=str(e)[:200])
        self.event("exit", stops={str(r): s for r, s in self.stops.items()}, outcome=self.outcome)
        return self.stops

    def summary(self) -> dict:
        robots = {}
        for r in self.ids:
            p = self.poses.get(r)
            cell = None if p is None else list(self.cell_of(p.x, p.y))
            moves = [e for e in self.events if e["ev"] == "move" and e["robot"] == r]
            robots[str(r)] = {"target": list(self.targets[r]), "cell": cell,
                              "reached": cell == list(self.targets[r]),
                              "actions": sum(1 for e in moves if e["why"] == "action"),
                              "corrections": sum(1 for e in moves if e["why"] != "action"),
                              "stop_confirmed": self.stops.get(r),
                              "plan": None if self.first_plan is None else
                              [STEP_NAMES[a] for a in self.first_plan.robots[r].actions]}
        return {"outcome": self.outcome, "error": self.error, "failed_robot": self.failed_robot,
                "robots": robots, "steps": self.steps, "replans": self.replans,
                "step_s_mean": float(np.mean(self.step_s)) if self.step_s else None,
                "blind_moves": check_fleet_log(self.events)["blind_moves"],
                "wall_s": round(time.monotonic() - self.t0, 3)}


class FleetPlanGaveUp(RuntimeError):
    """The fleet planner found no plan (``gave_up``: its GaveUp); every robot was stopped."""

    def __init__(self, gave_up: GaveUp):
        super().__init__(str(gave_up))
        self.gave_up = gave_up


def check_fleet_log(events: list[dict]) -> dict:
    """From a fleet run's events: ``blind_moves`` (robot -> moves sent to it with no pose of it
    accepted since its previous move), ``moves`` (robot -> moves sent) and the exit's stops."""
    fresh: dict = {}
    blind: dict = {}
    moves: dict = {}
    for e in events:
        if e["ev"] == "pose":
            fresh[e["robot"]] = True
        elif e["ev"] == "move":
            r = e["robot"]
            moves[r] = moves.get(r, 0) + 1
            blind[r] = blind.get(r, 0) + (not fresh.get(r, False))
            fresh[r] = False
    exits = [e for e in events if e["ev"] == "exit"]
    return {"blind_moves": {str(r): n for r, n in sorted(blind.items())}, "moves": {str(r): n for r, n in sorted(moves.items())},
            "exit_logged": bool(exits), "stops": exits[-1]["stops"] if exits else {}}


def direction_heading(d: int) -> float:
    """The floor heading (degrees) of grid direction ``d`` (0 right, 1 down, 2 left, 3 up)."""
    return float(math.degrees(math.atan2(DIRS[d][1], DIRS[d][0])) % 360.0)


def save_log(out_dir, run: FleetLiveRun | None, summary: dict, config: FleetLiveConfig) -> Path | None:
    """``fleet_log.json`` in ``out_dir`` (None: nowhere): summary, events, tracks, stage times, config."""
    if out_dir is None:
        return None
    p = write_log(out_dir, summary=summary, events=run.events if run else [], tracks=run.tracks if run else {},
                  timings_ms=run.timings if run else {}, config=asdict(config))
    assert p is not None
    final = p.with_name(LOG_NAME)
    p.replace(final)
    return final


# ----------------------------------------------------------------------------- one call: hardware or simulator
def sim_fleet_params(robot_ids, starts_cm, seed: int = 0, **faults) -> list:
    """SimParams of a simulated fleet: robot ``robot_ids[k]`` starting at ``starts_cm[k]`` (x, y cm,
    heading degrees), its hidden constants from ``seed + k``; ``faults`` (p_loss, p_corrupt,
    p_ack_loss, time_scale, ...) for every robot."""
    from .simrobot import SimParams

    if len(starts_cm) != len(robot_ids):
        raise ValueError(f"{len(robot_ids)} robots but {len(starts_cm)} start poses: one (x_cm, y_cm, heading_deg) per robot")
    return [SimParams(robot_id=int(r), seed=seed + k, x=float(s[0]), y=float(s[1]), heading=float(s[2]), **faults)
            for k, (r, s) in enumerate(zip(robot_ids, starts_cm))]


def run_fleet_live(port: str | None = None, camera=None, *, robot_ids=(1, 2, 3), targets: dict, net,
                   calibration: Calibration, detector=None, out_dir=None, sim=None, sim_camera: dict | None = None,
                   config: FleetLiveConfig | None = None, link_kw: dict | None = None, planner_kw: dict | None = None,
                   on_start=None) -> tuple[dict, FleetLiveRun | None, dict | None]:
    """One fleet run. ``port`` None starts the simulated fleet ``sim`` (a list of SimParams, see
    :func:`sim_fleet_params`; one process, one pty) and, with ``camera`` None, its simulated camera
    (:class:`hsp_lib.robot.fleet_camera.FleetSimCamera`, ``sim_camera`` its keyword arguments); the
    simulator is ended (by pid) on every exit path. ``camera``: an object with ``read()``/``close()``
    or a spec for :func:`hsp_lib.robot.camera.open_camera` (a real rig). ``targets``: robot -> cell.
    ``on_start(run, simulator process or None)`` is called before the run starts (fault injection).
    ``out_dir``'s ``fleet_log.json`` is removed first and written on every exit. Returns (summary,
    the run, the simulator's report or None)."""
    from ..vision.detector import load_detector
    from .camera import open_camera
    from .fleet_camera import FleetSimCamera
    from .simrobot import SimRobotProcess

    cfg = config or FleetLiveConfig()
    if out_dir is not None:
        (Path(out_dir) / LOG_NAME).unlink(missing_ok=True)
    ids = [int(r) for r in robot_ids]
    if port is not None and camera is None:
        raise ValueError(f"port {port}: a real fleet needs a real camera (the simulated camera sees only the simulated robots)")
    t0, run, proc, fleet, cam, report = time.monotonic(), None, None, None, None, None
    try:
        fp = FleetPlanner.from_network(net, 16, cfg.shape, **(planner_kw or {}))
        if port is None:
            if sim is None or [p.robot_id for p in sim] != ids:
                raise ValueError(f"simulated fleet: give one SimParams per robot {ids}, in that order")
            proc = SimRobotProcess(list(sim))        # its own temporary folder, removed when it ends
            port = proc.port
        fleet = Fleet(port, ids, **(link_kw or {}))
        if camera is None:
            assert proc is not None
            cam = FleetSimCamera(proc.pose_files, ids, **(sim_camera or {}))
        else:
            cam = open_camera(camera) if isinstance(camera, str) else camera
        truth = None
        if proc is not None:
            p = proc

            def truth():
                return {r: tuple(p.pose(k)[q] for q in ("x", "y", "heading")) for k, r in enumerate(ids)}
        run = FleetLiveRun(fleet, cam, detector or load_detector(), fp, targets, calibration, cfg, truth)
        if on_start is not None:
            on_start(run, proc)
        summary = run.run()
    except BaseException as e:
        error = f"{type(e).__name__}: {e}" if str(e) else type(e).__name__
        summary = run.summary() if run is not None else {
            "outcome": "failed", "error": error, "failed_robot": getattr(e, "robot_id", None), "robots": {},
            "steps": 0, "wall_s": round(time.monotonic() - t0, 3)}
        save_log(out_dir, run, summary, cfg)
        raise
    finally:
        if fleet is not None:
            fleet.close(stop=run is None or not run.stops)   # a run's own exit stopped every robot already
        if cam is not None:
            cam.close()
        if proc is not None:
            report = proc.stop()
            if run is not None:
                run.sim_report = report
    save_log(out_dir, run, summary, cfg)
    return summary, run, report
