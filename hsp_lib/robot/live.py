"""The closed-loop live run of Section 5 (Figures 20-28, Table 11): camera -> pose -> plan -> radio -> robot.

``LiveRun(session, net, calibration).run()`` orchestrates library calls, nothing more:

1. :meth:`Session.observe <hsp_lib.robot.session.Session.observe>`: a frame through
   :func:`hsp_lib.vision.perception.perceive` (detector, heading, the 30 cm grid from the target by
   equations 2-4). The grid is fixed from this first frame on (the paper plots it once).
2. :func:`hsp_lib.vision.gridplot.correction`: the turn to the nearest grid direction (Figure 22),
   then the move onto the plot centre (Figure 23), re-measuring after every correction.
3. :func:`hsp_lib.rl.zones.to_virtual` (Figures 26-27): the real (cell, direction, target cell) becomes
   a state of the virtual 16x16 room with the goal in its corner; :mod:`hsp_lib.robot.planner` gives
   the plan from the trained HSP-DQN's Q-values (Figure 28).
4. For each action: :meth:`Session.move`, then :meth:`Session.settle` (robot idle and two frames
   agreeing), correct deviations back onto the grid, and replan from the state actually reached
   when the robot did not land where :func:`hsp_lib.robot.planner.expected_after` said, until the
   robot's plot is the target's.

Boxes on the floor (:mod:`hsp_lib.vision.boxes`): the first frame's boxes are found by colour and
their plots marked blocked (never the robot's or the target's own plot); every plan is then made
off them through the zone rotation (``planner`` ``guarded`` or ``repair``; ``greedy`` is refused),
with the network a pluggable :class:`hsp_lib.robot.planner.QSource`. A bump
(:class:`hsp_lib.robot.session.Bump`) fails the run like any fault: the robot is told to stop and the log says so.

Invariants the reliability bench checks from the event log: no move is sent unless the pose was
measured after the previous move (``PoseUnknown`` stops the run instead), and a stop is attempted
on every exit path. :func:`run_live` writes ``live_log.json`` (events, trajectory, last known pose,
outcome, error) to its output folder on every exit: a finished run, a failure mid-run (the port
vanishing), a failure while setting up (model, calibration, port, camera), Ctrl-C or SIGTERM.

Calibration (counts per cm and per degree, and the camera's floor calibration when the file has
one: then every pixel becomes a floor position through it) comes from notebook 06's file; see
:class:`Calibration`. :func:`live_floor` (:mod:`hsp_lib.robot.floorsetup`) picks what the run measures on (``grid_step``: ``floor``,
through the floor section, or ``box``, the paper's equation 2 with one px/cm scale) and the
simulated camera (notebook 06's hidden real-rig camera or the perfect one), refusing a floor
section that is not the simulated camera's.
The command line is :func:`main` (``python -m hsp_lib.robot.live --help``); with ``--robots`` it
drives a fleet (:mod:`hsp_lib.robot.fleet_cli`).
"""
from __future__ import annotations

import json
import math
import signal
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from ..vision import boxes as box_mod
from ..vision import perception
from ..vision.gridplot import GridPlot, correction, locate
from ..vision.rig import RIG
from . import planner
from .calibration import Calibration
from .camera import CameraError
from .floorsetup import DEFAULT_CALIBRATION, DEFAULT_MODEL, DEFAULT_OUT, FLOOR_MATCH_PX, GRID_STEPS, REPO, SIM_CAMERAS, live_floor
from .link import LinkError
from .planner import ACTION_NAMES, Room
from .session import SENDING, Bump, Observation, PoseUnknown, Session, SessionConfig, open_session, write_log

AREA = "area determination"
PLANNING = "path planning"
TABLE11_STAGES = ((perception.DETECTION, "object_detection"), (perception.PARCELING, "parceling"),
                  (perception.HEADING, "angle"), (AREA, "area_determination"), (PLANNING, "path_planning"),
                  (SENDING, "radio"))
"""Table 11's operations in the paper's order: (the name the run's ``timings`` use, the key in
``data/paper_results.json``'s ``table11_ms``)."""

