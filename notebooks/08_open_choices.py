# %% [markdown]
# # 08 · The open choices: which reading reproduces the paper, and does its claim hold? (Tables 1, 2, 9)
#
# The paper's headline is Table 9: on 16x16, HSP-DQN's greedy policy succeeds from 97.95% of the 780
# starts and DQN's from 56.67%. The paper leaves open how the minibatch's errors make an update, whether
# a target network is used, the discount factor, and when epsilon decays (Tables 1 and 2 print it per
# episode; their step counts need it decayed per update, as the Keras template does; reading (f))
# (notebook 02 lists every *open* field). One seed under
# one reading cannot say whether the claim holds: a second seed of the kit's paper profile gave HSP-DQN
# 24.5% where the first gave 92.95%. This notebook trains each **reading** (a set of values for the open
# fields, table below, each with the argument for it) over many seeds and answers, with intervals over
# seeds:
#
# 1. which reading reproduces the paper's training curves (Tables 1 and 2) best: the mean absolute
#    difference, in points, between the kit's per-block training success and the paper's;
# 2. whether the paper's ordering (HSP-DQN above DQN in greedy success) holds under each reading: the
#    difference HSP-DQN minus DQN with its 95% bootstrap interval, and the probability of improvement
#    (the share of seed pairs in which HSP-DQN beats DQN);
# 3. why a policy can succeed in most training episodes and still fail greedily from many starts.
#
# **Stages.** 8x8 first: every cheap reading x {DQN, HSP-DQN} x `seeds_8` seeds, 3000 episodes. The
# literal Keras reading (b) costs about 25x as much, so it runs on a short budget (`literal_episodes`)
# beside its batched counterpart (g) on the same budget. 16x16 then trains the readings the 8x8 stages
# cannot rule out (always the baseline (a), the kit's paper profile before this study) x {DQN, HSP-DQN, HSP-gated} x `seeds_16` seeds, 8000
# episodes, and `seeds_16_max` seeds for a cell whose interval is wider than +-`ci_halfwidth_16` points.
#
# **Statistics.** Intervals are 95% percentile bootstrap intervals over seeds (`hsp_lib.kit.stats`,
# rliable's conventions; rliable itself does not import with pandas 3); every table says how many seeds
# stand behind each number and lists the per-seed values. Path length over the BFS optimum is given both
# ways: `ratio_total` (total steps over total optimal steps, on the solved starts) and `ratio_mean` (the
# mean of the per-start ratios).
#
# **Cost and resuming.** The runs go through the Ray sweep (`hsp_lib.rl.sweep`): `workers` CPUs of a
# local Ray, or the cluster at `ray_address`. Every finished run is skipped and every open one resumes
# from its checkpoint, so the notebook can be stopped and run again; `python -m hsp_lib.rl.study <stage>`
# trains one stage the same way outside the notebook. A finished run is used only when it was trained under
# today's training semantics (`hsp_lib.rl.rundir.TRAINING_SEMANTICS`, guarded by the golden training logs).

