# %% [markdown]
# # 02 · Training DQN and HSP-DQN (paper Section 3, Tables 1, 2, 5-8, Figures 6-9)
#
# Both algorithms share one network (Table 5: 512-256-64-3, ReLU, RMSprop lr 0.00025, rho 0.95,
# eps 0.01, MSE) and Table 6's hyperparameters (memory 2000, minibatch 64, epsilon 1.0 x 0.9995 down to
# 0.001, 50 steps, 8000 episodes on 16x16 and 3000 on 8x8; when epsilon decays is open: see below).
# They differ only in where
# each episode starts:
#
# * **DQN**: uniformly among all start states (780 on 16x16, 140 on 8x8);
# * **HSP-DQN**: inside a square region at the goal corner that grows on a fixed schedule (Table 7 for
#   16x16; Figure 6's three stages for 8x8). When a level opens, epsilon is raised to 0.8 and episodes
#   alternate between the newly opened ring and the region already trained;
# * **HSP-gated** (beyond the paper): the same levels, but the next opens when the rolling success rate
#   on the current level reaches a threshold, instead of at fixed episodes.
#
# ## What the paper leaves open, and what this kit chose
# The paper does not state the discount factor, whether a target network is used, when updates start,
# how often they happen, how a minibatch's errors are combined, or whether a timeout bootstraps. Each is
# a named field of `DQNConfig` (the table below is generated from its docstrings) and a parameter of
# this notebook; the `paper` profile uses the values shown. The reasoning:
#
# * Table 6 (memory 2000, epsilon decay 0.9995, MSE, RMSprop) matches the widely copied Keras DQN
#   template: gamma 0.95, no target network, a timeout treated as terminal. The paper profile takes these.
# * Table 8 gives 331,681 steps in 8.3 hours on an RTX 2070: about 90 ms per environment step, far more
#   than one minibatch update costs; it fits the template's 64 separate `fit` calls per step (one per
#   sampled transition). That literal reading is `loss_reduction = "keras_per_sample"` (tested against a
#   reference loop; 20-30x the cost of a batched update). Its cheap batched counterpart is `keras_batched`:
#   the same per-sample Keras mse losses (squared error over the 3 outputs / 3) summed into one update, a
#   third of `sum`'s. With RMSprop's epsilon of 0.01 the scale of an update is not normalised away:
#   `bench/train_throughput.py` measures one environment step's weight change differing by 40-65% between
#   `keras_batched` and the literal reading, and notebook 08's study trains both: on 8x8 over the first
#   1000 episodes the two lie about as far from the paper's blocks as two runs of one reading lie apart
#   (notebook 08's short-stage comparison). **The paper profile uses `keras_batched`** (the study's
#   reading (g)) by a rule (`PROFILE_READING`): the profile takes the reading the study's verdict names
#   closest to the paper's training curves over both sizes. The table after this cell computes those
#   distances from the study's runs. The rule was written after 16x16 results were in, so the choice is
#   post hoc, and the distance intervals of (g) and of (f) overlap (`sum` with per-update decay, the
#   profile's loss until then). The distance does not single (g) out; it is one defensible reading.
#   (`results/paper_vs_kit.md` has the numbers). When that rule and each reading entered the code, and
#   which study runs (16x16 ones included) were already committed then, is notebook 08's provenance table
#   (`study_provenance`, read from git). `bench/open_choices.py` measures four combinations of
#   `loss_reduction` and `target_update` on 8x8 DQN (greedy success from all 140 starts after 500 episodes):
#   the `mean` variants, with or without a target network, learn far more slowly than Table 1 shows.
# * One update per environment step once the memory holds a minibatch.
# * When epsilon decays (`eps_decay_per`). Tables 1 and 2 print epsilon as decayed once per episode
#   (1 > e > 0.779 over episodes 1-500, that is 0.9995^500), but their step counts need an agent that is
#   nearly greedy early: 8x8 DQN takes 4,127 steps over episodes 501-1000 at 99.8% success, while
#   per-episode decay leaves epsilon at 0.6-0.78 there. The Keras template multiplies epsilon by 0.9995
#   inside `replay()`, after every update. The paper profile decays it **per update**: notebook 08's study
#   trains both (readings (f) and (a), 10 seeds of each algorithm on 8x8) and measures (f) far closer to
#   the paper's training curves (its distance table, in `results/paper_vs_kit.md`). Until that study the
#   profile decayed per episode; the study keeps that reading, (a), as its baseline on both sizes.
#
# Speed: the observation of the empty room is a constant grid except for the agent's cell, so the
# kit computes the first layer from the agent's cell alone (`hsp_lib.rl.popnet`); it is the same
# network and the tests prove values and gradients equal to the dense forward pass. The runs of one
# grid size train as a population in one process (each member bit-identical to a lone run). Runs are a sweep
# on Ray (`hsp_lib.rl.sweep`): a local Ray with `workers` CPUs started inside this notebook, or the
# cluster at `ray_address`; one torch thread per task.