LINEAR_MOVES = {"forward": "forward", "backward": "backward", "right": "strafe_right", "left": "strafe_left"}
SHIFTS = {"forward": lambda cm: (cm, 0.0), "backward": lambda cm: (-cm, 0.0), "right": lambda cm: (0.0, cm),
          "left": lambda cm: (0.0, -cm)}
"""What a linear correction of ``cm`` is meant to do, (forward, right) cm in the robot's frame."""

__all__ = ["ACTION_NAMES", "Bump", "DEFAULT_CALIBRATION", "DEFAULT_MODEL", "DEFAULT_OUT", "FLOOR_MATCH_PX", "GRID_STEPS",
           "LiveConfig", "LiveRun", "Observation", "PoseUnknown", "REPO", "SIM_CAMERAS", "TABLE11_STAGES", "check_log",
           "live_floor", "run_live", "main"]


@dataclass
class LiveConfig(SessionConfig):
    """How the live run behaves (with the session's measuring and moving settings); the paper profile."""
    size: int = 16                     # virtual room the policy was trained in
    turn_tolerance_deg: float = 4.0    # accept a heading within this of the grid direction
    position_tolerance_cm: float = 3.0  # accept a centre within this of the plot centre
    max_corrections: int = 6           # per alignment, before giving up
    max_actions: int = 60              # policy actions before giving up
    planner: str = "repair"            # "greedy" (argmax Q), "repair" (greedy unless it loops or leaves the grid) or
    #                                    "guarded" (greedy where valid, else the network under a BFS over free plots)
    start_retries: int = 48
    """Frames tried for each pose of the start (before the first move nothing is at stake, so the
    loop may wait longer for a frame it can accept: a hand or a cable over the robot, a dim room);
    later poses use ``perception_retries``."""
    detect_boxes: bool = True
    """Look for boxes (``box_spec``) in the first frame and plan off the plots they block."""
    box_spec: box_mod.BoxSpec = box_mod.BOX
    known_target_px: tuple | None = None
    """Where the target marker lies in the image (px), when the operator knows it: resolves look-alike
    green objects from the first frame on (None: the first accepted target detection is the known one)."""

    def __post_init__(self):
        super().__post_init__()
        planner.check_planner(self.planner)