# %% tags=["parameters"]
results_dir: str = ""  # where figures, tables and metrics go (empty: the git-ignored results/scratch/; relative: from the repo root)
study_root: str = ""  # the study's run folders (empty: <results_dir>/study/runs)
readings_8: list[str] = ["f", "a", "c", "g", "h", "d", "e"]  # readings trained at full budget on 8x8, in this order (keys of hsp_lib.rl.study.READINGS)
seeds_8: int = 10  # seeds per 8x8 reading and algorithm
episodes_8: int = 3000  # 8x8 training episodes (paper: 3000)
literal_reading: str = "b"  # the literal Keras reading, trained on the short budget only ("" leaves the short stage out)
literal_partner: str = "g"  # the reading trained beside it on the same budget (its batched counterpart)
literal_seeds: int = 5  # seeds of the short-budget stage
literal_episodes: int = 1000  # episodes of the short-budget stage
readings_16: list[str] = []  # 16x16 readings; empty: chosen from the 8x8 results (the ones they cannot rule out)
min_readings_16: int = 2  # at least this many 16x16 readings (always including the baseline "a")
rule_out_margin_floors: float = 1.0  # a reading is ruled out only if farther from the paper than the closest by more than this many of the closest's seed-to-seed floors
seeds_16: int = 5  # seeds per 16x16 cell at first
seeds_16_max: int = 10  # seeds of a 16x16 cell whose interval is wider than +-ci_halfwidth_16 after seeds_16
ci_halfwidth_16: float = 10.0  # points of greedy success
episodes_16: int = 8000  # 16x16 training episodes (paper: 8000)
stages: list[str] = ["8x8", "8x8-short", "16x16"]  # stages to train and analyse, in order
variant_stages: list[str] = ["16x16-factorial", "8x8-template", "16x16-choices", "16x16-a-resets"]  # variants of a reading (trained after the stages, analysed against their reference cells)
factorial_seeds: int = 10  # seeds of each new cell of the 2x2 factorial
screen_seeds: int = 10  # seeds of each cell of the 8x8 template screen
screen_margin: float = 5.0  # points: the screen rules a template variant out when every interval of its difference from the reference lies within +-this
train: bool = True  # train the open runs (false: analyse the finished runs only, and say how many are open)
workers: int = 1  # CPUs of the local Ray (one task, of `population` runs, per CPU at a time)
ray_address: str = ""  # a Ray cluster (host:port) to train on instead of the local machine
population: int = 1  # runs trained together in one Ray task (more costs the longest member's tail: bench/population_tail.py)
checkpoint_every: int = 250  # episodes between resumable checkpoints
n_boot: int = 10000  # bootstrap resamples for every interval

# %%
import json
from pathlib import Path

import matplotlib.pyplot as plt
import pandas as pd
from IPython.display import Markdown, display

from hsp_lib.kit.record import Recorder, markdown_table
from hsp_lib.rl import evaluation as ev
from hsp_lib.rl import study
from hsp_lib.rl.rundir import TRAINING_SEMANTICS
from hsp_lib.rl.training import read_qvalues

rec = Recorder("08_open_choices", results_dir)
root = Path(study_root) if study_root else rec.root / "study" / "runs"
plan = study.StudyPlan(readings_8=tuple(readings_8), seeds_8=seeds_8, episodes_8=episodes_8,
                       literal_reading=literal_reading, literal_partner=literal_partner, literal_seeds=literal_seeds,
                       literal_episodes=literal_episodes, seeds_16=seeds_16, seeds_16_max=seeds_16_max,
                       episodes_16=episodes_16, ci_halfwidth_16=ci_halfwidth_16, min_readings_16=min_readings_16,
                       rule_out_margin_floors=rule_out_margin_floors, factorial_seeds=factorial_seeds,
                       screen_seeds=screen_seeds, screen_margin=screen_margin,
                       readings_16=tuple(readings_16) or None, base={"checkpoint_every": checkpoint_every})
rec.metric("plan", plan.as_dict())
rec.metric("training_semantics", TRAINING_SEMANTICS)

# %% [markdown]
# ## The readings

# %%
readings = pd.DataFrame([{"reading": r.key, "what": r.name, **{k: str(v) for k, v in r.fields.items()},
                          "argument": r.argument} for r in study.READINGS.values()])
rec.table(readings, "study_readings")
display(Markdown(markdown_table(readings)))

# %% [markdown]
# ## 8x8: train (or resume) and compare with Table 1

# %%
runs: dict = {}
for stage in [s for s in stages if s != "16x16"]:
    if stage == "8x8-short" and not literal_reading:
        continue
    stage_runs = study.stage_runs(plan, stage)
    runs.update(stage_runs)
    if train:
        study.train(stage_runs, root, workers, ray_address or None, population)
df = study.collect(runs, root)
finished, open_runs = study.split_runs(runs, root)
study.require_runs(finished, root, train)
print(f"8x8 stages: {len(finished)} of {len(runs)} runs finished, {len(open_runs)} open")
rec.metric("runs_8x8", {"planned": len(runs), "finished": len(finished), "open": len(open_runs)})

# %%
def show(table: pd.DataFrame, name: str, floatfmt: str = ".2f") -> pd.DataFrame:
    rec.table(table, name, floatfmt=floatfmt)
    display(Markdown(markdown_table(table, floatfmt=floatfmt)))
    return table