# %% tags=["parameters"]
results_dir: str = ""         # where figures, tables, metrics and the runs go (empty: the git-ignored results/scratch/; relative: from the repo root)
sizes: list[int] = [8, 16]  # grid sizes to train on
algorithms: list[str] = ["dqn", "hsp-dqn", "hsp-gated"]  # which algorithms to train
episodes_8: int = 3000  # training episodes on 8x8 (paper: 3000)
episodes_16: int = 8000  # training episodes on 16x16 (paper: 8000)
skip_runs: list[str] = []  # size/algorithm pairs left out, e.g. "16x16/hsp-gated"
seeds: list[int] = [0]  # one run per seed; tables give mean and 95% bootstrap CI over seeds when more than one
gamma: float = 0.95  # discount factor (open in the paper)
target_update: int = 0  # updates between target-network syncs; 0 means no target network (open)
bootstrap_timeout: bool = False  # bootstrap the last transition of a timed-out episode (open)
learning_starts: int = 64  # transitions in memory before updates begin (open)
eps_decay_per: str = "update"  # when epsilon decays: "update" (the Keras template's replay(); the study's closest reading) or "episode" (as Tables 1-2 print it) (open)
loss_reduction: str = "keras_batched"  # sum, mean, keras_batched or keras_per_sample (the literal Keras template) (open)
gate_threshold: float = 0.9  # hsp-gated: rolling success rate that opens the next level
gate_window: int = 100  # hsp-gated: episodes in the rolling window
workers: int = 2  # CPUs the sweep asks Ray for (local Ray: its size; on a cluster: the most used at once)
ray_address: str = ""  # a Ray cluster (host:port) to train on; empty: RAY_ADDRESS, else a local Ray
checkpoint_every: int = 500  # episodes between resumable checkpoints
resume: bool = True  # continue runs from their checkpoints if present

# %%
import shutil
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from hsp_lib.kit.provenance import machine
from hsp_lib.kit.record import Recorder
from hsp_lib.kit.style import ALGORITHM_COLORS
from hsp_lib.rl import curriculum, sweep
from hsp_lib.rl import evaluation as ev
from hsp_lib.rl.agent import DQNConfig, fields_doc
from hsp_lib.rl.rundir import run_name
from hsp_lib.rl.runs import algos_for, block_summary

rec = Recorder("02_training", results_dir)
runs_root = Path(rec.root) / "runs"
episodes = {8: episodes_8, 16: episodes_16}
runs_of = {size: algos_for(size, algorithms, skip_runs) for size in sizes}

configs = {
    run_name(size, algo, seed): DQNConfig(
        size=size, algorithm=algo, n_episodes=episodes[size], seed=seed, gamma=gamma,
        target_update=target_update, loss_reduction=loss_reduction, bootstrap_timeout=bootstrap_timeout, learning_starts=learning_starts,
        eps_decay_per=eps_decay_per,
        gate_threshold=gate_threshold, gate_window=gate_window, checkpoint_every=checkpoint_every)
    for size in sizes for algo in runs_of[size] for seed in seeds
}
if not resume:
    for name in configs:
        shutil.rmtree(runs_root / name, ignore_errors=True)