class LiveRun:
    """One live run on an open :class:`~hsp_lib.robot.session.Session`."""

    def __init__(self, session: Session, net, calibration: Calibration, config: LiveConfig | None = None,
                 out_dir=None):
        self.session, self.net, self.cal = session, net, calibration
        self.cfg = config or LiveConfig()
        self.out_dir = Path(out_dir) if out_dir else None
        self.room = Room.of(self.cfg.size)
        self.source = planner.as_source(net)
        self.q = self.source.q_values(self.room, np.zeros((self.cfg.size, self.cfg.size), bool))
        self.blocked: list[tuple] = []                # (column, row) plots the camera found boxes on
        self.box_detection: box_mod.BoxDetection | None = None
        self.grid: GridPlot | None = None            # plotted by start() from the first frame
        self.first_frame: np.ndarray | None = None
        self.corrected_frame: np.ndarray | None = None
        self.target_center: tuple | None = None
        self.corrected_center: tuple | None = None
        self.start_cell: tuple | None = None
        self.plan: list[int] = []
        self.mapping: dict | None = None
        self.outcome = "not started"
        self.error: str | None = None

    # the session's records, as the figures and the notebook read them
    @property
    def events(self) -> list[dict]:
        return self.session.events

    @property
    def timings(self) -> dict[str, list]:
        return self.session.timings

    @property
    def trajectory(self) -> list[dict]:
        return self.session.trajectory

    @property
    def last(self) -> Observation | None:
        return self.session.last

    def coverage(self, shape=None) -> dict:
        """The planner from every situation a real grid of ``shape`` (default: this run's) presents."""
        return planner.coverage(self.room, self.q, shape or self.plotted.shape)

    @property
    def plotted(self) -> GridPlot:
        """The grid, once :meth:`start` has plotted it."""
        if self.grid is None:
            raise RuntimeError("the grid is plotted by start() from the first frame")
        return self.grid

    # ----------------------------------------------------------------------------- the stages
    def start(self):
        """Stage 1: the first frame with the target, the grid fixed from it. The target becomes the
        known one (it does not move during a run) only when two frames agree on where it is (within
        ``perception.KNOWN_TARGET_TOL_PX``; any two of the frames so far: a look-alike green object
        seen in between does not reset the count), or the operator gave it (``known_target_px``)."""
        self.session.sync()
        known = self.cfg.known_target_px
        given = known is not None
        if known is not None:
            self.session.known_target = tuple(float(v) for v in known)
        obs: Observation | None = None
        seen: list[tuple] = []
        for _ in range(self.cfg.perception_retries):
            obs = self.session.observe(retries=self.cfg.start_retries)
            if obs.perception is not None and obs.perception.grid is not None and obs.target is not None:
                if given or any(math.dist(t, obs.target) <= perception.KNOWN_TARGET_TOL_PX for t in seen):
                    break
                seen.append(obs.target)
                self.session.event("target_unconfirmed", x_px=round(obs.target[0], 1), y_px=round(obs.target[1], 1))
            else:
                self.session.event("target_not_found")
            obs = None
        if obs is None or obs.perception is None or obs.perception.grid is None:
            raise PoseUnknown("target not found (or not twice in the same place) in the first frames; "
                              "cannot plot the grid")
        self.session.known_target = obs.target
        g = self.grid = obs.perception.grid
        self.first_frame, self.target_center = obs.frame, obs.target
        self.session.event("grid", step_px=round(g.step_px, 2), shape=list(g.shape),
                           target_cell=list(g.target_cell), robot_cell=list(g.robot_cell))
        if self.cfg.detect_boxes and obs.frame is not None:
            det = self.box_detection = box_mod.detect(obs.frame, g, self.cfg.box_spec)
            own = {tuple(g.target_cell), tuple(g.robot_cell)}
            self.blocked = [c for c in det.blocked if c not in own]
            self.session.event("boxes", found=len(det.footprints_cm), blocked=[list(c) for c in self.blocked],
                               ignored=[list(c) for c in det.blocked if c in own],
                               footprints_cm=[[round(v, 1) for v in f] for f in det.footprints_cm])

    def align(self, cell=None) -> tuple[tuple, int, Observation]:
        """Turn to the nearest grid direction and move onto ``cell``'s centre (default: the nearest),
        re-measuring after each correction. Returns (cell, direction, observation)."""
        ses, c, g = self.session, self.cfg, self.plotted
        obs = ses.last if ses.pose_fresh and ses.last is not None else ses.observe(g)
        for i in range(c.max_corrections + 1):
            located = locate(g, obs.center, cell)
            fix = correction(located, obs.heading)
            cl, d, turn = located.robot_cell, fix.turn.direction, fix.turn.turn_deg
            off = math.hypot(fix.dx_cm, fix.dy_cm)
            if i == c.max_corrections:
                break
            if abs(turn) > c.turn_tolerance_deg:
                self.turn_by(turn, "rotation correction")
                obs = ses.settle(g)
                continue
            if off > c.position_tolerance_cm:
                mv, cm = max(fix.moves, key=lambda m: m[1])
                ses.move([LINEAR_MOVES[mv]], linear=self.counts(cm=cm), why="position correction",
                         shift_cm=SHIFTS[mv](cm), check_bump=False)   # within its plot; may end at the floor's edge
                obs = ses.settle(g)
                continue
            ses.event("aligned", cell=list(cl), direction=d, off_cm=round(off, 2), off_deg=round(turn, 2))
            return cl, d, obs
        ses.event("align_gave_up", cell=list(cl), off_cm=round(off, 2), off_deg=round(turn, 2))
        return cl, d, obs

    def counts(self, cm: float = 0.0, deg: float = 0.0) -> int:
        """Encoder counts of a linear move of ``cm`` or a turn of ``deg`` (the calibration), capped at 9999."""
        return min(int(round(abs(cm) * self.cal.counts_per_cm + abs(deg) * self.cal.counts_per_deg)), 9999)

    def turn_by(self, deg: float, why: str) -> bool:
        n = self.counts(deg=deg)
        if n == 0:
            return False
        self.session.move(["turn_right" if deg > 0 else "turn_left"], rotation=n, why=why, turn_deg=deg)
        return True

    def virtual(self, cell, direction, k: int | None = None) -> dict:
        """The zone mapping of the real (cell, direction); with ``k`` (the frame a queued plan was made
        in) the mapping through that quarter-turn, or the real grid's (``planner.GRID``, no state)."""
        t = time.perf_counter()
        g = self.plotted
        m = planner.zones.to_virtual(self.cfg.size, cell, direction, g.target_cell)
        if k == planner.GRID:
            m = {"zone": m["zone"], "k": planner.GRID, "state": None}
        elif k is not None and k != m["k"]:
            m = planner.frame_mapping(self.cfg.size, cell, direction, g.target_cell, k) or m
        self.session.timed(AREA, t)
        return m

    def plan_at(self, m: dict, cell, direction) -> tuple[dict, planner.Plan]:
        """The plan from mapping ``m`` (the zone's); with boxes, when it cannot reach the target, the
        other quarter-turns whose virtual room holds the robot, then the BFS on the real grid's free
        plots (:func:`hsp_lib.robot.planner.other_frames`, :func:`~hsp_lib.robot.planner.grid_plan`).
        Returns (the mapping the plan was made in, the plan)."""
        p = self.rollout(m["state"], m["k"])
        if p.reached or not self.blocked:
            return m, p
        g = self.plotted
        for m2 in planner.other_frames(self.cfg.size, cell, direction, g.target_cell):
            p2 = self.rollout(m2["state"], m2["k"])
            if p2.reached:
                return m2, p2
        t = time.perf_counter()
        acts = planner.grid_plan(g.shape, self.blocked, cell, direction, g.target_cell)
        self.session.timed(PLANNING, t)
        if acts is None:
            return m, p
        return {"zone": m["zone"], "k": planner.GRID, "state": None}, planner.Plan(acts, True, True, False)

    def rollout(self, vstate, k: int = 0) -> planner.Plan:
        """The plan from a virtual state seen through rotation ``k``, kept on the real grid; timed as
        Table 11's path planning (the network's forward pass plus the search)."""
        t = time.perf_counter()
        g = self.plotted
        allowed = planner.allowed_mask(self.room, k, g.target_cell, g.shape, self.blocked)
        self.q = self.source.q_values(self.room, planner.virtual_walls(self.room, allowed))
        p = planner.plan_from(self.room, self.q, vstate, k, g.target_cell, g.shape, self.cfg.planner, self.blocked)
        self.session.timed(PLANNING, t)
        return p

    def act(self, a: int):
        if ACTION_NAMES[a] == "forward":
            self.session.move(["forward"], linear=self.counts(cm=RIG.cell_cm), why="action", shift_cm=(RIG.cell_cm, 0.0))
        else:
            self.session.move([ACTION_NAMES[a]], rotation=self.counts(deg=90), why="action",
                              turn_deg=90.0 if ACTION_NAMES[a] == "turn_right" else -90.0)

    # ----------------------------------------------------------------------------- the run
    def run(self) -> dict:
        """The whole run; always attempts a stop and saves the log. Returns the summary."""
        ses = self.session
        try:
            self.start()
            cell, d, obs = self.align()
            self.corrected_frame, self.corrected_center, self.start_cell = obs.frame, obs.center, cell
            queue: list[int] = []
            plan_k: int | None = None            # the frame the queued actions were planned in
            n = 0
            g = self.plotted
            while cell != tuple(g.target_cell):
                if n >= self.cfg.max_actions:
                    self.outcome = "gave up: too many actions"
                    break
                m = self.virtual(cell, d, plan_k if queue else None)
                if not queue:                    # plan (again) from where the robot actually is
                    m, p = self.plan_at(m, cell, d)
                    plan_k = m["k"]
                    ses.event("plan", zone=m["zone"], k=m["k"], state=None if m["state"] is None else list(m["state"]),
                              plan=p.actions, reached_in_virtual=p.reached, repaired=p.repaired, cell=list(cell),
                              direction=d)
                    if self.mapping is None:
                        self.mapping = {**m, "real_cell": list(cell), "real_direction": d, "repaired": p.repaired}
                        self.plan = list(p.actions)
                    if not p.reached:
                        self.outcome = "gave up: the plan does not reach the goal"
                        break
                    queue = list(p.actions)
                a = queue.pop(0)
                exp = (planner.grid_after(cell, d, a) if m["k"] == planner.GRID
                       else planner.expected_after(self.room, m["state"], a, m["k"], g.target_cell))
                self.act(a)
                n += 1
                got = ses.settle(g).cell
                exp_cell = (exp[0], exp[1])
                if got != exp_cell:
                    ses.event("deviation", expected=list(exp_cell), got=list(got))
                    exp_cell, queue = got, []
                cell, d, obs = self.align(exp_cell)
                if d != exp[2]:
                    ses.event("deviation_direction", expected=exp[2], got=d)
                    queue = []
            else:
                self.outcome = "reached"
            return self.summary()
        except BaseException as e:
            self.error = f"{type(e).__name__}: {e}" if str(e) else type(e).__name__
            self.outcome = "failed"
            raise
        finally:
            ses.stop(self.outcome)
            self.save()

    def summary(self) -> dict:
        s = summarise(self.session, self.outcome, self.error, plan=self.plan, mapping=self.mapping, grid=self.grid)
        return {**s, "blocked": [list(c) for c in self.blocked], "bumps": self.session.bumps}

    def save(self) -> Path | None:
        return write_log(self.out_dir, summary=self.summary(), events=self.events, trajectory=self.trajectory,
                         timings_ms=self.timings, config=asdict(self.cfg), calibration=self.cal.as_dict())


