# %% [markdown]
# # 09 Several robots at once (the paper's future work)
#
# The paper drives one robot and leaves several robots in one room to future work. Here three robots
# share one RF controller (one port, one radio channel; every frame carries its robot's id, session
# and sequence, so no command to one robot can move another) and one top-view camera. Each robot
# carries its radio id on its plate as a colour code; every frame gives each robot its identity, its
# position on the floor and its floor heading through notebook 06's floor calibration of the hidden
# real-rig camera (a code the lens stretches near the border is read again on the floor). A pose
# counts only when two frames agree on it.
#
# The trained HSP-DQN gives each robot its path to its own target (through the zone mapping, as in
# notebook 07); conflict-based search makes the paths conflict-free (never two robots on one cell,
# never a swap, never a robot entering a cell another has just left; a robot that must give way
# waits; docs/fleet.md). The steps run in lockstep: every robot gets its action, the host waits until
# the robots that moved report idle, measures and aligns every robot, and replans from the measured
# poses when one is not where the plan said. On any failure every robot is stopped by the broadcast
# emergency stop and each stop is confirmed from that robot's status.
#
# By default the robots are **simulated robots** behind one pty (started here, ended by its process
# id) with the radio faults named below, and the camera renders their true poses through notebook 06's
# hidden camera. Each robot's track is checked against the simulator's true positions, and a thread
# samples the true poses to find the closest two robots came.

# %% tags=["parameters"]
results_dir: str = ""                 # where figures, tables, metrics and the run log go (empty: the git-ignored results/scratch/; relative: from the repo root)
model_dir: str = "results/runs/16x16/hsp-dqn/seed0"  # the trained HSP-DQN (notebook 02)
calibration_file: str = "calibration/calibration.json"  # under results_dir, written by notebook 06 (with its floor section)
floor_camera_seed: int = 0            # the hidden camera's seed: notebook 06's (the camera it calibrated)
floor_tilt_max_deg: float = 8.0       # the hidden camera's tilt bound, degrees off vertical: notebook 06's
robot_ids: list[int] = [1, 2, 3]      # the robots' radio ids, which their plates carry (1..27)
sim_poses: list[float] = [45.0, 40.0, 200.0, 105.0, 110.0, 80.0, 170.0, 60.0, 300.0]  # starts: x cm, y cm, heading deg per robot
targets: list[int] = [5, 3, 0, 0, 1, 4]  # target cells: column, row per robot (the 7 x 5 grid of 30 cm plots)
sim_seed: int = 0                     # simulated robots' seed (robot k: sim_seed + k)
sim_time_scale: float = 5.0           # simulated seconds per wall second
p_loss: float = 0.1                   # simulated radio: probability a frame to a robot is lost
p_corrupt: float = 0.02               # simulated radio: probability a frame has a byte flipped
p_ack_loss: float = 0.1               # simulated radio: probability a robot's reply is lost
p_drop_frame: float = 0.05            # simulated camera: probability a frame is missing
p_black_frame: float = 0.02           # simulated camera: probability a frame is black

# %%
import matplotlib.pyplot as plt
import pandas as pd
import torch
from IPython.display import Image, display

from hsp_lib.kit.record import Recorder
from hsp_lib.rl.training import load_model
from hsp_lib.robot import fleet_liveplot, fleet_report
from hsp_lib.robot.calibration import Calibration
from hsp_lib.robot.fleet_camera import TruthMonitor
from hsp_lib.robot.fleet_live import check_fleet_log, run_fleet_live, sim_fleet_params
from hsp_lib.robot.floorsetup import live_floor
from hsp_lib.vision.rig import RIG

n = len(robot_ids)
if len(sim_poses) != 3 * n or len(targets) != 2 * n:
    raise ValueError(f"{n} robots: sim_poses needs {3 * n} numbers (x, y, heading each), targets {2 * n} (column, row each)")
torch.set_num_threads(1)
rec = Recorder("09_fleet", results_dir)
if not (rec.root / calibration_file).exists():
    raise FileNotFoundError(f"{rec.root / calibration_file}: no calibration there; run notebook 06 first with the same "
                            "results_dir (notebook 09 reads the calibration 06 writes)")
calibration, cam_model, reproj = live_floor(Calibration.load(rec.root / calibration_file), "floor", "hidden",
                                            floor_camera_seed, floor_tilt_max_deg, where=str(rec.root / calibration_file))
rec.metric("floor_reprojection_px", reproj)
net, _ = load_model(model_dir, size=16)
starts = [tuple(sim_poses[3 * k:3 * k + 3]) for k in range(n)]
goal = {r: (targets[2 * k], targets[2 * k + 1]) for k, r in enumerate(robot_ids)}
sim = sim_fleet_params(robot_ids, starts, sim_seed, time_scale=sim_time_scale, p_loss=p_loss, p_corrupt=p_corrupt,
                       p_ack_loss=p_ack_loss)
print(f"{n} robots {robot_ids}, targets {goal}; floor calibration {calibration.floor.source}, reprojection {reproj:.2f} px")

