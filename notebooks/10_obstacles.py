# %% [markdown]
# # 10 · Rooms with obstacles: does a start-position curriculum still help? (the paper's future work)
#
# The paper closes with "environments with static and dynamic obstacles" as future work, and argues that
# HSP helps "for large areas with sparse rewards". Walls and moving balls break the squares around the
# goal that HSP's levels are made of, so the kit generalises them to levels by shortest-path distance to
# the goal, computed per layout (`docs/obstacles.md`). This notebook trains and compares four algorithms
# under the paper profile's reading:
#
# - **DQN**: every episode starts at a start state drawn uniformly;
# - **HSP-DQN**: distance levels on the paper's schedule (Table 7's episodes on the large rooms, the 8x8's on the small ones);
# - **HSP-gated**: the same levels, the next one opened when the rolling success rate reaches 0.9 over 100 episodes;
# - **reverse**: Florensa et al.'s reverse curriculum (starts grown backwards from the goal, kept while their
#   success rate lies in [0.1, 0.9]),
#
# in four rooms: Dynamic-Obstacles 8x8 (4 balls) and 16x16 (8 balls; the paper's grid and 588 inputs),
# where moving into a ball or a wall ends the episode with reward -1, and SimpleCrossing S9N1 (easy: one
# wall with one opening) and S11N5 (hard: five walls), where every episode draws a new wall layout.
#
# **Evaluation.** Greedy, from every start: under 10 fixed obstacle seeds in the dynamic rooms (success,
# collision and timeout rates), on held-out layouts never trained on in the crossing rooms (8 on S9N1, 50
# on S11N5). **Statistics.** Per cell the mean over seeds with its 95% bootstrap interval beside the per-seed
# values; each curriculum minus DQN with the exact permutation test over the seeds' splits, decided at 0.05
# ("not decided" otherwise). **Cost and resuming.** Training goes through the Ray sweep; every run resumes
# from its checkpoint. `python -m hsp_lib.rl.obstacle_study --status` prints what is finished and open and
# the projected CPU-hours; with `train: false` (the paper profile) this notebook trains nothing and analyses
# whatever runs are finished, saying how many are missing.

# %% tags=["parameters"]
results_dir: str = ""  # where figures, tables and metrics go (empty: the git-ignored results/scratch/; relative: from the repo root)
runs_root: str = ""  # the study's run folders (empty: <results_dir>/obstacles/runs)
rooms: list[str] = ["dynamic-8x8", "dynamic-16x16", "crossing-s9n1", "crossing-s11n5"]  # rooms of the study
room_algorithms: list[str] = ["dqn", "hsp-dqn", "hsp-gated", "reverse"]  # algorithms of the study
cell_seeds: int = 5  # seeds per cell at first
cell_seeds_max: int = 10  # seeds of a cell whose interval is wider than +-10 points after the first ones
episodes_small: int = 3000  # training episodes on dynamic-8x8 and crossing-s9n1 (the paper's 8x8 budget)
episodes_large: int = 8000  # training episodes on dynamic-16x16 and crossing-s11n5 (the paper's 16x16 budget)
eval_obstacle_seeds: int = 10  # fixed obstacle seeds of each dynamic run's greedy evaluation
train: bool = False  # train the open runs (false: analyse the finished runs only and say how many are missing)
workers: int = 2  # CPUs of the local Ray when training (one run per CPU at a time)
checkpoint_every: int = 250  # episodes between resumable checkpoints
n_boot: int = 10000  # bootstrap resamples for every interval
distance_seeds: int = 10  # seeds of HSP-DQN with distance levels on the empty 16x16 room (the main study's HSP-DQN cell has 10)
distance_episodes: int = 8000  # its training episodes (the paper's 16x16 budget, as the cells it is compared with)
study_root: str = "results/study/runs"  # the main study's committed runs: the squares' HSP-DQN and DQN cells compared with ("": none)

# %%
from pathlib import Path

import matplotlib.pyplot as plt
from IPython.display import Markdown, display

from hsp_lib.kit.record import Recorder, markdown_table, repo_path
from hsp_lib.rl import distance_check as dc
from hsp_lib.rl import obstacle_analysis as oa
from hsp_lib.rl import obstacle_study as ost

rec = Recorder("10_obstacles", results_dir)
root = Path(runs_root) if runs_root else rec.root / "obstacles" / "runs"
small = {"dynamic-8x8", "crossing-s9n1"}
plan = ost.ObstaclePlan(rooms=tuple(rooms), algorithms=tuple(room_algorithms), seeds=cell_seeds, max_seeds=cell_seeds_max,
                        episodes={r: episodes_small if r in small else episodes_large for r in rooms},
                        eval_obstacle_seeds=eval_obstacle_seeds, checkpoint_every=checkpoint_every)