def summarise(session: Session | None, outcome: str, error: str | None, *, plan=(), mapping=None, grid=None,
              wall_s: float | None = None) -> dict:
    """The summary a run's log starts with (``session`` None: the run failed before it had one)."""
    events = session.events if session is not None else []
    moves = [e for e in events if e["ev"] == "move"]
    last = session.last if session is not None else None
    return {"outcome": outcome, "error": error,
            "actions": sum(1 for e in moves if e["why"] == "action"),
            "corrections": sum(1 for e in moves if e["why"] != "action"),
            "plan": list(plan), "mapping": mapping,
            "deviations": sum(1 for e in events if e["ev"].startswith("deviation")),
            "frames_bad": sum(1 for e in events if e["ev"] == "frame_bad"),
            "link": session.link.stats.as_dict() if session is not None else None,
            "grid": None if grid is None else {"step_px": grid.step_px, "shape": list(grid.shape),
                                               "target_cell": list(grid.target_cell)},
            "last_pose": None if last is None else {"x_px": last.center[0], "y_px": last.center[1],
                                                    "heading": last.heading, "t": last.t},
            "wall_s": round(time.monotonic() - session.t0, 3) if session is not None else wall_s}


def check_log(events: list[dict]) -> dict:
    """Properties of a run's event log: ``blind_moves``, moves sent without a heading accepted (a
    measured ``pose``) since the previous move, and apart from them ``tracked_moves``, those made on a
    flagged tracked pose (``pose_tracked``: the last accepted pose plus the commanded moves);
    refusals, unconfirmed headings and frames whose perception raised (``perception_errors``: no
    answer from that frame); whether the last link action was a stop attempt."""
    blind, tracked, fresh = 0, 0, ""
    for e in events:
        if e["ev"] == "pose":
            fresh = "measured"
        elif e["ev"] == "pose_tracked":
            fresh = fresh or "tracked"
        elif e["ev"] == "move":
            if fresh == "tracked":
                tracked += 1
            elif fresh != "measured":
                blind += 1
            fresh = ""
    exits = [e for e in events if e["ev"] == "exit"]
    return {"blind_moves": blind, "tracked_moves": tracked,
            "refusals": sum(1 for e in events if e["ev"] == "heading_refused"),
            "unconfirmed": sum(1 for e in events if e["ev"] == "heading_unconfirmed"),
            "perception_errors": sum(1 for e in events if e["ev"] == "perception_error"),
            "exit_logged": bool(exits), "stop_acknowledged": bool(exits and exits[-1]["stop_acknowledged"])}