if not df.empty:
    eight = df[df.stage != "16x16"]
    cells8 = study.cell_table(eight, n_boot=n_boot)
    show(cells8[cells8.value == "success_pct"].drop(columns="value"), "study_8x8_greedy_success")
    show(cells8[cells8.value != "success_pct"], "study_8x8_cells")
    for stage in eight.stage.unique():
        show(study.blocks_vs_paper(eight, stage, n_boot=n_boot), f"study_{stage}_blocks_vs_paper")

# %% [markdown]
# ### Distance to the paper's Table 1, and the 16x16 readings
# `floor_pts` is how far two kit runs of the same reading lie apart on average: the paper's tables are
# one run each, so even a perfect reproduction would sit about `floor_pts` from them, and a
# `distance_pts` well above it is a real difference in the curves, not seed noise. A reading is ruled
# out when its distance exceeds the closest reading's by more than a margin (`margin_pts`:
# `rule_out_margin_floors` times the closest reading's floor), with the difference's 95% interval above
# the margin: a smaller difference is within what one run of the paper can tell apart (the short stage
# compares (b) with its partner on the same blocks). The 16x16 stage trains the rest, closest first,
# and always the baseline (a).

# %%
distances = study.distance_table(df, n_boot=n_boot) if not df.empty else pd.DataFrame()
if not distances.empty:
    show(distances.drop(columns="seeds"), "study_8x8_distance_to_paper")
if readings_16:
    chosen16, choice = list(readings_16), pd.DataFrame()
    print(f"16x16 readings fixed by the parameter: {chosen16}")
else:
    chosen16, choice = study.choose_readings_16(distances, plan, n_boot=n_boot, per_seed=df)
    show(choice, "study_16x16_choice")
rec.metric("readings_16", chosen16)

# %% [markdown]
# ## 16x16: train (or resume) the chosen readings

# %%
greedy16 = None  # the 16x16 greedy success beside Table 9, once a 16x16 run has finished
if "16x16" in stages:
    runs16 = study.stage_runs(plan, "16x16", chosen16)
    if train:
        study.train(runs16, root, workers, ray_address or None, population)
    extra = study.seeds_needed_16(study.collect(runs16, root), plan, n_boot=n_boot)
    if any(n > seeds_16 for n in extra.values()):
        runs16 = study.stage_runs(plan, "16x16", chosen16, seeds=extra)
        print("cells given more seeds:", {f"{r}/{a}": n for (r, a), n in extra.items() if n > seeds_16})
        if train:
            study.train(runs16, root, workers, ray_address or None, population)
    runs.update(runs16)
    # Finished 16x16 runs of readings not chosen today (trained while the 8x8 results pointed to them) are
    # still evidence: analysed beside the chosen ones, never trained further here.
    extra16 = study.finished_runs(plan, "16x16", [r for r in study.READINGS if r not in chosen16], root)
    if extra16:
        print("also analysed, finished 16x16 runs of readings not chosen:", sorted({n.split("/")[1] for n in extra16}))
    rec.metric("readings_16_analysed", sorted({n.split("/")[1] for n in (*runs16, *extra16)}))
    runs.update(extra16)
    df = study.collect(runs, root)
    finished, open_runs = study.split_runs(runs, root)
    print(f"all stages: {len(finished)} of {len(runs)} runs finished, {len(open_runs)} open")
    rec.metric("runs_16x16", {"planned": len(runs16), "finished": sum(n in finished for n in runs16)})
    sixteen = df[df.stage == "16x16"] if not df.empty else df
    if not sixteen.empty:
        cells16 = study.cell_table(sixteen, n_boot=n_boot)
        greedy16 = study.greedy_vs_paper(cells16)  # beside Table 9: paper_pct, and whether it lies in the interval
        show(greedy16, "study_16x16_greedy_success")
        show(cells16[cells16.value != "success_pct"], "study_16x16_cells")
        show(study.blocks_vs_paper(sixteen, "16x16", n_boot=n_boot), "study_16x16_blocks_vs_paper")
        distances = study.distance_table(df, n_boot=n_boot)
        if not distances.empty:
            show(distances.drop(columns="seeds"), "study_distance_to_paper")

