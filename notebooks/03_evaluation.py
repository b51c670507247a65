# %% [markdown]
# # 03 · Evaluation from every start state (paper Section 6, Table 9, Figure 29; Section 5.4)
#
# Each trained network is run greedily (no exploration) from every start state: 780 on 16x16, 140 on
# 8x8. The paper reports for 16x16 that DQN succeeds from 442 starts (56.67%) and HSP-DQN from 764
# (97.95%), and that HSP-DQN's path is shorter than DQN's from 70.1% of the starts. The kit also
# compares every path with the breadth-first-search optimum, the physical limit.
#
# The evaluation runs the network once on all states and rolls the episodes out on the numpy twin
# (the tests check it against the minigrid env with the dense network, start by start).
#
# **Goal anywhere (Section 5.4).** The agent only knows a goal in the bottom-right corner; the zone
# mapping (`hsp_lib.rl.zones`) rotates any real (robot cell, direction, goal cell) into that frame. It is
# checked here on every goal cell x every robot state, 196 x 780 = 152,880 conditions on 16x16, by
# executing the mapped plan in a real minigrid room with the goal placed there.

# %% tags=["parameters"]
results_dir: str = ""         # where figures, tables and metrics go; the runs are read from <results_dir>/runs (empty: the git-ignored results/scratch/; relative: from the repo root)
sizes: list[int] = [8, 16]  # grid sizes to evaluate
algorithms: list[str] = ["dqn", "hsp-dqn", "hsp-gated"]  # algorithms to evaluate (as trained by notebook 02)
seeds: list[int] = [0]  # seeds of the runs to evaluate
skip_runs: list[str] = []  # size/algorithm pairs notebook 02 left out, e.g. "16x16/hsp-gated"
zone_goals: int = 196  # goal cells used in the goal-anywhere check (196: all of 16x16)
study_root: str = ""  # the study's run folders whose runs of the paper profile's reading give Tables 1, 2, 8 and 9 over seeds (empty: <results_dir>/study/runs; missing folder: no such tables)

# %%
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from IPython.display import Markdown, display

from hsp_lib.kit.record import Recorder
from hsp_lib.kit.style import ALGORITHM_COLORS, outcome_cmap
from hsp_lib.rl import evaluation as ev
from hsp_lib.rl import gridworld as gw
from hsp_lib.rl import report as rl_report
from hsp_lib.rl import zones
from hsp_lib.rl.rundir import grid_name, run_name
from hsp_lib.rl.runs import algos_for, success_summary
from hsp_lib.rl.training import load_model

rec = Recorder("03_evaluation", results_dir)
runs_root = rec.root / "runs"
runs_of = {size: algos_for(size, algorithms, skip_runs) for size in (8, 16)}

# %% [markdown]
# ## Greedy evaluation and Table 9

# %%
results, eval_ms = {}, {}
for size in sizes:
    for algo in runs_of[size]:
        for seed in seeds:
            name = run_name(size, algo, seed)
            net, cfg = load_model(runs_root / name, size=size)
            t0 = time.perf_counter()
            results[name] = ev.evaluate(net, size)
            eval_ms[name] = round(1000 * (time.perf_counter() - t0), 1)
            results[name].to_csv(rec.path(f"tables/eval_per_start_{name.replace('/', '_')}.csv"), index=False)
rec.metric("eval_ms_per_checkpoint", eval_ms)

summary = []
for size in sizes:
    for algo in runs_of[size]:
        per = [results[run_name(size, algo, s)] for s in seeds]
        row = success_summary(per)
        summary.append({"grid": grid_name(size), "algorithm": algo,
                        **{k: row[k] for k in ("succeeded", "failed", "success_rate_pct", "path_over_optimal", "starts")}})
        rec.metric(f"success_rate_pct/{run_name(size, algo)}", row["success_rate_mean"])
        rec.metric(f"path_over_optimal/{run_name(size, algo)}", row["path_over_optimal_mean"])
table9 = pd.DataFrame(summary)
rec.table(table9, "table9_success")
table9

# %% [markdown]
# ## Figure 29: success and path length per start state (16x16 when trained, else 8x8)

# %%
size = 16 if 16 in sizes else sizes[0]
seed = seeds[0]
algos = runs_of[size]
fig, axes = plt.subplots(len(algos), 4, figsize=(11, 2.9 * len(algos)), squeeze=False)
for r, algo in enumerate(algos):
    df = results[run_name(size, algo, seed)]
    for d in range(4):
        img = np.full((size - 2, size - 2), np.nan)
        part = df[df["dir"] == d]
        img[part.y - 1, part.x - 1] = part.success.astype(float)
        ax = axes[r, d]
        ax.imshow(img, cmap=outcome_cmap(), vmin=0, vmax=1)
        ax.plot(size - 3, size - 3, "s", color="gold", ms=6)
        ax.set_title(f"{algo}, facing {gw.DIR_NAMES[d]}", fontsize=9); ax.axis("off")
fig.suptitle(f"Figure 29(a): greedy success per start state, {size}x{size} (blue: reaches the goal, orange: fails)")
rec.figure(fig, "fig29a_success_per_start")