# ----------------------------------------------------------------------------- one call: hardware or simulator


def run_live(port: str | None = None, camera: str | None = None, *, model_dir=DEFAULT_MODEL, calibration=None,
             detector=None, out_dir=None, sim=None, target_cm=(150.0, 100.0), sim_camera: dict | None = None,
             config: LiveConfig | None = None, robot_id: int = 1, link_kw: dict | None = None,
             on_start=None, boxes=None) -> tuple[dict, LiveRun, dict | None]:
    """Run the live loop once. ``port`` None starts the simulated robot (``sim``: SimParams) and, with
    ``camera`` None, the simulated camera (target at ``target_cm``); both are ended (by pid) on every
    exit path. ``calibration``: a Calibration, a path to notebook 06's file, or None (Table 3, unit
    reading). ``on_start(run, simulator process or None)`` is called before the run starts (tests
use it to inject faults). ``out_dir``'s ``live_log.json`` is removed first and written on every exit, also when
    setting up fails. ``boxes``: (x, y) cm of boxes of ``config.box_spec`` on the simulated floor
    (the simulated robot bumps into them, the simulated camera draws them; checked by
    :func:`hsp_lib.vision.boxes.check_boxes`). Returns (summary, the LiveRun, the simulator's report or None)."""
    from ..rl.training import load_model

    cfg = config or LiveConfig()
    if out_dir is not None:
        (Path(out_dir) / "live_log.json").unlink(missing_ok=True)     # never leave an earlier run's log behind
    t0, run = time.monotonic(), None
    try:
        if isinstance(calibration, (str, Path)):
            calibration = Calibration.load(calibration)
        calibration = calibration or Calibration.table3("unit")
        if boxes:
            if port is not None:
                raise ValueError("boxes: only the simulated floor takes boxes; a real floor has its own")
            from .simrobot import SimParams
            sim = replace(sim or SimParams(robot_id=robot_id),
                          boxes=box_mod.to_json(box_mod.check_boxes(boxes, target_cm, None, cfg.box_spec), cfg.box_spec))
        net, _ = load_model(model_dir, size=cfg.size)
        with open_session(port, camera, detector=detector, sim=sim, target_cm=target_cm, sim_camera=sim_camera,
                          config=cfg, robot_id=robot_id, link_kw=link_kw, floor=calibration.floor,
                          workdir=None if out_dir is None else Path(out_dir) / "sim") as session:
            run = LiveRun(session, net, calibration, cfg, out_dir)
            if on_start is not None:
                on_start(run, session.sim)
            summary = run.run()
    except BaseException as e:
        if run is None:                  # failed while setting up: the log says so
            error = f"{type(e).__name__}: {e}" if str(e) else type(e).__name__
            write_log(out_dir, summary=summarise(None, "failed", error, wall_s=round(time.monotonic() - t0, 3)),
                      events=[{"t": round(time.monotonic() - t0, 4), "ev": "setup_failed", "error": error}],
                      trajectory=[], timings_ms={}, config=asdict(cfg),
                      calibration=calibration.as_dict() if isinstance(calibration, Calibration) else None)
        raise
    return summary, run, session.report


