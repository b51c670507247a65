"""The live CLI driving a fleet: ``python -m hsp_lib.robot.live --robots 3`` (or ``--robots 1,4,7``).

Without ``--port`` it starts one simulated fleet (every robot behind one pty, as behind one RF
controller) and its simulated camera; with ``--port`` (and ``--camera``) it drives the robots behind
a real controller. Each robot's plate carries its radio id (1..27, the plate code's identities).
Exit status as the single-robot CLI: 0 every robot reached its target, 1 gave up, 2 failed (the
error on one line, naming the robot), 130 Ctrl-C, 143 SIGTERM; ``fleet_log.json`` is written in
every case.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path

from ..vision.identity import PLATE_CODE
from .calibration import Calibration
from .camera import CameraError
from .fleet_live import LOG_NAME, FleetLiveConfig, FleetPlanGaveUp, run_fleet_live, save_log, sim_fleet_params
from .floorsetup import DEFAULT_CALIBRATION, DEFAULT_MODEL, DEFAULT_OUT, live_floor
from .link import LinkError
from .session import PoseUnknown

DEFAULT_STARTS = ((45.0, 40.0, 200.0), (105.0, 110.0, 80.0), (170.0, 60.0, 300.0))
DEFAULT_TARGETS = ((5, 3), (0, 0), (1, 4))
EXIT_REACHED, EXIT_NOT_REACHED, EXIT_FAILED, EXIT_SIGINT, EXIT_SIGTERM = 0, 1, 2, 130, 143


class Terminated(BaseException):
    """SIGTERM arrived (raised in the main thread so the run stops every robot and writes its log)."""


def parse_robots(text: str) -> list[int]:
    """``"3"`` -> [1, 2, 3]; ``"1,4,7"`` -> those ids; ValueError naming ``--robots`` otherwise."""
    parts = [p.strip() for p in str(text).split(",") if p.strip()]
    try:
        vals = [int(p) for p in parts]
    except ValueError:
        raise ValueError(f"--robots {text}: a number of robots or a comma-separated list of robot ids") from None
    if len(vals) == 1 and "," not in str(text):
        n = vals[0]
        if not 1 <= n <= len(PLATE_CODE.identities):
            raise ValueError(f"--robots {text}: the number of robots must be 1..{len(PLATE_CODE.identities)}")
        return list(range(1, n + 1))
    bad = [v for v in vals if v not in PLATE_CODE.identities]
    if not vals or bad:
        raise ValueError(f"--robots {text}: robot {bad[0] if bad else '?'} is not a plate identity "
                         f"(ids {PLATE_CODE.identities[0]}..{PLATE_CODE.identities[-1]})")
    if len(set(vals)) != len(vals):
        raise ValueError(f"--robots {text}: a robot id is given twice")
    return vals


def parse_list(items: list[str] | None, n: int, width: int, what: str, default) -> list[tuple]:
    """``["x,y", "x,y", ...]`` -> n tuples of ``width`` numbers (``default`` when None and n <= its length)."""
    if items is None:
        if n > len(default):
            raise ValueError(f"{what}: no default for {n} robots (defaults for up to {len(default)}); give one per robot")
        return [tuple(d) for d in default[:n]]
    if len(items) != n:
        raise ValueError(f"{what} {' '.join(items)}: {len(items)} given for {n} robots, one per robot")
    out = []
    for k, it in enumerate(items):
        try:
            vals = tuple(float(v) for v in it.split(","))
        except ValueError:
            vals = ()
        if len(vals) != width:
            raise ValueError(f"{what}: entry {k + 1} {it!r} must be {width} comma-separated numbers")
        out.append(vals)
    return out


def describe(summary: dict, log: Path, gif: Path | None) -> str:
    lines = [f"fleet run: {summary['outcome']} after {summary['steps']} steps in {summary['wall_s']:.1f} s"
             + (f" ({summary['error']})" if summary.get("error") else "")]
    for r, s in summary["robots"].items():
        plan = ", ".join(s["plan"]) if s["plan"] else "(none)"
        lines.append(f"robot {r}: {'reached' if s['reached'] else 'not reached'} target {tuple(s['target'])} "
                     f"(at {tuple(s['cell']) if s['cell'] else '?'}), {s['actions']} actions, {s['corrections']} corrections, "
                     f"stop {'confirmed' if s['stop_confirmed'] else 'NOT confirmed'}; plan: {plan}")
    return "\n".join(lines + [f"log: {log}"] + ([f"animation: {gif}"] if gif else []))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hsp_lib.robot.live --robots N",
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter, description=__doc__.split("\n")[0])
    ap.add_argument("--robots", required=True, help="number of robots (ids 1..N) or a comma-separated list of ids")
    ap.add_argument("--port", help="serial port of the RF controller; none: the simulated fleet")
    ap.add_argument("--camera", help="camera of a real rig: device index, video file or URL; none: simulated")
    ap.add_argument("--targets", nargs="+", help="target cells, one 'x,y' per robot (default for up to 3 robots)")
    ap.add_argument("--sim-poses", nargs="+", help="simulated robots' starts, one 'x_cm,y_cm,deg' per robot")
    ap.add_argument("--model", default=str(DEFAULT_MODEL), help="run folder of the trained HSP-DQN")
    ap.add_argument("--calibration", default=str(DEFAULT_CALIBRATION), help="notebook 06's calibration file (with its floor section)")
    ap.add_argument("--out", default=str(DEFAULT_OUT / "fleet"), help="folder for fleet_log.json and the GIF")
    ap.add_argument("--sim-seed", type=int, default=0, help="simulated robots: seed of their hidden constants and noise")
    ap.add_argument("--sim-time-scale", type=float, default=5.0, help="simulated seconds per wall second")
    ap.add_argument("--floor-camera-seed", type=int, default=0, help="simulated hidden camera: notebook 06's floor_camera_seed")
    ap.add_argument("--floor-tilt-max-deg", type=float, default=8.0, help="simulated hidden camera: notebook 06's floor_tilt_max_deg")
    ap.add_argument("--animation", default="fleet_run.gif", help="GIF of the run under --out ('' for none)")
    ap.add_argument("--json", action="store_true", help="print the summary as one JSON line instead")
    a = ap.parse_args(argv)
    out = Path(a.out)
    cfg = FleetLiveConfig()

    def refuse(msg: str) -> int:
        save_log(out, None, {"outcome": "failed", "error": msg, "robots": {}, "steps": 0, "wall_s": 0.0}, cfg)
        print(f"fleet run failed: {msg} (log in {out / LOG_NAME})", file=sys.stderr)
        return EXIT_FAILED

    if a.animation:
        (out / a.animation).unlink(missing_ok=True)
    try:
        ids = parse_robots(a.robots)
        targets = {r: (int(t[0]), int(t[1])) for r, t in zip(ids, parse_list(a.targets, len(ids), 2, "--targets", DEFAULT_TARGETS))}
        starts = parse_list(a.sim_poses, len(ids), 3, "--sim-poses", DEFAULT_STARTS) if not a.port else None
    except ValueError as e:
        return refuse(str(e))
    if a.port and not a.camera:
        return refuse(f"--port {a.port} without --camera: real robots need a real camera (leave --port out for the simulator)")
    try:
        cal = Calibration.load(a.calibration)
    except FileNotFoundError:
        return refuse(f"--calibration {a.calibration}: no such file; run notebook 06_robot_calibration (it writes "
                      f"{DEFAULT_CALIBRATION})")
    except (OSError, ValueError) as e:
        return refuse(f"--calibration {a.calibration}: {e}")
    try:
        cal, model, _ = live_floor(cal, "floor", None if a.camera else "hidden", a.floor_camera_seed,
                                   a.floor_tilt_max_deg, where=f"--calibration {a.calibration}")
        from ..rl.training import load_model
        net, _ = load_model(a.model, size=16)
    except (OSError, ValueError) as e:
        return refuse(f"{type(e).__name__}: {e}")
    sim = sim_fleet_params(ids, starts, a.sim_seed, time_scale=a.sim_time_scale) if starts is not None else None
    signalled: list[int] = []

    def on_signal(signum, frame):
        if not signalled:
            signalled.append(signum)
            raise KeyboardInterrupt() if signum == signal.SIGINT else Terminated()

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    log = out.resolve() / LOG_NAME
    holder: dict = {}
    try:
        summary, run, _ = run_fleet_live(a.port, a.camera, robot_ids=ids, targets=targets, net=net, calibration=cal,
                                         out_dir=out, sim=sim, sim_camera={"camera_model": model}, config=cfg,
                                         on_start=lambda r, p: holder.setdefault("run", r))
    except KeyboardInterrupt:
        print(f"fleet run interrupted (Ctrl-C): every robot told to stop; log in {log}", file=sys.stderr)
        return EXIT_SIGINT
    except Terminated:
        print(f"fleet run terminated (SIGTERM): every robot told to stop; log in {log}", file=sys.stderr)
        return EXIT_SIGTERM
    except FleetPlanGaveUp as e:
        print(f"fleet run gave up: {e}; every robot stopped (log in {log})", file=sys.stderr)
        return EXIT_NOT_REACHED
    except (LinkError, PoseUnknown, CameraError, OSError, ValueError) as e:
        r = holder.get("run")
        stops = "" if r is None else "; stops: " + ", ".join(
            f"robot {k} {'confirmed' if v else 'NOT confirmed'}" for k, v in r.stops.items())
        print(f"fleet run failed: {e}{stops} (log in {log})", file=sys.stderr)
        return EXIT_FAILED
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    from .fleet_liveplot import write_gif
    gif = write_gif(run, out / a.animation) if a.animation and run is not None else None
    if a.json:
        print(json.dumps({k: summary[k] for k in ("outcome", "steps", "wall_s", "robots")}
                         | {"log": str(log), "animation": str(gif.resolve()) if gif else None}))
    else:
        print(describe(summary, log, gif.resolve() if gif else None))
    return EXIT_REACHED if summary["outcome"] == "reached" else EXIT_NOT_REACHED