# %% [markdown]
# ## The configuration (Tables 5 and 6 plus the open choices)

# %%
docs = fields_doc()
example = next(iter(configs.values())).to_dict()
choice_table = pd.DataFrame([{"field": k, "value": str(v), "meaning": docs.get(k, "")} for k, v in example.items()])
rec.table(choice_table, "dqn_config")
choice_table


# %% [markdown]
# The study's distances behind the profile's reading: per reading with runs on both sizes, the mean of
# its 8x8 and 16x16 distances from the paper's training blocks (points; conservative interval), computed
# here from the study's committed runs (`results/study/runs`; none in a scratch folder).

# %%
from hsp_lib.rl import study

study_runs_root = rec.root / "study" / "runs"
if study_runs_root.exists():
    splan = study.StudyPlan()
    sruns = {**study.stage_runs(splan, "8x8"), **study.finished_runs(splan, "16x16", list(study.READINGS), study_runs_root)}
    both = study.overall_distance(study.distance_table(study.collect(sruns, study_runs_root), n_boot=2000))
    rec.table(both, "profile_reading_distances")
    print(both.to_string(index=False))
else:
    print(f"{study_runs_root}: no study runs here, no distances")

# %% [markdown]
# ## Figures 6 and 8: the start regions per level

# %%
for size in sizes:
    sched = curriculum.PAPER_SCHEDULES[size]
    fig, axes = plt.subplots(1, len(sched), figsize=(2.6 * len(sched), 2.8))
    for i, (ax, lv) in enumerate(zip(np.atleast_1d(axes), sched)):
        img = curriculum.region_mask(size, lv.side).astype(float)
        if i:
            img += curriculum.region_mask(size, sched[i - 1].side)  # already trained: darker
        img[size - 2, size - 2] = 3
        end = sched[i + 1].start_episode - 1 if i + 1 < len(sched) else episodes[size]
        ax.imshow(img, cmap="Greens", vmin=0, vmax=3)
        ax.set_title(f"episodes {lv.start_episode}-{end}\n{lv.side}x{lv.side} region", fontsize=9)
        ax.axis("off")
    fig.suptitle(f"HSP-DQN start regions, {size}x{size} (light: new ring, dark: trained region)")
    rec.figure(fig, f"fig{6 if size == 8 else 8}_hsp_regions_{size}x{size}")

# %% [markdown]
# ## Training
# Each run writes `runs/<size>/<algorithm>/seed<k>/` (config, per-episode log, checkpoint, model). A run
# interrupted mid-way resumes from its last checkpoint when this notebook is run again; finished runs
# are not trained again. `runs/sweep.csv` (and `.md`) has one row per run: greedy success from all
# start states, path length over the optimum, steps, wall time.

# %%
t0 = time.perf_counter()
swept = sweep.run(configs, runs_root, address=ray_address or None, cpus=workers)
summaries = swept.summaries
train_wall = time.perf_counter() - t0
for f in ("sweep.csv", "sweep.md"):
    rec.path(f"runs/{f}")
# A finished run's log is read from `log.csv.gz`, which the trainer writes when the run ends and git keeps;
# the plain `log.csv` is git-ignored, so a fresh clone has only the compressed one.
logs = {name: pd.read_csv(runs_root / name / "log.csv.gz") for name in configs}
for name in configs:
    for f in ("config.json", "log.csv.gz", "model.pt", "summary.json"):
        rec.path(f"runs/{name}/{f}")
print(f"trained {len(configs)} runs in {train_wall / 60:.1f} min wall")

# %% [markdown]
# ## Figures 7 and 9: reward per episode