# %% [markdown]
# ## The mechanism and the template's choices: variants of the profile's reading
# Each variant changes one field of the profile's reading and is compared with its reference cell (the same
# reading unchanged, same algorithm). **The 2x2 factorial** separates HSP-DQN's two differences from DQN:
# its start curriculum and its epsilon resets to 0.8 at each level change. DQN with the paper schedule's
# resets and HSP-DQN without resets are the two new cells. **The 8x8 screen** trains the Keras template's
# own choices (Glorot initialisation, RMSprop's epsilon inside the square root, no update on an episode's
# last step). Its rule, `screen_margin`, was committed before any screen run. A variant is ruled out when
# every interval of its difference from the reference lies within the margin. The initialisation goes to
# 16x16 whatever the screen says. **The 16x16 choices** hold the epsilon floor 0.01 (the template's) and
# the carried variants. **The conditional cell** (`16x16-a-resets`) gives DQN HSP's resets under reading
# (a)'s per-episode decay: does what the resets do for DQN depend on the epsilon reading? It was added
# after the factorial's DQN-with-resets cell had 6 seeds (post hoc; the provenance table dates it).

# %%
screen = study.template_screen(pd.DataFrame(), plan)
effects, choices, resets = pd.DataFrame(), pd.DataFrame(), pd.DataFrame()
vruns: dict = {}
for stage in [s for s in variant_stages if s != study.CHOICES_STAGE]:
    vruns.update(study.stage_runs(plan, stage))
if train and vruns:  # one Ray session for the stages that depend on no other's results
    study.train(vruns, root, workers, ray_address or None, population)
if study.CHOICES_STAGE in variant_stages:  # its cells depend on the finished screen
    sdf = study.collect({**study.variant_runs(plan, study.SCREEN_STAGE), **study.screen_reference_runs(plan)}, root)
    screen = study.template_screen(sdf, plan, n_boot=n_boot)
    done = bool(len(screen)) and bool(screen.screened.all())
    choice_runs = study.variant_runs(plan, study.CHOICES_STAGE, sorted(set(screen.loc[screen.carried, "variant"])) if done else [])
    vruns.update(choice_runs)
    if train:
        study.train(choice_runs, root, workers, ray_address or None, population)
runs.update(vruns)
vdf = study.collect({**vruns, **{n: c for n, c in runs.items() if n.split("/")[0] in ("8x8", "16x16")}}, root)
finished, open_runs = study.split_runs(runs, root)
rec.metric("runs_variants", {"planned": len(vruns), "finished": sum(n in finished for n in vruns)})
if not vdf.empty:
    show(study.factorial_cells(vdf, n_boot=n_boot), "study_factorial_cells")
    effects = show(study.factorial_effects(vdf, n_boot=n_boot), "study_factorial_effects")
    resets = study.resets_by_reading(vdf, n_boot=n_boot)
    if not resets.empty:
        show(resets, "study_resets_by_reading")
    screen = study.template_screen(vdf, plan, n_boot=n_boot)
    show(screen, "study_template_screen")
    choices = study.variant_comparisons(vdf, study.CHOICES_STAGE, "16x16", n_boot=n_boot)
    if not choices.empty:
        show(choices, "study_16x16_choices")
df = pd.concat([df, vdf[vdf.stage.isin(variant_stages)]], ignore_index=True) if not vdf.empty else df

# %% [markdown]
# ## Every run, one row each
# The distribution is the result: the per-seed values behind every mean above.

# %%
per_run = df.drop(columns=[c for c in df.columns if c.startswith(("block ", "steps "))]) if not df.empty else df
if not per_run.empty:
    show(per_run.sort_values(["stage", "reading", "algorithm", "seed"]), "study_runs")
    cost = study.cost_table(df, {n: runs[n] for n in open_runs}, df)  # open cells without a finished run: their reference's cost
    show(cost, "study_cost")
    rec.metric("cpu_hours", {"finished": float(cost.cpu_h_finished.sum()),
                             "open_projected": float(cost.cpu_h_open_projected.sum())})
    rec.metric("open_runs_without_cost_estimate", int(cost.loc[cost.cpu_min_per_run.isna(), "open"].sum()))
    # On N machines: the runs are independent Ray tasks (one population each), so the compute divides by
    # the task slots, plus Ray's start (about 12 s here, once per sweep; bench/sweep_scaling.py).
    print(study.status_totals(cost))