fig, ax = plt.subplots(figsize=(12, 4))
order = np.argsort(results[run_name(size, algos[0], seed)]["optimal"].to_numpy(), kind="stable")
for algo in algos:
    df = results[run_name(size, algo, seed)]
    ax.plot(df["steps"].to_numpy()[order], lw=0.8, color=ALGORITHM_COLORS.get(algo), label=algo)
ax.plot(results[run_name(size, algos[0], seed)]["optimal"].to_numpy()[order], "k", lw=1.5, label="BFS optimum")
ax.set_xlabel("start state (sorted by optimal length)"); ax.set_ylabel("path length (50 = failed)")
ax.set_title("Figure 29(b): path length per start state"); ax.legend()
rec.figure(fig, "fig29b_path_length")

# %% [markdown]
# ## Path lengths: HSP-DQN against DQN and against the optimum
# A failure counts as the 50-step limit, as in the paper's Figure 29(b).

# %%
comparisons = {}
if "dqn" in algorithms and "hsp-dqn" in algorithms:
    for size in sizes:
        comps = [ev.path_comparison(results[run_name(size, "dqn", s)], results[run_name(size, "hsp-dqn", s)]) for s in seeds]
        # mean over seeds; a ratio over the optimum is undefined (nan) for a policy that solves no start:
        # averaged over the seeds where it is defined, null in the metrics where it is defined for none
        comparisons[grid_name(size)] = {k: ev.mean_defined([c[k] for c in comps]) for k in comps[0]}
    comp_table = pd.DataFrame([{"grid": g, **c} for g, c in comparisons.items()]).rename(
        columns={"b_shorter_pct": "hsp_shorter_pct", "a_shorter_pct": "dqn_shorter_pct",
                 "a_over_optimal": "dqn_over_optimal", "b_over_optimal": "hsp_over_optimal"})
    rec.table(comp_table, "path_comparison")
    rec.metric("path_comparison", comparisons)
    display(comp_table)

# %% [markdown]
# ## Goal anywhere: the zone mapping on 196 x 780 conditions

# %%
zone_result = None
zone_name = next((run_name(16, a, seeds[0]) for a in ("hsp-dqn", "hsp-gated", "dqn") if a in runs_of[16] and 16 in sizes), None)
if zone_name:
    net, _ = load_model(runs_root / zone_name, size=16)
    table = ev.greedy_actions(net, 16)
    cells = [(x, y) for x in range(1, 15) for y in range(1, 15)]
    goals = cells if zone_goals >= len(cells) else [cells[i] for i in np.linspace(0, len(cells) - 1, zone_goals).round().astype(int)]
    t0 = time.perf_counter()
    zone_result = zones.verify(16, table, goals)
    zone_result["seconds"] = round(time.perf_counter() - t0, 1)
    zone_result["model"] = zone_name
    # reference: the BFS-optimal policy must arrive from every condition (checks the mapping itself)
    nxt, goal = gw.transition_table(16)
    pad = np.append(gw.optimal_steps(16), 0)
    bfs = zones.verify(16, np.argmin(np.where(goal, 0, pad[nxt]), axis=1), goals)
    zone_result["bfs_policy_arrived"] = bfs["arrived"]
    rec.metric("zones", zone_result)
    print(zone_result)
    assert bfs["arrived"] == bfs["conditions"]

# %% [markdown]
# ## The paper beside the kit
# Written to `results/03_evaluation/paper_vs_kit.md` from the numbers above and from notebook 02's logs;
# the runner joins it with the other notebooks' sections into `results/paper_vs_kit.md`.

# %%
report = rl_report.evaluation_section(runs_root, results, sizes=sizes, algorithms=algorithms, seeds=seeds,
                                      runs_of=runs_of, comparisons=comparisons, zone_result=zone_result)
rec.path("03_evaluation/paper_vs_kit.md").write_text(report)
print(report)

# %% [markdown]
# ## Tables 1, 2, 8 and 9 over seeds
# The runs above are one seed each: a worked example. The study (notebook 08) trains the paper
# profile's reading over many seeds; its finished runs give the same tables as distributions, which is
# what a reader should quote.

# %%
from hsp_lib.rl import study

sroot = Path(study_root) if study_root else rec.root / "study" / "runs"
reading = study.PROFILE_READING
splan = study.StudyPlan()
sruns = {n: c for stage in ("8x8", "16x16") for n, c in
         study.stage_runs(splan, stage, [reading] if stage == "16x16" else None,
                          seeds=study.seeds_needed_16(pd.DataFrame(), splan) if stage == "16x16" else None).items()
         if n.split("/")[1] == reading}
sdf = study.collect(sruns, sroot) if sroot.exists() else pd.DataFrame()
dist = rl_report.seed_distribution_section(sdf, reading, study.READINGS[reading].name)
if dist:
    with open(rec.path("03_evaluation/paper_vs_kit.md"), "a") as fh:
        fh.write("\n" + dist)
    rec.metric("study_seeds", sdf.groupby(["stage", "algorithm"]).size().rename("seeds").reset_index().to_dict("records"))
    display(Markdown(dist))
else:
    print(f"no finished study runs of reading ({reading}) under {sroot}: no tables over seeds")

# %%
for name, df in results.items():
    assert len(df) == len(gw.start_states(int(name.split("x")[0])))
rec.save()
