"""The closed-loop live run of Section 5 (Figures 20-28, Table 11): camera -> pose -> plan -> radio -> robot.

``LiveRun(link, camera, detector, net, calibration).run()``:

1. Frame, detect robot and target, measure the heading, plot the 30 cm grid from the target
   (equations 2-4). The grid is fixed from this first frame on (the paper plots it once).
2. Correct the rotation to the nearest grid direction (Figure 22), then the position onto the
   nearest plot centre (Figure 23), re-measuring after every correction.
3. Zone mapping (Figures 26-27): the real (cell, direction, target cell) becomes a state of the
   virtual 16x16 room with the goal in its corner; the trained HSP-DQN's greedy policy gives the
   plan (Figure 28).
4. For each action: send it, wait until the robot reports idle *and* two frames agree on its pose,
   re-detect, correct deviations back onto the grid, and take the next action from the policy at
   the state actually reached (so a slipped move is replanned, not ignored), until the robot's
   plot is the target's.

Invariants the reliability bench checks from the event log: no move is sent unless the pose was
measured after the previous move (``PoseUnknown`` stops the run instead), and a stop is attempted
on every exit path. Every run writes ``live_log.json`` (events, trajectory, last known pose,
outcome, error) to its output folder, also when the port vanishes mid-run.

Calibration (counts per cm and per degree) comes from notebook 06's file; see :class:`Calibration`.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from ..rl import gridworld as gw
from ..rl import zones
from ..vision.frames import check_frame
from ..vision.gridplot import GridPlot, plot_grid
from ..vision.heading import METHODS, angle_error
from ..vision.scene import ROBOT_DIAMETER_CM
from .calibration import Calibration
from .camera import CameraError
from .link import LinkError, RobotLink

ACTION_NAMES = {0: "turn_left", 1: "turn_right", 2: "forward"}      # minigrid's left, right, forward


class PoseUnknown(RuntimeError):
    """The camera gave no usable pose within the retries: the run stops rather than move blind."""


@dataclass
class LiveConfig:
    """How the live run behaves; the defaults are the paper profile."""
    size: int = 16                     # virtual room the policy was trained in
    heading_method: str = "robust"     # "robust" or "paper" (Figure 21 as printed)
    pwm: int = 255                     # Figure 15
    standby_ms: int = 250              # Figure 15
    turn_tolerance_deg: float = 4.0    # accept a heading within this of the grid direction
    position_tolerance_cm: float = 3.0  # accept a centre within this of the plot centre
    max_corrections: int = 6           # per alignment, before giving up
    max_actions: int = 60              # policy actions before giving up
    planner: str = "repair"            # "greedy" (argmax Q) or "repair" (greedy unless it loops or leaves the grid); see search
    perception_retries: int = 12       # frames tried before the pose counts as unknown
    settle_cm: float = 0.6             # two frames within this (and settle_deg) = the robot has stopped
    settle_deg: float = 1.5
    max_settle_frames: int = 12
    idle_timeout_s: float = 30.0


@dataclass
class Observation:
    t: float
    center: tuple
    box: tuple
    heading: float
    target: tuple | None
    frame: np.ndarray = field(repr=False, default=None)


class LiveRun:
    def __init__(self, link: RobotLink, camera, detector, net, calibration: Calibration,
                 config: LiveConfig | None = None, out_dir=None, truth=None):
        self.link, self.camera, self.detector, self.net = link, camera, detector, net
        self.cal = calibration
        self.cfg = config or LiveConfig()
        if self.cfg.heading_method not in METHODS:
            raise ValueError(f"heading_method must be one of {sorted(METHODS)}, got {self.cfg.heading_method!r}")
        if self.cfg.planner not in ("greedy", "repair"):
            raise ValueError(f"planner must be 'greedy' or 'repair', got {self.cfg.planner!r}")
        self.out_dir = Path(out_dir) if out_dir else None
        self.truth = truth                   # callable -> true pose dict (simulator only; for the trajectory figure)
        self.events: list[dict] = []
        self.timings: dict[str, list] = {}
        self.trajectory: list[dict] = []
        self.grid: GridPlot | None = None
        self.last: Observation | None = None
        self.first_frame = None
        self.pose_fresh = False
        self.plan: list[int] = []
        self.mapping: dict | None = None
        self.outcome = "not started"
        self.error = None
        self.t0 = time.monotonic()
        self.actions = None
        if net is not None:                  # None: a run that only moves and measures (calibration)
            with torch.no_grad():
                q = net.q_states(torch.from_numpy(gw.start_states(self.cfg.size)))
            self.actions = q.argmax(1).numpy()
        self.nxt, self.goal = gw.transition_table(self.cfg.size)
        self.states = gw.start_states(self.cfg.size)

    # ----------------------------------------------------------------------------- bookkeeping
    def _ev(self, ev: str, **kw):
        self.events.append({"t": round(time.monotonic() - self.t0, 4), "ev": ev, **kw})

    def _time(self, stage: str, t0: float):
        self.timings.setdefault(stage, []).append((time.perf_counter() - t0) * 1000)

    # ----------------------------------------------------------------------------- perception
    def observe(self) -> Observation:
        """A fresh pose of the robot (and the target, when seen); PoseUnknown after the retries."""
        reasons = []
        for _attempt in range(self.cfg.perception_retries):
            try:
                frame = self.camera.read()
                check_frame(frame)
            except (CameraError, ValueError) as e:
                reasons.append(str(e).split(":")[0][:60])
                self._ev("frame_bad", reason=str(e)[:120])
                continue
            t = time.perf_counter()
            det = self.detector.detect(frame, check=False)
            self._time("object detection", t)
            if det.robot is None:
                reasons.append("robot not found")
                self._ev("robot_not_found", notes=det.notes[:2])
                continue
            t = time.perf_counter()
            hd = METHODS[self.cfg.heading_method](frame, det.robot.box)
            self._time("heading of the robot", t)
            if not hd.found:
                reasons.append("heading not found")
                self._ev("heading_not_found", reason=hd.reason)
                continue
            obs = Observation(time.monotonic() - self.t0, det.robot.center, det.robot.box, hd.heading,
                              det.target.center if det.target is not None else None, frame)
            self.last, self.pose_fresh = obs, True
            rec = {"t": round(obs.t, 3), "x_px": obs.center[0], "y_px": obs.center[1], "heading": obs.heading}
            if self.truth is not None:
                tp = self.truth()
                rec.update(true_x_cm=tp["x"], true_y_cm=tp["y"], true_heading=tp["heading"])
            self.trajectory.append(rec)
            self._ev("pose", x_px=round(obs.center[0], 1), y_px=round(obs.center[1], 1),
                     heading=round(obs.heading, 2), cell=self.cell_of(obs.center) if self.grid else None)
            return obs
        self.pose_fresh = False
        raise PoseUnknown(f"no usable robot pose in {self.cfg.perception_retries} frames "
                          f"({'; '.join(sorted(set(reasons)))}); not moving blind")

    def cell_of(self, center) -> tuple[int, int]:
        g = self.grid
        c = int(np.argmin(np.abs(g.xs - center[0])))
        r = int(np.argmin(np.abs(g.ys - center[1])))
        return c, r

    def centre_of(self, cell) -> tuple[float, float]:
        return float(self.grid.xs[cell[0]]), float(self.grid.ys[cell[1]])

    # ----------------------------------------------------------------------------- motion
    def _send(self, moves, linear=0, rotation=0, why=""):
        if not self.pose_fresh:
            raise PoseUnknown("internal: a move was about to be sent without a fresh pose")
        self.pose_fresh = False
        t = time.perf_counter()
        r = self.link.move(moves, linear=linear, rotation=rotation, standby_ms=self.cfg.standby_ms, pwm=self.cfg.pwm)
        self._time("sending the motion signal", t)
        self._ev("move", seq=r.seq, moves=list(moves), linear=int(linear), rotation=int(rotation), why=why,
                 ack=r.payload)

    def settle(self) -> Observation:
        """Wait until the robot says it is idle and two consecutive frames agree on its pose."""
        self.link.wait_idle(timeout_s=self.cfg.idle_timeout_s)
        prev = self.observe()
        for _ in range(self.cfg.max_settle_frames):
            cur = self.observe()
            ppc = self.grid.px_per_cm if self.grid is not None else \
                max(cur.box[2] - cur.box[0], cur.box[3] - cur.box[1]) / ROBOT_DIAMETER_CM
            moved = math.hypot(cur.center[0] - prev.center[0], cur.center[1] - prev.center[1]) / ppc
            if moved <= self.cfg.settle_cm and angle_error(cur.heading, prev.heading) <= self.cfg.settle_deg:
                return cur
            prev = cur
        self._ev("not_settled")
        return prev

    def turn_by(self, deg: float, why: str):
        counts = int(round(abs(deg) * self.cal.counts_per_deg))
        if counts == 0:
            return False
        self._send(["turn_right" if deg > 0 else "turn_left"], rotation=min(counts, 9999), why=why)
        return True

    def align(self, cell=None, direction=None) -> tuple[tuple, int, Observation]:
        """Turn to ``direction`` (default: the nearest) and move onto ``cell``'s centre (default: the
        nearest), re-measuring after each correction. Returns (cell, direction, observation)."""
        obs = self.last if self.pose_fresh else self.observe()
        c = self.cfg
        for i in range(c.max_corrections + 1):
            d = direction if direction is not None else int(np.floor((obs.heading % 360 + 45) / 90)) % 4
            turn = (d * 90.0 - obs.heading + 180.0) % 360.0 - 180.0
            cl = cell if cell is not None else self.cell_of(obs.center)
            cx, cy = self.centre_of(cl)
            dx = (cx - obs.center[0]) / self.grid.px_per_cm
            dy = (cy - obs.center[1]) / self.grid.px_per_cm
            if i == c.max_corrections:
                break
            if abs(turn) > c.turn_tolerance_deg:
                self.turn_by(turn, "rotation correction")
                obs = self.settle()
                continue
            if math.hypot(dx, dy) > c.position_tolerance_cm:
                t = math.radians(obs.heading)          # the robot's own frame
                fwd = dx * math.cos(t) + dy * math.sin(t)
                right = -dx * math.sin(t) + dy * math.cos(t)
                if abs(fwd) >= abs(right):
                    mv, cm = ("forward" if fwd > 0 else "backward"), abs(fwd)
                else:
                    mv, cm = ("strafe_right" if right > 0 else "strafe_left"), abs(right)
                self._send([mv], linear=min(int(round(cm * self.cal.counts_per_cm)), 9999), why="position correction")
                obs = self.settle()
                continue
            self._ev("aligned", cell=list(cl), direction=d, off_cm=round(math.hypot(dx, dy), 2),
                     off_deg=round(turn, 2))
            return cl, d, obs
        self._ev("align_gave_up", cell=list(cl), off_cm=round(math.hypot(dx, dy), 2), off_deg=round(turn, 2))
        return cl, d, obs

    # ----------------------------------------------------------------------------- planning
    def virtual(self, cell, direction) -> dict:
        t = time.perf_counter()
        m = zones.to_virtual(self.cfg.size, cell, direction, self.grid.target_cell)
        self._time("area determination", t)
        return m

    def q_all(self) -> np.ndarray:
        """Q-values of every virtual state: one forward pass of the network (780 states, about 2 ms)."""
        with torch.no_grad():
            return self.net.q_states(torch.from_numpy(self.states)).numpy()

    def inside_mask(self, k: int, target_cell=None, shape=None) -> np.ndarray:
        """Which virtual states, seen through the zone rotation ``k``, lie on a plot of the real grid.

        The virtual room (14 x 14 cells) is larger than the arena (7 x 5 plots at the paper's camera),
        so a plan that is fine in the virtual room can walk off the real floor into the arena's wall."""
        tc = self.grid.target_cell if target_cell is None else target_cell
        cols, rows = self.grid.shape if shape is None else shape
        gx, gy = gw.goal_cell(self.cfg.size)
        dx, dy = self.states[:, 0] - gx, self.states[:, 1] - gy
        for _ in range((-k) % 4):
            dx, dy = -dy, dx
        rx, ry = tc[0] + dx, tc[1] + dy
        return (rx >= 0) & (rx < cols) & (ry >= 0) & (ry < rows)

    def search(self, s0: int, q: np.ndarray, inside: np.ndarray) -> tuple[list[int], bool, bool, bool]:
        """Plan from virtual state index ``s0``: (actions, reaches the goal, repaired, greedy was valid).

        The greedy plan (argmax Q every step, as the paper describes) is valid if it reaches the goal
        without revisiting a state (a loop, or a bump into a virtual wall) and without leaving the real
        grid. ``planner = "greedy"`` returns it whatever it does. ``planner = "repair"`` returns it when
        valid; otherwise it keeps the greedy order but skips any action that would revisit a state of
        the path or leave the real grid, taking the next-best action by Q there and backing up when a
        state has none left (a depth-first search ordered by the network's Q-values). It reaches the
        goal whenever the real grid connects the robot to it."""
        greedy, s, reached = [], s0, False
        while len(greedy) < gw.MAX_STEPS:
            a = int(np.argmax(q[s]))
            greedy.append(a)
            if self.goal[s, a]:
                reached = True
                break
            s = int(self.nxt[s, a])
        valid = reached
        s, seen = s0, {s0}
        for a in greedy[:-1]:                    # the states it passes through before the goal
            s = int(self.nxt[s, a])
            if s in seen or not inside[s]:
                valid = False
                break
            seen.add(s)
        if self.cfg.planner == "greedy" or valid:
            return greedy, reached, False, valid
        order = np.argsort(-q, axis=1)
        path, acts, tried, on_path = [s0], [], {}, {s0}
        for _ in range(20 * len(self.states)):
            s = path[-1]
            a = next((int(x) for x in order[s] if int(x) not in tried.setdefault(s, set())), None)
            if a is None:                        # dead end: back up one state
                on_path.discard(path.pop())
                if not path:
                    break
                acts.pop()
                continue
            tried[s].add(a)
            if self.goal[s, a]:
                return acts + [a], True, True, False
            s2 = int(self.nxt[s, a])
            if s2 in on_path or not inside[s2]:
                continue
            path.append(s2)
            on_path.add(s2)
            acts.append(a)
        return acts, False, True, False

    def rollout(self, vstate, k: int = 0) -> tuple[list[int], bool, bool]:
        """The HSP-DQN plan from a virtual state seen through rotation ``k``: (actions, reaches, repaired).
        Timed as Table 11's path planning: the network's forward pass plus the search."""
        t = time.perf_counter()
        q = self.q_all()
        inside = self.inside_mask(k) if self.grid is not None else np.ones(len(self.states), bool)
        s0 = int(gw.state_index(self.cfg.size, np.array([vstate]))[0])
        plan, reached, repaired, _ = self.search(s0, q, inside)
        self._time("path planning", t)
        return plan, reached, repaired

    def coverage(self, shape) -> dict:
        """Both planners from every situation a real grid of ``shape`` (columns, rows) can present: every
        target plot, every other robot plot, every direction."""
        cols, rows = shape
        q = self.q_all()
        masks, n, greedy_ok, repair_ok, lengths = {}, 0, 0, 0, []
        keep = self.cfg.planner
        self.cfg.planner = "repair"
        try:
            for tc in np.ndindex(cols, rows):
                for rc in np.ndindex(cols, rows):
                    if rc == tc:
                        continue
                    for d in range(4):
                        m = zones.to_virtual(self.cfg.size, rc, d, tc)
                        key = (m["k"], tc)
                        if key not in masks:
                            masks[key] = self.inside_mask(m["k"], tc, shape)
                        s0 = int(gw.state_index(self.cfg.size, np.array([m["state"]]))[0])
                        plan, ok, _, valid = self.search(s0, q, masks[key])
                        n += 1
                        greedy_ok += int(valid)
                        repair_ok += int(ok)
                        lengths.append(len(plan))
        finally:
            self.cfg.planner = keep
        return {"situations": n, "greedy_valid": greedy_ok, "repair_reaches": repair_ok,
                "mean_plan_length": float(np.mean(lengths)) if lengths else 0.0}

    def expected_after(self, vstate, a: int, k: int) -> tuple[int, int, int]:
        """The real (cell x, cell y, direction) the robot should reach by action ``a`` from ``vstate``."""
        s = int(gw.state_index(self.cfg.size, np.array([vstate]))[0])
        if self.goal[s, a]:
            return (*self.grid.target_cell, (vstate[2] - k) % 4)
        return zones.to_real(self.cfg.size, tuple(int(v) for v in self.states[int(self.nxt[s, a])]), k,
                             self.grid.target_cell)

    # ----------------------------------------------------------------------------- the run
    def start(self):
        """Stages 1-2: first frame, grid, corrections onto the start plot."""
        self.link.sync()
        obs = None
        for _ in range(self.cfg.perception_retries):
            obs = self.observe()
            if obs.target is not None:
                break
            self._ev("target_not_found")
        if obs is None or obs.target is None:
            raise PoseUnknown("target not found in the first frames; cannot plot the grid")
        t = time.perf_counter()
        self.grid = plot_grid(obs.box, obs.center, obs.target)
        self._time("parceling the environment", t)
        self.first_frame = obs.frame
        self.target_center = obs.target
        self._ev("grid", step_px=round(self.grid.step_px, 2), shape=list(self.grid.shape),
                 target_cell=list(self.grid.target_cell), robot_cell=list(self.cell_of(obs.center)))

    def run(self) -> dict:
        """The whole run; always attempts a stop and saves the log. Returns the summary."""
        try:
            self.start()
            cell, d, obs = self.align()
            self.corrected_frame, self.corrected_center, self.start_cell = obs.frame, obs.center, cell
            queue, n = [], 0
            while cell != tuple(self.grid.target_cell):
                if n >= self.cfg.max_actions:
                    self.outcome = "gave up: too many actions"
                    break
                m = self.virtual(cell, d)
                if not queue:                    # plan (again) from where the robot actually is
                    plan, reached, repaired = self.rollout(m["state"], m["k"])
                    self._ev("plan", zone=m["zone"], k=m["k"], state=list(m["state"]), plan=plan,
                             reached_in_virtual=reached, repaired=repaired, cell=list(cell), direction=d)
                    if self.mapping is None:
                        self.mapping = {**m, "real_cell": list(cell), "real_direction": d, "repaired": repaired}
                        self.plan = list(plan)
                    if not reached:
                        self.outcome = "gave up: the plan does not reach the goal"
                        break
                    queue = list(plan)
                a = queue.pop(0)
                exp = self.expected_after(m["state"], a, m["k"])
                if ACTION_NAMES[a] == "forward":
                    self._send(["forward"], linear=int(round(30 * self.cal.counts_per_cm)), why="action")
                else:
                    self._send([ACTION_NAMES[a]], rotation=int(round(90 * self.cal.counts_per_deg)), why="action")
                n += 1
                self.settle()
                exp_cell = (exp[0], exp[1])
                got = self.cell_of(self.last.center)
                if got != exp_cell:
                    self._ev("deviation", expected=list(exp_cell), got=list(got))
                    exp_cell, queue = got, []
                cell, d, obs = self.align(exp_cell, None)
                if d != exp[2]:
                    self._ev("deviation_direction", expected=exp[2], got=d)
                    queue = []
            else:
                self.outcome = "reached"
            return self.summary()
        except BaseException as e:
            self.error = f"{type(e).__name__}: {e}"
            self.outcome = "failed"
            raise
        finally:
            stopped = self.link.close()
            self._ev("exit", stop_acknowledged=stopped, outcome=self.outcome)
            self.save()

    def summary(self) -> dict:
        moves = [e for e in self.events if e["ev"] == "move"]
        return {"outcome": self.outcome, "error": self.error,
                "actions": sum(1 for e in moves if e["why"] == "action"),
                "corrections": sum(1 for e in moves if e["why"] != "action"),
                "plan": self.plan, "mapping": self.mapping,
                "deviations": sum(1 for e in self.events if e["ev"].startswith("deviation")),
                "frames_bad": sum(1 for e in self.events if e["ev"] == "frame_bad"),
                "link": self.link.stats.as_dict(),
                "grid": None if self.grid is None else {"step_px": self.grid.step_px, "shape": list(self.grid.shape),
                                                        "target_cell": list(self.grid.target_cell)},
                "last_pose": None if self.last is None else {"x_px": self.last.center[0], "y_px": self.last.center[1],
                                                             "heading": self.last.heading, "t": self.last.t},
                "wall_s": round(time.monotonic() - self.t0, 3)}

    def save(self):
        if self.out_dir is None:
            return None
        self.out_dir.mkdir(parents=True, exist_ok=True)
        p = self.out_dir / "live_log.json"
        p.write_text(json.dumps({"summary": self.summary(), "events": self.events, "trajectory": self.trajectory,
                                 "timings_ms": self.timings, "config": asdict(self.cfg),
                                 "calibration": asdict(self.cal)}, indent=1, default=float) + "\n")
        return p


def check_log(events: list[dict]) -> dict:
    """Properties of a run's event log: moves sent without a pose measured since the previous move,
    and whether the last link action was a stop attempt."""
    blind, fresh = 0, False
    for e in events:
        if e["ev"] == "pose":
            fresh = True
        elif e["ev"] == "move":
            if not fresh:
                blind += 1
            fresh = False
    exits = [e for e in events if e["ev"] == "exit"]
    return {"blind_moves": blind, "exit_logged": bool(exits),
            "stop_acknowledged": bool(exits and exits[-1]["stop_acknowledged"])}


# ----------------------------------------------------------------------------- one call: hardware or simulator
DEFAULT_MODEL = Path(__file__).resolve().parents[2] / "results" / "runs" / "16x16" / "hsp-dqn" / "seed0"


def run_live(port: str | None = None, camera: str | None = None, *, model_dir=DEFAULT_MODEL, calibration=None,
             detector=None, out_dir=None, sim=None, target_cm=(150.0, 100.0), sim_camera: dict | None = None,
             config: LiveConfig | None = None, robot_id: int = 1, link_kw: dict | None = None,
             on_start=None) -> tuple[dict, LiveRun, dict | None]:
    """Run the live loop once. ``port`` None starts the simulated robot (``sim``: SimParams) and, with
    ``camera`` None, the simulated camera (target at ``target_cm``); both are ended (by pid) on every
    exit path. ``calibration``: a Calibration, a path to notebook 06's file, or None (Table 3, unit
    reading). Returns (summary, the LiveRun, the simulator's report or None)."""
    from ..rl.training import load_model
    from ..vision.detector import load_detector
    from .camera import SimCamera, open_camera
    from .simrobot import SimParams, SimRobotProcess

    if isinstance(calibration, (str, Path)):
        calibration = Calibration.load(calibration)
    calibration = calibration or Calibration.table3("unit")
    cfg = config or LiveConfig()
    net, mcfg = load_model(model_dir, size=cfg.size)
    detector = detector or load_detector()
    proc = None
    if port is None:
        proc = SimRobotProcess(sim or SimParams(robot_id=robot_id), workdir=None if out_dir is None else Path(out_dir) / "sim")
        port = proc.port
    try:
        if camera is None and proc is None:
            raise ValueError("a real robot (--port) needs a real camera (--camera): the simulated camera "
                             "can only see the simulated robot")
        link = RobotLink(port, robot_id, **(link_kw or {}))      # the port first: its error names it
        try:
            cam = SimCamera(proc.pose_file, target_cm, **(sim_camera or {})) if camera is None else open_camera(camera)
        except BaseException:
            link.close()
            raise
        run = LiveRun(link, cam, detector, net, calibration, cfg, out_dir, truth=proc.pose if proc else None)
        if on_start is not None:
            on_start(run, proc)
        try:
            summary = run.run()
        finally:
            cam.close()
    finally:
        report = proc.stop() if proc is not None else None
    return summary, run, report


def main(argv=None):
    import argparse
    import sys
    ap = argparse.ArgumentParser(prog="python -m hsp_lib.robot.live",
                                 description="Drive the robot to its target from the top-view camera (Section 5). "
                                             "Without --port and --camera it runs on the simulated robot and camera.")
    ap.add_argument("--port", help="serial port of the RF controller (e.g. /dev/ttyUSB0, socket://host:port); "
                                   "default: start the simulated robot")
    ap.add_argument("--camera", help="camera: device index, video file or RTSP/HTTP URL; default: simulated")
    ap.add_argument("--robot-id", type=int, default=1)
    ap.add_argument("--model", default=str(DEFAULT_MODEL), help="run folder of the trained HSP-DQN (model.pt + config.json)")
    ap.add_argument("--calibration", default="results/calibration/calibration.json",
                    help="notebook 06's calibration file ('table3' for the paper's Table 3, unit reading)")
    ap.add_argument("--out", default="results/live/cli", help="folder for live_log.json")
    ap.add_argument("--sim-seed", type=int, default=0)
    ap.add_argument("--sim-pose", type=float, nargs=3, default=(45.0, 40.0, 200.0), metavar=("X_CM", "Y_CM", "DEG"))
    ap.add_argument("--sim-target", type=float, nargs=2, default=(150.0, 100.0), metavar=("X_CM", "Y_CM"))
    ap.add_argument("--sim-time-scale", type=float, default=1.0, help="simulated seconds per wall second")
    ap.add_argument("--animation", default="live_run.gif", help="GIF of the run under --out ('' for none)")
    a = ap.parse_args(argv)
    from .liveplot import FrameTape, write_animation
    from .simrobot import SimParams
    tape = FrameTape()
    cal = Calibration.table3("unit") if a.calibration == "table3" else a.calibration
    sim = SimParams(robot_id=a.robot_id, seed=a.sim_seed, x=a.sim_pose[0], y=a.sim_pose[1], heading=a.sim_pose[2],
                    time_scale=a.sim_time_scale)
    try:
        summary, run, report = run_live(a.port, a.camera, model_dir=a.model, calibration=cal, out_dir=a.out, sim=sim,
                                        target_cm=tuple(a.sim_target), robot_id=a.robot_id, on_start=tape.attach)
    except (LinkError, PoseUnknown, CameraError, FileNotFoundError, ValueError) as e:
        gif = write_animation(tape, Path(a.out) / a.animation) if a.animation and tape.run is not None else None
        print(f"live run failed: {e}\n(log and last known pose in {a.out}/live_log.json"
              + (f", what the camera saw in {gif}" if gif else "") + ")", file=sys.stderr)
        return 2
    gif = write_animation(tape, Path(a.out) / a.animation) if a.animation else None
    print(json.dumps({k: summary[k] for k in ("outcome", "actions", "corrections", "plan", "wall_s")}
                     | {"animation": str(gif) if gif else None}))
    return 0 if summary["outcome"] == "reached" else 1


if __name__ == "__main__":
    raise SystemExit(main())