# %% [markdown]
# ## Learning curves per reading
# The median over seeds of the 100-episode training success, its interquartile band, and the paper's
# block values (Tables 1 and 2) as points at each block's end.

# %%
curves = study.learning_curves(runs, root)
for stage in [s for s in stages if s in set(curves.stage)]:
    fig = study.plot_learning_curves(curves, stage)
    rec.figure(fig, f"study_curves_{stage}")
    plt.show()

# %% [markdown]
# The median hides how a 16x16 cell is spread: every run's curve, one line a seed, with its greedy success.

# %%
if "16x16" in set(curves.stage):
    fig = study.plot_seed_curves(curves, "16x16", df)
    rec.figure(fig, "study_seed_curves_16x16")
    plt.show()

# %% [markdown]
# ## Does the paper's ordering hold? HSP-DQN minus DQN, per reading and size

# %%
ordering = study.ordering_table(df, n_boot=n_boot) if not df.empty else pd.DataFrame()
gated = study.ordering_table(df, better="hsp-gated", n_boot=n_boot) if not df.empty else pd.DataFrame()
if not ordering.empty:
    show(pd.concat([ordering, gated], ignore_index=True), "study_ordering")
    fig = study.plot_forest(ordering)
    rec.figure(fig, "study_forest_hsp_minus_dqn")
    plt.show()

# %% [markdown]
# ## Small-n evidence for the claim, the paper's run among the seeds, the floors, epsilon, provenance
# Tests that fit a handful of seeds: the permutation p-value of HSP-DQN minus DQN (every split of the
# seeds enumerated where feasible, else 100,000 seeded permutations; the table says which) beside the bootstrap interval, the IQMs, and the share of seeds
# that solve the grid (greedy success >= 90%) with its exact Clopper-Pearson interval. The paper's
# Table 9 is one run: where it falls among the seeds (its quantile, the nearest seed) says more than
# whether it lies inside the interval of the mean. The seed-to-seed floor per algorithm (the distance
# table pools both), the paper's printed epsilon per block (Tables 1, 2) beside the logs', and when each
# reading and decision rule entered the code, with the study results already committed then (git).

# %%
claim_tests = study.hsp_minus_dqn_tests(df, n_boot=n_boot) if not df.empty else pd.DataFrame()
shares = study.solved_share(df) if not df.empty else pd.DataFrame()
placement = study.paper_run_placement(df, n_boot=n_boot) if not df.empty else pd.DataFrame()
floors = study.distance_floors_by_algorithm(df) if not df.empty else pd.DataFrame()
epsilon = study.epsilon_evidence({n: c for n, c in runs.items() if not study.variant_of(n)}, root)
step_distances = study.step_distance_table(df, n_boot=n_boot) if not df.empty else pd.DataFrame()
pairs = study.reading_differences(df, n_boot=n_boot) if not df.empty else pd.DataFrame()
provenance = study.provenance_table()
for table, name in ((claim_tests, "study_hsp_minus_dqn_tests"), (shares, "study_solved_share"),
                    (placement, "study_paper_run_placement"), (floors, "study_floors_by_algorithm"),
                    (step_distances, "study_step_distance_to_paper"), (pairs, "study_reading_differences")):
    if not table.empty:
        show(table, name)
show(epsilon, "study_epsilon_evidence", floatfmt=".3f")
show(provenance, "study_provenance")
rec.metric("provenance_note", provenance.attrs.get("note", ""))

# %% [markdown]
# ## Why a policy that succeeds while exploring fails greedily
# The HSP-DQN run with the lowest greedy success on the largest grid trained: how each start's greedy
# episode ends (reached, loop: a state repeats, so the episode cycles for ever; timeout), by start.
# The same for the worst DQN run: under per-update epsilon decay, a DQN run that has not found the goal
# by the time epsilon reaches its floor explores no more.