# %%
colors = ALGORITHM_COLORS  # one colour per algorithm in every figure (hsp_lib.kit.style)
for size in sizes:
    fig, axes = plt.subplots(len(runs_of[size]), 1, figsize=(11, 2.6 * len(runs_of[size])), sharex=True, squeeze=False)
    for ax, algo in zip(axes[:, 0], runs_of[size]):
        for i, seed in enumerate(seeds):
            log = logs[run_name(size, algo, seed)]
            window = max(1, min(100, len(log) // 5))  # the paper's 100, shorter for a short (smoke) run
            ax.scatter(log.episode, log.reward, s=1, alpha=0.25, color=colors[algo], label="episodes" if i == 0 else None)
            ax.plot(log.episode, log.reward.rolling(window, min_periods=1).mean(), lw=0.9,
                    color=plt.cm.Greys(0.55 + 0.45 * i / max(1, len(seeds) - 1)), label=f"seed {seed}: {window}-episode mean")
        ax.set_ylabel("reward"); ax.set_ylim(-0.02, 1.3); ax.set_yticks([0, 0.25, 0.5, 0.75, 1.0])
        ax.set_title(f"{algo}, {size}x{size}", fontsize=10)
        ax.legend(loc="upper right", fontsize=7, ncol=min(4, len(seeds) + 1), markerscale=6)  # above reward 1
        if algo == "hsp-gated" and "hsp-dqn" in runs_of[size] and all(
                logs[run_name(size, algo, s)].drop(columns="wall_s").equals(logs[run_name(size, "hsp-dqn", s)].drop(columns="wall_s"))
                for s in seeds):
            note = "identical to HSP-DQN: in runs this short the success gate changed nothing"
            ax.text(0.01, 0.96, note, transform=ax.transAxes, fontsize=8, va="top")
            print(f"{size}x{size} hsp-gated: {note}")
    axes[-1, 0].set_xlabel("episode")
    rec.figure(fig, f"fig{7 if size == 8 else 9}_rewards_{size}x{size}")

# %% [markdown]
# ## Tables 1 and 2: per episode block
# Blocks as the paper prints them (1-500, 501-1000, then thousands). With several seeds each cell is the
# mean with a 95% bootstrap interval over seeds.

# %%
block_metrics = {}
for size in sizes:
    parts = []
    for algo in runs_of[size]:
        per_seed = [ev.block_table(logs[run_name(size, algo, s)], ev.paper_blocks(episodes[size])) for s in seeds]
        t, rates = block_summary(per_seed)
        t.insert(0, "algorithm", algo)
        parts.append(t)
        totals = [int(logs[run_name(size, algo, s)].steps.sum()) for s in seeds]
        block_metrics[run_name(size, algo)] = {
            "success_rate_pct_per_block": rates,
            "total_steps": float(np.mean(totals)),
            "avg_steps_per_episode": float(np.mean(totals) / episodes[size]),
            "final_epsilon": float(np.mean([summaries[run_name(size, algo, s)]["final_epsilon"] for s in seeds])),
        }
    table = pd.concat(parts, ignore_index=True)
    rec.table(table, f"table{1 if size == 8 else 2}_blocks_{size}x{size}")
    print(f"{size}x{size}"); print(table.to_string(index=False))
rec.metric("blocks", block_metrics)

# %% [markdown]
# ## Table 8: training cost
# Wall time per run as the run measured it (runs share the machine's cores: two at a time).

# %%
mach = machine()
rows = []
for name, s in summaries.items():
    size, algo, seed = name.split("/")
    rows.append({"grid": size, "algorithm": algo, "seed": seed, "episodes": s["episodes"], "total_steps": s["env_steps"],
                 "updates": s["updates"], "training_minutes": round(s["wall_s"] / 60, 2),
                 "ms_per_step": round(1000 * s["wall_s"] / max(1, s["env_steps"]), 2)})
table8 = pd.DataFrame(rows).sort_values(["grid", "algorithm", "seed"])
table8["machine"] = f"{mach['cpu']}, {mach['cores']} cores, CPU only"
rec.table(table8, "table8_training_time")
rec.metric("runs", {n: s for n, s in summaries.items()})
rec.metric("notebook_training_wall_s", round(train_wall, 1))
rec.metric("machine", mach)
table8

# %%
for size in sizes:
    for algo in runs_of[size]:
        assert block_metrics[run_name(size, algo)]["total_steps"] > 0
rec.save()