# ----------------------------------------------------------------------------- the command line
EXIT_REACHED, EXIT_NOT_REACHED, EXIT_FAILED, EXIT_SIGINT, EXIT_SIGTERM = 0, 1, 2, 130, 143


class Terminated(BaseException):
    """SIGTERM arrived (raised in the main thread so the run stops the robot and writes its log)."""


def _setup_failed(out, error: str, calibration=None) -> int:
    """The CLI's refusal before the run: the log says why, one line on stderr says it and where the log is."""
    write_log(out, summary=summarise(None, "failed", error, wall_s=0.0),
              events=[{"t": 0.0, "ev": "setup_failed", "error": error}], trajectory=[], timings_ms={}, config=None,
              calibration=calibration)
    print(f"live run failed: {error.split(': ', 1)[-1]} (log in {Path(out) / 'live_log.json'})", file=sys.stderr)
    return EXIT_FAILED


def _describe(summary: dict, log: Path, gif: Path | None) -> str:
    """What the CLI prints after a run: the outcome, the plan as action names, where the log and GIF are."""
    plan = ", ".join(ACTION_NAMES.get(a, str(a)) for a in summary["plan"]) or "(none)"
    return "\n".join([f"live run: {summary['outcome']} after {summary['actions']} actions and {summary['corrections']} "
                      f"corrections in {summary['wall_s']:.1f} s", f"plan: {plan}", f"log: {log}"]
                     + ([f"animation: {gif}"] if gif else []))