# %%
for algo, tag in (("hsp-dqn", "hsp"), ("dqn", "dqn")):
    worst = None
    for stage in ("16x16", "8x8"):
        for reading in [r for r in study.READINGS if r in set(df.reading)] if not df.empty else []:
            cand = study.worst_run(df, stage, reading, algo)
            if cand is not None and (worst is None or cand.success_pct < worst.success_pct):
                worst = cand
        if worst is not None:
            break
    if worst is None:
        continue
    q = read_qvalues(root / worst.run / "qvalues.csv.gz", int(worst["size"]))
    rollouts = ev.greedy_rollouts(q, int(worst["size"]))
    overview = ev.failure_overview(rollouts)
    rec.metric(f"worst_{tag}_run", {"run": worst.run, "greedy_success_pct": float(worst.success_pct),
                                    "train_success_last1000_pct": float(worst.train_success_last1000_pct), **overview})
    show(ev.failure_summary(rollouts, "level"), f"study_worst_{tag}_failures_by_level")
    fig = ev.plot_greedy_failures(rollouts, int(worst["size"]))
    fig.suptitle(f"{worst.run}: greedy success {worst.success_pct:.1f}%, training success in the last 1000 "
                 f"episodes {worst.train_success_last1000_pct:.1f}%", fontsize=9)
    rec.figure(fig, f"study_worst_{tag}_failures")
    plt.show()
    print(worst.run, json.dumps(overview, indent=1))

# %% [markdown]
# ## The verdict
# Computed from the tables above; written to `results/08_open_choices/paper_vs_kit.md`, which the runner
# folds into `results/paper_vs_kit.md`.

# %%
# The short stage's question: does the batched partner stand in for the literal Keras template?
literal = study.literal_comparison(df, distances, plan, n_boot=n_boot) if not df.empty else None
rec.metric("literal_vs_partner", literal)
lines = study.verdict(distances, ordering, chosen16, greedy16, literal) if not df.empty else ["No finished runs yet."]
n_open = len(open_runs)
progress = {}
for name in runs:
    f, p = progress.get(name.split("/")[0], (0, 0))
    progress[name.split("/")[0]] = (f + (name in finished), p + 1)
head = study.headline(claim_tests, epsilon, step_distances, effects, screen, choices, provenance, progress,
                      study.PROFILE_READING, placement, resets)
rec.path("08_open_choices/verdict.md").write_text("\n".join(f"- {line}" for line in head) + "\n")
rec.metric("headline", head)
status = (f"All {len(runs)} planned runs finished." if not n_open else
          f"**Partial: {len(runs) - n_open} of {len(runs)} planned runs finished; {n_open} still to train** "
          "(train them with `python -m hsp_lib.rl.study <stage>`, which resumes; `python -m hsp_lib.rl.study all "
          "--status` lists them with their cost).")
section = ["## The open-choice study (notebook 08)", "", status, "", "The verdict in one minute (also at the top of "
           "`results/paper_vs_kit.md`):", ""] + [f"- {line}" for line in head] + [
           "", "The readings compared here: " + "; ".join(f"({k}) {r.name}" for k, r in study.READINGS.items()) + ".",
           "", "Earlier conclusions, by the study's first rules (closest reading to the paper's curves):", ""] + [
           f"- {line}" for line in lines]
if not effects.empty:
    section += ["", "The mechanism, 2x2 factorial under the profile's reading: greedy success per cell (%), then the "
                "effects (points, 95% bootstrap intervals; permutation p-values for the simple effects):", "",
                markdown_table(study.factorial_cells(vdf, n_boot=n_boot), floatfmt=".1f"), "",
                markdown_table(effects, floatfmt=".1f")]
if not resets.empty:
    section += ["", "HSP's epsilon resets for DQN under each epsilon reading (16x16, points, 95% bootstrap intervals, "
                "permutation p-values): the profile's (per-update decay) from the factorial, (a) (per-episode decay) "
                f"from the conditional cell `{study.RESETS_A_STAGE}`, added after seeing the factorial (post hoc: the "
                "provenance table dates it):", "",
                markdown_table(resets.assign(p_permutation=resets.p_permutation.map("{:.3f}".format)), floatfmt=".1f")]