rec.metric("plan", plan.as_dict())
if train:
    ost.train(ost.planned_runs(plan, root), root, workers, progress=False)
    ost.train(ost.planned_runs(plan, root), root, workers, progress=False)  # cells that asked for more seeds
runs = ost.planned_runs(plan, root)
status = ost.status_table(runs, root)
print(ost.status_text(status))
rec.table(status, "obstacles_status")

# %% [markdown]
# ## Per cell: greedy success, collisions, timeouts, path length, cost
# `values` lists each seed's number; `path_ratio` is the steps of a successful episode over the static BFS
# optimum (1 is a shortest path; in the dynamic rooms a detour around a ball counts against it).

# %%
text = (f"Rooms: {', '.join(plan.rooms)}. Reading ({plan.reading}) of the paper's open choices; {plan.seeds} seeds per cell ({plan.max_seeds} where the "
        f"interval is wider than +-{plan.ci_halfwidth:g} points); budgets {dict(plan.episodes)} episodes.")
a = oa.analyse(runs, root, text, n_boot=n_boot)
rec.metric("runs", {"planned": len(runs), "finished": a.n_finished, "missing": a.n_missing})
print(f"{a.n_finished} of {len(runs)} planned runs finished; {a.n_missing} missing")
for table, name in ((a.cells, "obstacles_cells"), (a.per_run, "obstacles_runs"), (a.limited, "obstacles_budget")):
    rec.table(table, name, floatfmt=".3g")
if len(a.cells):
    display(Markdown(markdown_table(a.cells, floatfmt=".3g")))

# %% [markdown]
# ## Learning curves and each curriculum minus DQN

# %%
if len(a.curves):
    fig = oa.plot_curves(a.curves, plan.rooms)
    rec.figure(fig, "obstacles_curves")
    plt.show()
fig = oa.plot_forest(a.diffs)
rec.figure(fig, "obstacles_forest_minus_dqn")
plt.show()
rec.table(a.diffs, "obstacles_minus_dqn", floatfmt=".3g")

# %% [markdown]
# ## The distance levels on the empty 16x16 room
# The obstacle rooms' levels (path distance to the goal) are not the paper's squares even where there are no
# obstacles: on the empty room they share about 70% of each level's cells (`docs/obstacles.md`). So the kit
# trains HSP-DQN with the distance levels on the empty 16x16 room, every other field as the main study's
# HSP-DQN cell of the profile's reading (checked below), and compares it with that committed cell (the
# squares) and with DQN's: does the start curriculum's gain over DQN depend on which levels it uses?

# %%
from hsp_lib.rl.study.analysis import collect as collect_study_runs
from hsp_lib.rl.study.plan import StudyPlan

dist_runs = dc.distance_runs(distance_seeds, plan.reading, StudyPlan(episodes_16=distance_episodes))
ref_runs = dc.reference_runs(plan.reading) if study_root else {}
for cfg in ref_runs.values():
    if cfg.algorithm == "hsp-dqn":
        dc.check_same_but_levels(next(iter(dist_runs.values())), cfg)  # the level function is the only difference
if train:
    from hsp_lib.rl.study.plan import train as train_study_runs
    train_study_runs(dist_runs, root, workers=workers, progress=False)
dist_df = collect_study_runs(dist_runs, root)
ref_df = collect_study_runs(ref_runs, repo_path(study_root)) if study_root else dist_df.iloc[0:0]
dist = dc.compare(dist_df, ref_df, plan.reading, n_boot=n_boot)
rec.table(dist, "obstacles_empty_distance", floatfmt=".3g")
rec.metric("empty_distance", {"finished": len(dist_df), "planned": len(dist_runs), "lines": dc.verdict_lines(dist)})
display(Markdown(markdown_table(dist, floatfmt=".3g")))

# %% [markdown]
# ## The verdict
# Computed from the comparisons above; written to `results/10_obstacles/paper_vs_kit.md`, which the runner
# folds into `results/paper_vs_kit.md`.

# %%
rec.path("10_obstacles/paper_vs_kit.md").write_text(a.section.rstrip("\n") + "\n\n" + dc.section(dist, len(dist_df), len(dist_runs)))
rec.metric("verdict", a.lines)
display(Markdown(a.section))
assert a.n_finished + a.n_missing == len(runs) and a.lines[0].startswith("**Status")
assert ((a.cells.ci_lo <= a.cells["mean"] + 1e-9) & (a.cells["mean"] <= a.cells.ci_hi + 1e-9)).all()
assert set(a.diffs.decision) <= {"holds", "reversed", "not decided"}
assert set(dist.claim) <= {"holds", "reversed", "not decided", "not answered yet"} and len(dist) == len(dc.COMPARISONS)
rec.save()