# %% [markdown]
# ## The run
# One call: the simulated fleet and its camera are started, the robots driven to their targets and
# every robot stopped; `fleet_log.json` (events, each robot's track, stage times) is written on every
# exit. The truth monitor reads the simulator's pose files only: the run never sees it.

# %%
monitor: dict = {}


def watch(run, proc):
    monitor["m"] = TruthMonitor(proc.pose_files).start()


try:
    summary, run, report = run_fleet_live(robot_ids=robot_ids, targets=goal, net=net, calibration=calibration, sim=sim,
                                          sim_camera={"camera_model": cam_model, "p_drop": p_drop_frame,
                                                      "p_black": p_black_frame, "seed": sim_seed},
                                          out_dir=rec.root / "fleet", on_start=watch)
finally:
    if "m" in monitor:
        monitor["m"].stop()
truth = monitor["m"]
rec.path("fleet/fleet_log.json")
log = check_fleet_log(run.events)
for r, s in summary["robots"].items():
    print(f"robot {r}: {'reached' if s['reached'] else 'NOT reached'} {tuple(s['target'])}, {s['actions']} actions, "
          f"{s['corrections']} corrections; plan: {', '.join(s['plan'])}")
print(f"{summary['outcome']} after {summary['steps']} steps, {summary['replans']} replans, {summary['wall_s']:.1f} s; "
      f"closest two robots came {truth.min_distance_cm:.1f} cm ({truth.samples} samples)")

# %% [markdown]
# ## Each robot's track
# The camera-measured poses (solid) and the simulator's true positions at the same moments (dotted),
# on the 30 cm plots of the floor; squares mark the starts, shaded plots the targets.

# %%
fig, ax = plt.subplots(figsize=(7, 5.5))
fleet_liveplot.plot_tracks(run, ax)
ax.set_title(f"{n} robots to their targets: {summary['outcome']}")
rec.figure(fig, "fig_fleet_tracks")
plt.show()
err = fleet_liveplot.track_errors(run)
gif = fleet_liveplot.write_gif(run, rec.path("figures/fleet_run.gif"))
rec.metric("animation_frames", len(run.frames))
display(Image(filename=str(gif)))

# %% [markdown]
# ## What the simulator saw
# Its own report, independent of the host: every executed command of every robot (a command executed
# twice would show as one session and sequence number twice), and the moves the host sent.

# %%
rows = []
for k, r in enumerate(robot_ids):
    rb = report["robots"][k]
    executed = [e for e in rb["executed"] if e["type"] == "M"]
    keys = [(e["session"], e["seq"]) for e in rb["executed"]]
    s = summary["robots"][str(r)]
    rows.append({"robot": r, "reached": s["reached"], "actions": s["actions"], "corrections": s["corrections"],
                 "moves_sent": log["moves"].get(str(r), 0), "moves_executed": len(executed),
                 "executed_twice": len(keys) - len(set(keys)), "blind_moves": log["blind_moves"].get(str(r), 0),
                 "track_err_mean_cm": err.get(r, float("nan")), "stop_confirmed": s["stop_confirmed"],
                 "last_command": rb["last_command"]})
table = pd.DataFrame(rows)
rec.table(table.round(2), "table_fleet_robots", floatfmt=".2f")
display(table)
rec.metric("simulated", True)
rec.metric("outcome", summary["outcome"])
rec.metric("robots", n)
rec.metric("reached", int(table.reached.sum()))
rec.metric("steps", summary["steps"])
rec.metric("replans", summary["replans"])
rec.metric("blind_moves", int(table.blind_moves.sum()))
rec.metric("executed_twice", int(table.executed_twice.sum()))
rec.metric("stops_confirmed", bool(table.stop_confirmed.all()))
rec.metric("min_distance_cm", truth.min_distance_cm)
rec.metric("collisions", truth.collisions)
rec.metric("robot_radius_cm", RIG.robot_radius_cm)
rec.metric("track_err_mean_cm", float(table.track_err_mean_cm.mean()))
rec.metric("step_s_mean", summary["step_s_mean"])
rec.metric("plans", {r: s["plan"] for r, s in summary["robots"].items()})

# %% [markdown]
# ## The checks
# Every robot on its target, no move to a robot without a fresh pose of it, no command executed
# twice, every move the host sent executed once, every robot's stop confirmed (its last command a
# stop), and no two plates ever touching.

# %%
assert summary["outcome"] == "reached" and table.reached.all()
assert table.blind_moves.sum() == 0 and table.executed_twice.sum() == 0
assert (table.moves_sent == table.moves_executed).all() and table.stop_confirmed.all()
assert (table.last_command == "S").all() and truth.collisions == 0 and truth.min_distance_cm > 2 * RIG.robot_radius_cm
assert table.track_err_mean_cm.max() < 3.0
# The paper beside the kit: this notebook's section of results/paper_vs_kit.md (the runner joins them).
rec.path("09_fleet/paper_vs_kit.md").write_text(fleet_report.fleet_section(table.round(2), rec.metrics))
rec.save()