if len(screen):
    section += ["", f"The 8x8 screen of the template's choices (variant minus reference, points; margin +-{plan.screen_margin:g}):",
                "", markdown_table(screen, floatfmt=".2f")]
if not choices.empty:
    section += ["", "16x16 under the epsilon floor 0.01 and the carried template choices:", "",
                markdown_table(choices, floatfmt=".2f")]
if not pairs.empty:
    p16 = pairs[pairs.stage == "16x16"]
    section += ["", "Reading against reading on 16x16 (first minus second, points, 95% bootstrap intervals; every "
                "stage in `study_reading_differences.md`):", "", markdown_table(p16, floatfmt=".1f")]
if not step_distances.empty:
    section += ["", "Distance of the kit's step counts per block from the paper's (mean |kit - paper| / paper, %, "
                "95% interval over seeds; `floor_pct`: two kit runs of the reading apart):", "",
                markdown_table(step_distances, floatfmt=".1f")]
if not distances.empty:
    section += ["", "Distance of each reading's per-block training success from the paper's (points, 95% interval over seeds):", "",
                markdown_table(distances.drop(columns="seeds"), floatfmt=".2f")]
if greedy16 is not None:
    section += ["", "Greedy success from all starts, 16x16 (%, 95% interval over seeds), beside the paper's Table 9:", "",
                markdown_table(greedy16, floatfmt=".2f")]
if not ordering.empty:
    section += ["", "HSP-DQN minus DQN, greedy success from all starts (points):", "",
                markdown_table(ordering, floatfmt=".2f")]
claims = study.claim_table(claim_tests, shares) if not claim_tests.empty else pd.DataFrame()
if not claims.empty:
    section += ["", "The paper's claim per 16x16 reading: HSP-DQN minus DQN greedy success (points, 95% bootstrap "
                "interval), the permutation p-value (exact, or Monte Carlo where the splits are too many), and the seeds that solve the grid (k/n, Clopper-Pearson 95%):", "",
                markdown_table(claims, floatfmt=".2f")]
if not placement.empty:
    section += ["", "The paper's single Table 9 run among the 16x16 seeds (quantile, nearest seed), beside the "
                "old test (the paper inside the 95% interval of the mean):", "", markdown_table(placement, floatfmt=".2f")]
if not floors.empty:
    section += ["", "Distance to the paper's blocks per algorithm beside that algorithm's own seed-to-seed floor "
                "(points; `pooled_floor_pts` is the floor the distance table uses):", "", markdown_table(floors, floatfmt=".2f")]
eps16 = epsilon[epsilon.stage == "16x16"]
if not eps16.empty:
    section += ["", "Epsilon per block, 16x16: the paper's Table 2 beside the kit's logs (mean and range over "
                "seeds at each block's first and last episode; `final`: summary.json's final epsilon; "
                "every size in `study_epsilon_evidence.md`):", "", markdown_table(eps16, floatfmt=".3f")]
section += ["", "Provenance of the readings and decision rules (git: the commit that added each, and the finished "
            "study runs committed then):", ""] + [f"- {line}" for line in study.provenance_words(provenance)]
if not provenance.empty:
    section += ["", markdown_table(provenance.drop(columns=["search", "results_at_commit", "subject"]))]
rec.path("08_open_choices/paper_vs_kit.md").write_text("\n".join(section) + "\n")
rec.metric("verdict", lines)
display(Markdown("\n".join(section)))

# %%
# What the reader should see: every finished cell has its planned seeds or says how many it has, and each
# interval contains its mean.
if not df.empty:
    for t in (study.cell_table(df, ["success_pct"], n_boot=200),):
        assert ((t.ci_lo <= t["mean"] + 1e-9) & (t["mean"] <= t.ci_hi + 1e-9)).all()
    assert set(df.run) <= set(finished)  # every analysed run is finished (a run may finish while this notebook runs)
    late = sorted(set(finished) - set(df.run))
    if late:
        print(f"{len(late)} run(s) finished while the notebook ran, analysed next time:", late)
assert len(lines) >= 1
rec.save()