def main(argv=None) -> int:
    """``python -m hsp_lib.robot.live``. Exit status: 0 reached, 1 gave up, 2 failed (the error on one
    line), 130 interrupted by Ctrl-C, 143 by SIGTERM; the log is written in every case. Default paths are
    the repository's, whatever the current folder; the paths given are taken from the current folder."""
    import argparse

    args = sys.argv[1:] if argv is None else list(argv)
    if any(x == "--robots" or x.startswith("--robots=") for x in args):    # a fleet: hsp_lib.robot.fleet_cli
        from .fleet_cli import main as fleet_main
        return fleet_main(args)
    from .simrobot import SimParams
    ap = argparse.ArgumentParser(prog="python -m hsp_lib.robot.live", formatter_class=argparse.ArgumentDefaultsHelpFormatter,
                                 description="Drive the robot to its target from the top-view camera (Section 5). "
                                             "Without --port and --camera it runs on the simulated robot and camera. "
                                             "Exit status: 0 reached, 1 gave up, 2 failed, 130 Ctrl-C, 143 SIGTERM.")
    ap.add_argument("--port", help="serial port of the RF controller (e.g. /dev/ttyUSB0, socket://host:port); "
                                   "none: start the simulated robot")
    ap.add_argument("--camera", help="camera: device index, video file or RTSP/HTTP URL; none: simulated")
    ap.add_argument("--robot-id", type=int, default=1, help="the robot's radio id")
    ap.add_argument("--robots", help="drive a fleet instead: a number of robots (ids 1..N) or a list of ids, e.g. 1,4,7 "
                                     "(see --robots 3 --help)")
    ap.add_argument("--model", default=str(DEFAULT_MODEL), help="run folder of the trained HSP-DQN (model.pt + config.json)")
    ap.add_argument("--calibration", default=str(DEFAULT_CALIBRATION),
                    help="notebook 06's calibration file ('table3' for the paper's Table 3, unit reading)")
    ap.add_argument("--out", default=str(DEFAULT_OUT), help="folder for live_log.json and the GIF")
    ap.add_argument("--sim-seed", type=int, default=0, help="simulated robot: seed of its hidden constants and noise")
    ap.add_argument("--sim-pose", type=float, nargs=3, default=(45.0, 40.0, 200.0), metavar=("X_CM", "Y_CM", "DEG"),
                    help="simulated robot: start pose")
    ap.add_argument("--sim-target", type=float, nargs=2, default=(150.0, 100.0), metavar=("X_CM", "Y_CM"),
                    help="simulated camera: where the target lies")
    ap.add_argument("--sim-box", type=float, nargs=2, action="append", default=[], metavar=("X_CM", "Y_CM"),
                    help="simulated floor: a box there (repeat for more)")
    ap.add_argument("--sim-time-scale", type=float, default=1.0, help="simulated seconds per wall second")
    ap.add_argument("--grid-step", choices=("auto",) + GRID_STEPS, default="auto",
                    help="floor: cells and corrections in floor cm through the calibration's floor section; box: the "
                         "paper's equation 2 (step from the robot's box, one px/cm scale); auto: floor when the "
                         "calibration file has a floor section, else box")
    ap.add_argument("--sim-camera", choices=("auto",) + SIM_CAMERAS, default="auto",
                    help="simulated camera: hidden (notebook 06's hidden real-rig camera, --floor-camera-seed), perfect "
                         "(the ideal renders); auto: hidden when the calibration has a floor section, else perfect")
    ap.add_argument("--floor-camera-seed", type=int, default=0, help="simulated hidden camera: notebook 06's floor_camera_seed")
    ap.add_argument("--floor-tilt-max-deg", type=float, default=8.0,
                    help="simulated hidden camera: notebook 06's floor_tilt_max_deg")
    ap.add_argument("--animation", default="live_run.gif", help="GIF of the run under --out ('' for none)")
    ap.add_argument("--json", action="store_true", help="print the summary as one JSON line instead")
    a = ap.parse_args(argv)
    from .liveplot import FrameTape, write_animation
    tape = FrameTape()
    if a.animation:
        (Path(a.out) / a.animation).unlink(missing_ok=True)  # a failed run never leaves an earlier run's GIF
    if a.port and not a.camera:
        return _setup_failed(a.out, f"ValueError: --port {a.port} without --camera: a real robot needs a real camera "
                                    "(--camera: a device index, video file or RTSP/HTTP URL); the simulated camera "
                                    "sees only the simulated robot (leave --port out for both)")
    cal = Calibration.table3("unit") if a.calibration == "table3" else a.calibration
    try:
        loaded = cal if isinstance(cal, Calibration) else Calibration.load(cal)
    except FileNotFoundError:
        return _setup_failed(a.out, f"FileNotFoundError: --calibration {a.calibration}: no such file; run notebook "
                                    f"06_robot_calibration (it writes {DEFAULT_CALIBRATION}) or use --calibration table3 "
                                    "(the paper's Table 3, unit reading)")
    except (OSError, ValueError) as e:
        return _setup_failed(a.out, f"{type(e).__name__}: --calibration: {e}")
    step = a.grid_step if a.grid_step != "auto" else ("floor" if loaded.floor is not None else "box")
    kind = None if a.camera else (a.sim_camera if a.sim_camera != "auto" else
                                  ("hidden" if loaded.floor is not None else "perfect"))
    try:
        cal, model, _ = live_floor(loaded, step, kind, a.floor_camera_seed, a.floor_tilt_max_deg, where=str(a.calibration))
    except ValueError as e:
        return _setup_failed(a.out, f"ValueError: {e}", loaded.as_dict())
    sim_camera = None if a.camera else {"camera_model": model}
    sim = SimParams(robot_id=a.robot_id, seed=a.sim_seed, x=a.sim_pose[0], y=a.sim_pose[1], heading=a.sim_pose[2],
                    time_scale=a.sim_time_scale)
    log = Path(a.out) / "live_log.json"
    signalled: list[int] = []

    def on_signal(signum, frame):
        if not signalled:                # the first one stops the run; later ones must not cut the stop short
            signalled.append(signum)
            raise KeyboardInterrupt() if signum == signal.SIGINT else Terminated()

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        summary, _run, _report = run_live(a.port, a.camera, model_dir=a.model, calibration=cal, out_dir=a.out, sim=sim,
                                          target_cm=tuple(a.sim_target), robot_id=a.robot_id, sim_camera=sim_camera,
                                          on_start=tape.attach, boxes=[tuple(b) for b in a.sim_box])
    except KeyboardInterrupt:
        print(f"live run interrupted (Ctrl-C): robot told to stop; log and last known pose in {log}", file=sys.stderr)
        return EXIT_SIGINT
    except Terminated:
        print(f"live run terminated (SIGTERM): robot told to stop; log and last known pose in {log}", file=sys.stderr)
        return EXIT_SIGTERM
    except (LinkError, PoseUnknown, Bump, CameraError, OSError, ValueError) as e:
        gif = write_animation(tape, Path(a.out) / a.animation) if a.animation and tape.run is not None else None
        print(f"live run failed: {e} (log and last known pose in {log}"
              + (f", what the camera saw in {gif}" if gif else "") + ")", file=sys.stderr)
        return EXIT_FAILED
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    gif = write_animation(tape, Path(a.out) / a.animation) if a.animation else None
    if a.json:
        print(json.dumps({k: summary[k] for k in ("outcome", "actions", "corrections", "wall_s")}
                         | {"plan": [ACTION_NAMES.get(x, x) for x in summary["plan"]], "log": str(log.resolve()),
                            "animation": str(gif) if gif else None}))
    else:
        print(_describe(summary, log.resolve(), gif.resolve() if gif else None))
    return EXIT_REACHED if summary["outcome"] == "reached" else EXIT_NOT_REACHED


if __name__ == "__main__":
    raise SystemExit(main())
