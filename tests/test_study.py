"""The open-choice study (hsp_lib.rl.study): plan, run bookkeeping, statistics, the 16x16 choice, the verdict."""
import dataclasses
import json

import numpy as np
import pandas as pd
import pytest

from hsp_lib.rl import evaluation as ev
from hsp_lib.rl import rundir, study, training
from hsp_lib.rl.agent import DQNConfig
from hsp_lib.rl.training import Trainer, read_qvalues, write_qvalues


# ----------------------------------------------------------------------------- the plan
def test_readings_are_valid_configs_and_the_paper_profile_is_a():
    for key, r in study.READINGS.items():
        cfg = study.make_config(key, 8, "dqn", 0, 10)
        for k, v in r.fields.items():
            assert getattr(cfg, k) == v
        assert r.argument and r.name
    a = study.make_config("a", 16, "hsp-dqn", 0, 8000)
    assert (a.loss_reduction, a.target_update, a.gamma) == ("sum", 0, 0.95)
    assert a == DQNConfig(size=16, algorithm="hsp-dqn", seed=0, n_episodes=8000, checkpoint_every=a.checkpoint_every)


def test_stage_runs_follow_the_plan():
    plan = study.StudyPlan()
    eight = study.stage_runs(plan, "8x8")
    assert len(eight) == 7 * 2 * 10
    assert {c.n_episodes for c in eight.values()} == {3000}
    assert list(dict.fromkeys(n.split("/")[1] for n in eight)) == ["f", "a", "c", "g", "h", "d", "e"]
    per_update = {n.split("/")[1] for n, c in eight.items() if c.eps_decay_per == "update"}
    assert per_update == {"f", "g", "h"}  # the others decay epsilon per episode
    assert {n.split("/")[1]: c.loss_reduction for n, c in eight.items()} == {
        "f": "sum", "a": "sum", "c": "keras_batched", "g": "keras_batched", "h": "mean", "d": "mean", "e": "mean"}
    short = study.stage_runs(plan, "8x8-short")
    assert len(short) == 2 * 2 * 5 and {n.split("/")[1] for n in short} == {"b", "g"}
    assert {c.n_episodes for c in short.values()} == {1000}
    b, g = short["8x8-short/b/8x8/dqn/seed4"], short["8x8-short/g/8x8/dqn/seed4"]
    assert b.loss_reduction == "keras_per_sample" and g.loss_reduction == "keras_batched"
    assert b.eps_decay_per == g.eps_decay_per == "update"  # the literal template and its batched partner agree
    assert dataclasses.replace(b, loss_reduction="keras_batched") == g  # ... in everything but the update
    with pytest.raises(study.StudyError, match="no readings"):
        study.stage_runs(plan, "16x16")
    sixteen = study.stage_runs(plan, "16x16", ["a", "d"], seeds={("d", "hsp-dqn"): 10})
    assert len(sixteen) == 2 * 3 * 5 + 5
    assert "16x16/d/16x16/hsp-dqn/seed9" in sixteen and "16x16/d/16x16/dqn/seed5" not in sixteen
    assert len(set(eight) | set(short) | set(sixteen)) == len(eight) + len(short) + len(sixteen)


@pytest.mark.parametrize("kw, match", [
    ({"readings_8": ("a", "z")}, "unknown reading 'z'"),
    ({"readings_8": ("c", "d")}, "must include the baseline reading"),
    ({"seeds_8": 0}, "seeds_8 must be a positive integer"),
    ({"seeds_16": 6, "seeds_16_max": 5}, "seeds_16_max"),
    ({"base": {"size": 16}}, "'size' is not a DQNConfig field a plan may fix"),
])
def test_bad_plans_are_refused_by_name(kw, match):
    with pytest.raises(ValueError, match=match):
        study.StudyPlan(**kw)


# ----------------------------------------------------------------------------- run folders
@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    root = tmp_path_factory.mktemp("study")
    plan = study.StudyPlan(seeds_8=1, episodes_8=6, base={"checkpoint_every": 3})
    runs = {n: c for n, c in study.stage_runs(plan, "8x8").items() if "/a/" in n}
    for name, cfg in runs.items():
        Trainer(cfg, root / name).train(progress=False, resume=False)
    return root, runs


def test_a_finished_run_commits_what_its_evaluation_needs(tiny_study):
    root, runs = tiny_study
    name = "8x8/a/8x8/dqn/seed0"
    d = root / name
    for f in study.FINISHED_FILES:
        assert (d / f).exists(), f
    net, _ = training.load_model(d)
    q = read_qvalues(d / "qvalues.csv.gz", 8)
    assert np.array_equal(q, training.q_table(net, 8))  # nine digits: float32 read back exactly
    pd.testing.assert_frame_equal(ev.evaluate_table(q.argmax(1), 8), ev.evaluate(net, 8))
    summary = json.loads((d / "summary.json").read_text())
    assert summary["semantics"] == rundir.TRAINING_SEMANTICS
    assert summary["machine"]["cpu"] and summary["machine"]["threads"] == 1 and summary["trained_by"]["commit"]
    finished, todo = study.split_runs(runs, root)
    assert sorted(finished) == sorted(runs) and todo == []
    df = study.collect(runs, root)
    assert len(df) == 2 and set(df.algorithm) == {"dqn", "hsp-dqn"}
    assert (df.succeeded <= df.starts).all() and (df.starts == 140).all()


def test_finished_runs_of_readings_no_longer_chosen(tmp_path):
    plan = study.StudyPlan(seeds_16=1, seeds_16_max=2, episodes_16=2, base={"checkpoint_every": 1})
    runs = study.stage_runs(plan, "16x16", ["d"], seeds={("d", "dqn"): 2})
    for name in ("16x16/d/16x16/dqn/seed1", "16x16/d/16x16/hsp-dqn/seed0"):
        Trainer(runs[name], tmp_path / name).train(progress=False, resume=False)
    open_cfg = study.stage_runs(plan, "16x16", ["e"])["16x16/e/16x16/dqn/seed0"]
    Trainer(open_cfg, tmp_path / "16x16/e/16x16/dqn/seed0").train(progress=False, resume=False, stop_after=1)
    got = study.finished_runs(plan, "16x16", ["d", "e"], tmp_path)
    assert sorted(got) == ["16x16/d/16x16/dqn/seed1", "16x16/d/16x16/hsp-dqn/seed0"]  # seed 1: up to seeds_16_max
    assert got["16x16/d/16x16/dqn/seed1"] == runs["16x16/d/16x16/dqn/seed1"]
    assert study.finished_runs(plan, "16x16", [], tmp_path) == {}


def test_qvalues_round_trip_and_bad_files(tmp_path):
    q = np.random.default_rng(0).normal(size=(140, 3)).astype(np.float32)
    write_qvalues(tmp_path / "q.csv.gz", q, 8)
    assert np.array_equal(read_qvalues(tmp_path / "q.csv.gz", 8), q)
    with pytest.raises(ValueError, match="start states of the 16x16 grid"):
        read_qvalues(tmp_path / "q.csv.gz", 16)
    (tmp_path / "bad.csv.gz").write_bytes(b"\x1f\x8b garbage")
    with pytest.raises(ValueError, match="bad.csv.gz: not a readable Q-table"):
        read_qvalues(tmp_path / "bad.csv.gz", 8)
    with pytest.raises(FileNotFoundError, match="missing"):
        read_qvalues(tmp_path / "none.csv.gz", 8)


def test_runs_of_other_training_semantics_or_config_are_refused(tiny_study, tmp_path):
    import shutil

    root, runs = tiny_study
    name = "8x8/a/8x8/dqn/seed0"
    cfg = runs[name]
    assert study.run_state(root / name, cfg) == "finished"
    stale = tmp_path / "stale"
    shutil.copytree(root / name, stale)
    summary = json.loads((stale / "summary.json").read_text())
    (stale / "summary.json").write_text(json.dumps({**summary, "semantics": "hsp-train-0"}))
    assert study.run_state(stale, cfg) == "stale"
    with pytest.raises(study.StaleRunError, match="other training semantics"):
        study.split_runs({"stale": cfg}, tmp_path)
    other = DQNConfig.from_dict({**cfg.to_dict(), "gamma": 0.9})
    with pytest.raises(rundir.RunFolderError, match="different config"):
        study.run_state(root / name, other)
    assert study.run_state(tmp_path / "nothing", cfg) == "open"


# ----------------------------------------------------------------------------- statistics on synthetic runs
def synthetic(offsets: dict[str, float], success: dict[tuple[str, str], list[float]], seeds: int = 10,
              noise: float = 1.0) -> pd.DataFrame:
    """8x8 runs whose block success is the paper's plus ``offsets[reading]`` (+ noise), and the given greedy
    success per (reading, algorithm) and seed."""
    rng = np.random.default_rng(0)
    rows = []
    for reading, off in offsets.items():
        for algo in ("dqn", "hsp-dqn"):
            ref = study.paper_curve(8, algo)
            for s in range(seeds):
                row = {"run": f"8x8/{reading}/8x8/{algo}/seed{s}", "stage": "8x8", "reading": reading, "size": 8,
                       "algorithm": algo, "seed": s, "episodes": 3000,
                       "success_pct": success.get((reading, algo), [50.0] * seeds)[s]}
                for b, v in ref.items():
                    row[b] = float(np.clip(v - off + noise * rng.normal(), 0, 100))
                rows.append(row)
    return pd.DataFrame(rows)


def test_a_reading_with_one_algorithm_finished_gets_no_distance():
    """While the study runs, a reading may have finished DQN runs and no HSP-DQN run yet: its distance
    would cover one algorithm only, so it is left out (and the 16x16 choice still works)."""
    df = synthetic({"a": 2.0, "f": 1.0}, {})
    partial = df[~((df.reading == "a") & (df.algorithm == "hsp-dqn"))]
    dist = study.distance_table(partial, n_boot=200)
    assert list(dist.reading) == ["f"]
    keep, table = study.choose_readings_16(dist, study.StudyPlan(), n_boot=200, per_seed=partial)
    assert list(table.reading) == ["f"] and "a" in keep and "f" in keep


def test_distance_ordering_and_the_16x16_choice():
    df = synthetic({"a": 2.0, "c": 2.5, "d": 30.0, "e": 45.0},
                   {("a", "hsp-dqn"): [90.0 + s for s in range(10)], ("a", "dqn"): [60.0 + s for s in range(10)],
                    ("d", "hsp-dqn"): [20.0 + s for s in range(10)], ("d", "dqn"): [70.0 + s for s in range(10)]})
    dist = study.distance_table(df, n_boot=500)
    got = dict(zip(dist.reading, dist.distance_pts))
    assert got["a"] < got["c"] < got["d"] < got["e"]
    assert got["d"] == pytest.approx(30.0, abs=3.0)  # the paper's 8x8 curves are near 100%: clipping costs little
    assert (dist.ci_lo <= dist.distance_pts).all() and (dist.distance_pts <= dist.ci_hi).all()
    keep, table = study.choose_readings_16(dist, study.StudyPlan(), n_boot=500, per_seed=df)
    assert keep == ["a", "c"]  # d and e are ruled out; c is within noise of a
    assert table.set_index("reading").loc[["d", "e"], "ruled_out"].all()
    order = study.ordering_table(df, n_boot=500).set_index("reading")
    assert order.loc["a", "ordering_holds"] == "yes" and order.loc["a", "difference_pts"] == pytest.approx(30.0)
    assert order.loc["a", "p_improvement"] == pytest.approx(1.0)
    assert order.loc["d", "ordering_holds"] == "no" and order.loc["d", "p_improvement"] == pytest.approx(0.0)
    assert order.loc["c", "ordering_holds"] == "undecided"  # same success for both algorithms


def test_the_distance_beside_its_seed_to_seed_floor():
    """Runs scattered around the paper's curve (noise 1 point a block) lie about 2/sqrt(pi) = 1.13 points
    apart; a reading that is the paper's curve plus that noise is as close as the scatter allows, one
    shifted by 5 points is not."""
    df = synthetic({"a": 5.0, "f": 0.0}, {})
    dist = study.distance_table(df, n_boot=500).set_index("reading")
    assert dist.floor_pts.to_numpy() == pytest.approx([2 / np.sqrt(np.pi)] * 2, rel=0.25)
    assert dist.loc["f", "distance_pts"] < dist.loc["f", "floor_pts"] < dist.loc["a", "distance_pts"]
    close = study.verdict(dist.reset_index(), pd.DataFrame(), [])[0]
    assert "(f)" in close and "within that pooled floor, which mixes both algorithms' runs" in close
    far = study.verdict(dist.drop(index="f").reset_index(), pd.DataFrame(), [])[0]
    ratio = dist.loc["a", "distance_pts"] / dist.loc["a", "floor_pts"]
    assert f"the paper's curves lie {ratio:.1f}x that far, more than the spread between runs explains" in far
    one_seed = study.distance_table(df[df.seed == 0], n_boot=100)
    assert one_seed.floor_pts.isna().all()  # one run a cell: no pair, no floor
    assert "two kit runs" not in study.verdict(one_seed, pd.DataFrame(), [])[0]


def test_the_paper_reading_is_always_kept_and_the_minimum_is_met():
    df = synthetic({"a": 40.0, "c": 1.0, "d": 60.0, "e": 70.0}, {})
    dist = study.distance_table(df, n_boot=500)
    keep, table = study.choose_readings_16(dist, study.StudyPlan(min_readings_16=3), n_boot=500, per_seed=df)
    assert keep == ["c", "a", "d"]  # c closest, a always, d added back (the closest ruled-out one): training order
    assert "always kept" in table.set_index("reading").loc["a", "note"]
    assert "added back" in table.set_index("reading").loc["d", "note"]


def test_a_difference_within_the_seed_to_seed_floor_rules_nothing_out():
    """(g) is 0.2 points farther from the paper than (f), a difference tight enough to lie above 0 but
    smaller than the 0.34-point gap between two runs of (f): kept by default, ruled out with no margin."""
    df = synthetic({"f": 2.0, "g": 2.2, "a": 5.0}, {}, noise=0.3)
    dist = study.distance_table(df, n_boot=500)
    keep, table = study.choose_readings_16(dist, study.StudyPlan(), n_boot=500, per_seed=df)
    t = table.set_index("reading")
    assert t.loc["g", "ci_lo"] > 0 and t.loc["g", "ci_lo"] < t.loc["g", "margin_pts"]
    assert t.loc["g", "margin_pts"] == pytest.approx(dist.set_index("reading").loc["f", "floor_pts"])
    assert keep == ["f", "g", "a"] and t.loc["a", "ruled_out"]  # (a) 3 points off: out, and kept as the baseline
    strict, _ = study.choose_readings_16(dist, study.StudyPlan(rule_out_margin_floors=0.0), n_boot=500, per_seed=df)
    assert strict == ["f", "a"]
    with pytest.raises(ValueError, match="rule_out_margin_floors must be a finite number >= 0"):
        study.StudyPlan(rule_out_margin_floors=-1.0)


def test_a_literal_reading_not_ruled_out_brings_its_partner():
    full = synthetic({"a": 1.0, "d": 30.0, "e": 40.0}, {})
    short = synthetic({"b": 5.0, "g": 5.5}, {})
    short = short.assign(stage="8x8-short", episodes=1000)
    df = pd.concat([full, short], ignore_index=True)
    dist = study.distance_table(df, n_boot=500)
    assert set(dist[dist.stage == "8x8-short"].blocks) == {"1-500, 501-1000"}
    keep, table = study.choose_readings_16(dist, study.StudyPlan(readings_8=("a", "d", "e")), n_boot=500, per_seed=df)
    assert keep == ["a", "g"]
    assert "stands in for b" in table[(table.reading == "g")].note.iloc[0]


def test_more_seeds_only_for_wide_16x16_cells():
    plan = study.StudyPlan()
    rows = [{"stage": "16x16", "reading": "a", "algorithm": "dqn", "seed": s, "success_pct": 98.0 + 0.1 * s} for s in range(5)]
    rows += [{"stage": "16x16", "reading": "a", "algorithm": "hsp-dqn", "seed": s, "success_pct": v}
             for s, v in enumerate([24.5, 92.9, 60.0, 85.0, 30.0])]
    rows += [{"stage": "16x16", "reading": "a", "algorithm": "hsp-gated", "seed": s, "success_pct": 90.0} for s in range(3)]
    need = study.seeds_needed_16(pd.DataFrame(rows), plan, n_boot=500)
    profile = {("g", "dqn"): 20, ("g", "hsp-dqn"): 10}  # the profile reading's cells: at least plan.profile_seeds_16
    assert need == {("a", "dqn"): 5, ("a", "hsp-dqn"): 10, ("a", "hsp-gated"): 5, **profile}
    assert study.seeds_needed_16(pd.DataFrame(), plan) == profile  # nothing finished yet (what collect returns then)
    assert study.stage_runs(plan, "16x16", ["a"], seeds={}) == study.stage_runs(plan, "16x16", ["a"])


def test_the_verdict_is_computed_from_the_tables():
    df = synthetic({"a": 2.0, "d": 30.0}, {})
    sixteen = df.assign(stage="16x16")
    sixteen.loc[sixteen.algorithm == "hsp-dqn", "success_pct"] = 20.0
    dist = study.distance_table(df, n_boot=500)
    order = study.ordering_table(pd.concat([df, sixteen]), n_boot=500)
    lines = study.verdict(dist, order, ["a", "d"])
    text = "\n".join(lines)
    a = dist.set_index("reading").loc["a"]
    assert f"({'a'}) {study.READINGS['a'].name}: mean absolute difference {a.distance_pts:.1f} points" in text
    assert "16x16, reading (a): HSP-DQN minus DQN greedy success -30.0 points" in text
    assert "by the bootstrap interval alone the paper's ordering is reversed" in text
    assert "no distance to the paper computed" in lines[1]  # no 16x16 blocks in the distance table
    empty = study.verdict(study.distance_table(df.iloc[:0], n_boot=100), order.iloc[:0], [])
    assert any("not yet tested" in line for line in empty)
    assert "Across the 2 readings with finished 16x16 cells (a, d), the conclusion by the bootstrap interval alone" in lines[-1]
    greedy = study.greedy_vs_paper(study.cell_table(pd.concat([df, sixteen]), ["success_pct"], n_boot=200))
    eight = greedy[greedy.stage == "8x8"]
    assert eight.paper_pct.isna().all() and (eight.paper_in_ci == "").all()  # the paper gives no 8x8 greedy table
    g16 = greedy[greedy.stage == "16x16"].set_index(["reading", "algorithm"])
    assert g16.loc[("a", "dqn"), "paper_pct"] == 56.67 and g16.loc[("a", "hsp-dqn"), "paper_pct"] == 97.95
    assert g16.loc[("a", "hsp-dqn"), "paper_in_ci"] == "no"  # every seed at 20%
    with_greedy = study.verdict(dist, order, ["a", "d"], greedy)
    line = next(x for x in with_greedy if x.startswith("16x16, reading (a), greedy success"))
    assert "HSP-DQN 20.0% [20.0, 20.0] over 10 seeds against the paper's single run's 97.95% (where" in line
    assert len(with_greedy) == len(lines) + 2  # one line per 16x16 reading, nothing else changes
    first = pd.concat([df, sixteen[(sixteen.reading != "a") | (sixteen.seed == 0)]])  # (a) on 16x16: one seed so far
    g1 = study.greedy_vs_paper(study.cell_table(first, ["success_pct"], n_boot=200))
    g1 = g1[g1.stage == "16x16"].set_index(["reading", "algorithm"])
    assert g1.loc[("a", "dqn"), "paper_in_ci"] == "one seed" and g1.loc[("d", "dqn"), "paper_in_ci"] in ("yes", "no")
    line1 = next(x for x in study.verdict(dist, order, ["a", "d"], g1.reset_index()) if x.startswith("16x16, reading (a), greedy"))
    assert "HSP-DQN 20.0% from one seed so far (no interval yet) against the paper's 97.95%" in line1
    one = study.verdict(dist, order[order.reading == "a"], ["a", "d"])  # (d)'s 16x16 runs still open
    assert "(so far the only reading with finished runs of both algorithms)" in study.verdict(
        dist[dist.reading == "a"], order, ["a"])[0]
    assert one[-1] == ("Only one 16x16 reading has finished cells so far, (a): robustness across readings is not yet "
                       "known; not yet tested (no finished 16x16 cells): (d).")


def test_over_both_sizes_the_closest_reading_is_named_with_the_claim_under_it():
    rows = [("8x8", "g", 2.8, 2.7, 2.9), ("8x8", "f", 3.0, 2.9, 3.2), ("8x8", "a", 12.8, 12.5, 13.1),
            ("16x16", "g", 16.4, 13.8, 18.7), ("16x16", "f", 24.5, 21.0, 27.9)]
    dist = pd.DataFrame([{"stage": st, "reading": r, "distance_pts": d, "ci_lo": lo, "ci_hi": hi, "floor_pts": 0.3,
                          "seeds": {"dqn": 5, "hsp-dqn": 5}} for st, r, d, lo, hi in rows])
    both = study.overall_distance(dist)
    assert list(both.reading) == ["g", "f"]  # (a) has no 16x16 distance yet: left out
    assert both.distance_pts.tolist() == pytest.approx([(2.8 + 16.4) / 2, (3.0 + 24.5) / 2])
    assert both.ci_lo.iloc[0] == pytest.approx((2.7 + 13.8) / 2) and both.ci_hi.iloc[0] == pytest.approx((2.9 + 18.7) / 2)
    order = pd.DataFrame([{"stage": "16x16", "reading": r, "comparison": "hsp-dqn - dqn", "n_better": 5, "n_baseline": 5,
                           "mean_better": 97.0, "mean_baseline": 30.0, "difference_pts": 67.0, "ci_lo": lo, "ci_hi": 90.0,
                           "p_improvement": 0.9, "p_lo": 0.8, "p_hi": 1.0, "ordering_holds": h}
                          for r, lo, h in (("g", 30.0, "yes"), ("f", -1.0, "undecided"))])
    line = next(x for x in study.verdict(dist, order, ["g", "f", "a"]) if x.startswith("Over both sizes"))
    assert line == ("Over both sizes (the mean of its 8x8 and 16x16 distances), the reading closest to the paper's "
                    "curves is (g): 9.6 points [8.2, 10.8, conservative]; the others: (f) 13.8. Under it the paper's "
                    "claim holds.")
    assert study.overall_distance(dist[dist.stage == "8x8"]).empty  # no 16x16 distances: no line
    assert not any(x.startswith("Over both sizes") for x in study.verdict(dist[dist.stage == "8x8"], order, ["g"]))


def short_stage(offsets: dict[str, float], seeds: int = 5) -> pd.DataFrame:
    """The short stage's runs: :func:`synthetic` cut to its first 1000 episodes (two of Table 1's blocks)."""
    df = synthetic(offsets, {}, seeds=seeds, noise=0.5).assign(stage="8x8-short", episodes=1000)
    df["run"] = ["8x8-short/" + r.split("/", 1)[1] for r in df.run]
    return df.drop(columns=[c for c in study.block_columns(df) if c not in ("block 1-500", "block 501-1000")])


@pytest.mark.parametrize("offsets, outcome", [({"b": 1.0, "g": 1.0}, "within margin"),
                                              ({"b": 8.0, "g": 1.0}, "ruled out"),
                                              ({"b": 1.0, "g": 8.0}, "partner further")])
def test_the_literal_template_against_its_partner_on_the_short_budget(offsets, outcome):
    df = short_stage(offsets)
    dist = study.distance_table(df, n_boot=300)
    c = study.literal_comparison(df, dist, study.StudyPlan(), n_boot=300)
    assert c is not None and (c["literal"], c["partner"], c["episodes"]) == ("b", "g", 1000)
    assert (c["n_literal"], c["n_partner"]) == (10, 10) and c["outcome"] == outcome
    assert c["ci_lo"] <= c["difference_pts"] <= c["ci_hi"]
    assert c["difference_pts"] == pytest.approx(c["distance_literal"] - c["distance_partner"])
    lines = study.verdict(dist, pd.DataFrame(), [], literal=c)
    line = next(x for x in lines if x.startswith("8x8, first 1000 episodes: the literal Keras template (b)"))
    assert f"against a margin of {c['margin_pts']:.1f}" in line
    assert ("stands in for (b)" in line) == (outcome == "within margin")
    # until the partner (or the literal) has finished runs of both algorithms there is nothing to compare
    half = df[~((df.reading == "g") & (df.algorithm == "hsp-dqn"))]
    assert study.literal_comparison(half, study.distance_table(half, n_boot=100), study.StudyPlan(), n_boot=100) is None


def test_the_seed_curves_draw_one_line_a_run_with_its_greedy_success():
    import matplotlib
    matplotlib.use("Agg")
    rows = [{"stage": "16x16", "reading": r, "algorithm": a, "seed": s, "episode": e, "success": float(s * 10)}
            for r in ("a", "f") for a in ("dqn", "hsp-dqn") for s in range(3 if a == "dqn" else 2)
            for e in (10, 500, 1000)]
    curves = pd.DataFrame(rows)
    df = pd.DataFrame([{"stage": "16x16", "reading": "f", "algorithm": "dqn", "seed": s, "success_pct": 90.0 + s}
                       for s in range(3)])
    fig = study.plot_seed_curves(curves, "16x16", df)
    axes = fig.axes
    assert len(axes) == 4 and [ax.get_title() for ax in axes] == [
        "(a) dqn: 3 seeds", "(a) hsp-dqn: 2 seeds",  # no rows of (a) in the runs frame: no greedy values
        "(f) dqn: 3 seeds\ngreedy success (%): 90, 91, 92", "(f) hsp-dqn: 2 seeds"]
    assert len(axes[2].lines) == 3 + 1  # three runs and the paper's points
    with pytest.raises(study.StudyError, match="no finished runs of stage 8x8"):
        study.plot_seed_curves(curves, "8x8")


def test_blocks_and_cost_tables():
    df = synthetic({"a": 2.0}, {}, seeds=3).assign(wall_s=600.0, population=10, train_steps=60000)
    blocks = study.blocks_vs_paper(df, "8x8", n_boot=200)
    assert len(blocks) == 2 * 4 and (blocks.n == 3).all()
    assert blocks.paper_pct.tolist()[:4] == study.paper_curve(8, "dqn").tolist()
    open_runs = {"8x8/a/8x8/dqn/seed3": study.make_config("a", 8, "dqn", 3, 3000)}
    cost = study.cost_table(df, open_runs).set_index("algorithm")
    assert cost.loc["dqn", "cpu_min_per_run"] == pytest.approx(1.0)  # 600 s over a population of 10
    assert cost.loc["dqn", "cpu_h_open_projected"] == pytest.approx(1 / 60)
    assert cost.loc["hsp-dqn", "open"] == 0
    opened = {**open_runs, "8x8/c/8x8/dqn/seed0": study.make_config("c", 8, "dqn", 0, 3000)}
    first, workers = study.status_totals(study.cost_table(df, opened)).splitlines()
    assert first == ("total: 6 runs finished (0.1 CPU-h), 2 open: 1 projected at 0.0 CPU-h, "
                     "1 without an estimate (no finished run of their cell or its reference)")
    assert workers.endswith("1: 0.0 h, 2: 0.0 h, 4: 0.0 h, 8: 0.0 h, 16: 0.0 h")


def test_open_variant_cells_are_estimated_from_their_reference_and_projected_per_worker_count():
    """A variant cell with no finished run takes its per-run cost from the reference cell (same size, reading,
    algorithm); N workers need at least the CPU-hours over N and at least the longest run."""
    ref = synthetic({"g": 2.0}, {}, seeds=4).assign(stage="16x16", size=16, variant="", wall_s=3600.0, population=1,
                                                    train_steps=300000)
    plan = study.StudyPlan(factorial_seeds=6)
    runs = study.stage_runs(plan, study.FACTORIAL_STAGE)
    assert len(runs) == 12 and all(study.variant_of(n) in ("eps_resets=schedule", "eps_resets=none") for n in runs)
    table = study.cost_table(ref.iloc[:0], runs, ref).set_index("algorithm")
    assert table.loc["dqn", "variant"] == "eps_resets=schedule" and table.loc["dqn", "open"] == 6
    assert table.loc["dqn", "cpu_min_per_run"] == pytest.approx(60.0)
    assert table.loc["dqn", "estimated_from"] == "4 runs of 16x16/g/dqn"
    first, workers = study.status_totals(table.reset_index()).splitlines()
    assert first == "total: 0 runs finished (0.0 CPU-h), 12 open: 12 projected at 12.0 CPU-h"
    assert workers.endswith("1: 12.0 h, 2: 6.0 h, 4: 3.0 h, 8: 1.5 h, 16: 1.0 h")  # 16 workers: the longest run, 1 h


def test_a_run_resumed_under_other_semantics_is_recorded_as_mixed_and_refused(tmp_path, monkeypatch):
    cfg = study.make_config("a", 8, "dqn", 0, 6, {"checkpoint_every": 3})
    Trainer(cfg, tmp_path).train(progress=False, resume=False, stop_after=3)
    monkeypatch.setattr(rundir, "TRAINING_SEMANTICS", "hsp-train-99")  # the semantics changed between the two parts
    summary = Trainer(cfg, tmp_path).train(progress=False)
    assert summary["episodes"] == 6 and summary["semantics"] == "mixed"
    with pytest.raises(study.StaleRunError, match=r"\(mixed; today's 'hsp-train-99'\)"):
        rundir.is_finished(tmp_path, cfg)


def test_the_runner_knows_the_reading_keys():
    from hsp_lib.kit import checks

    assert checks.READING_KEYS == tuple(study.READINGS)
    with pytest.raises(ValueError, match=r"parameter 'readings_8': must be a non-empty list, each one of .*got \['a', 'z'\]"):
        checks.check_values("08_open_choices", {"readings_8": ["a", "z"]})
    checks.check_values("02_training", {"loss_reduction": "keras_per_sample"})  # every reading is accepted


def test_the_paper_profile_trains_the_reading_it_names():
    """study.PROFILE_READING is the one place that names the paper profile's reading: notebook 02's defaults
    are that reading, and the paper profile overrides none of its fields."""
    from hsp_lib.kit import notebooks

    ((_, params, effective, _),) = notebooks.plan(["02_training"], "paper", [])
    fields = dict(study.READINGS[study.PROFILE_READING].fields)
    assert {k: effective[k] for k in fields} == fields
    declared = notebooks.parameters("02_training")
    assert {k: declared[k].default for k in fields} == fields and not set(params) & set(fields)
    assert [k for k, r in study.READINGS.items() if "paper profile since the study" in r.name] == [study.PROFILE_READING]


def test_status_of_a_stage_with_no_finished_run(tmp_path):
    runs = study.stage_runs(study.StudyPlan(readings_8=("a", "f"), seeds_8=3), "8x8")
    table = study.status_table(runs, tmp_path)
    assert set(zip(table.reading, table.algorithm)) == {(r, a) for r in "af" for a in ("dqn", "hsp-dqn")}
    assert (table.open == 3).all()
    assert study.status_totals(table) == (
        "total: 0 runs finished (0.0 CPU-h), 12 open: 12 without an estimate (no finished run of their cell or its reference)")


def test_an_empty_study_root_with_nothing_to_train_is_one_clear_error(tmp_path):
    runs = study.stage_runs(study.StudyPlan(readings_8=("a",), seeds_8=1), "8x8")
    finished, _ = study.split_runs(runs, tmp_path)
    with pytest.raises(study.StudyError, match=rf"study_root '{tmp_path}': no finished study run there.*results/study/runs"):
        study.require_runs(finished, tmp_path, train=False)
    study.require_runs(finished, tmp_path, train=True)  # training will fill it
    study.require_runs(["8x8/a/8x8/dqn/seed0"], tmp_path, train=False)


def test_training_one_algorithm_of_a_stage_keeps_only_its_runs():
    from hsp_lib.rl.study.cli import only_algorithm
    runs = study.stage_runs(study.StudyPlan(readings_8=("a", "f"), seeds_8=2), "8x8")
    kept = only_algorithm(runs, "hsp-dqn")
    assert len(kept) == 4 and {c.algorithm for c in kept.values()} == {"hsp-dqn"}
    assert set(kept) < set(runs)
    with pytest.raises(study.StudyError, match=r"--algorithm 'hsp'.*dqn, hsp-dqn"):
        only_algorithm(runs, "hsp")


def test_cell_tables_print_per_seed_values_rounded():
    from hsp_lib.kit.record import markdown_table
    t = study.cell_table(synthetic({"a": 2.0}, {("a", "dqn"): [0.0, 93.4615384, 99.7435897]}, seeds=3),
                         ["success_pct"], n_boot=100)
    row = markdown_table(t, floatfmt=".2f").splitlines()[2]
    assert row.endswith("| 0, 93.46, 99.74 |")


# ----------------------------------------------------------------------------- the reviewer's questions
def synthetic16(success: dict[tuple[str, str], list[float]]) -> pd.DataFrame:
    """16x16 runs with the given greedy success per (reading, algorithm) and seed, block success the paper's
    plus a per-seed offset (DQN's seeds spread 10 points apart, HSP-DQN's 1)."""
    rows = []
    for (reading, algo), values in success.items():
        ref = study.paper_curve(16, algo) if algo in study.paper_algorithms(16) else study.paper_curve(16, "dqn")
        for s, v in enumerate(values):
            row = {"run": f"16x16/{reading}/16x16/{algo}/seed{s}", "stage": "16x16", "reading": reading, "size": 16,
                   "algorithm": algo, "seed": s, "episodes": 8000, "success_pct": v}
            for b, p in ref.items():
                row[b] = float(p + (10.0 if algo == "dqn" else 1.0) * s)
            rows.append(row)
    return pd.DataFrame(rows)


def test_hsp_minus_dqn_tests_exact_permutation_and_iqm():
    df = pd.concat([synthetic16({("a", "dqn"): [1.0, 2.0, 3.0], ("a", "hsp-dqn"): [4.0, 5.0, 6.0]}),
                    synthetic({"a": 0.0}, {("a", "dqn"): [50.0] * 4, ("a", "hsp-dqn"): [60.0] * 4}, seeds=4)])
    t = study.hsp_minus_dqn_tests(df, n_boot=200)
    assert list(t.stage) == ["16x16", "8x8"]  # the larger grid first
    r = t.iloc[0]
    assert (r.n_better, r.n_baseline, r.exact) == (3, 3, True)
    assert r.difference_pts == pytest.approx(3.0) and r.p_permutation == pytest.approx(0.1)
    assert r.iqm_better == pytest.approx(5.0) and r.iqm_better_lo <= 5.0 <= r.iqm_better_hi
    assert t.iloc[1].p_permutation == pytest.approx(2 / 70)  # 4 against 4, all DQN below all HSP-DQN
    assert study.hsp_minus_dqn_tests(df, sizes=(32,)).empty


def test_solved_share_with_its_exact_interval():
    df = synthetic16({("a", "hsp-dqn"): [95.0, 99.0, 90.0, 92.0, 97.0], ("a", "dqn"): [10.0, 95.0, 50.0, 20.0, 30.0]})
    t = study.solved_share(df).set_index("algorithm")
    assert (t.loc["hsp-dqn", "solved"], t.loc["hsp-dqn", "n"]) == (5, 5)  # 90 counts as solved
    assert t.loc["hsp-dqn", "cp_lo_pct"] == pytest.approx(100 * 0.025 ** 0.2, abs=1e-4)  # 47.8: 5 of 5 is not proof
    assert t.loc["dqn", "share_pct"] == pytest.approx(20.0) and t.loc["dqn", "cp_hi_pct"] < 100


def test_the_paper_run_among_the_seeds_not_in_the_mean_interval():
    paper = study.paper_greedy(16, "hsp-dqn")  # 97.95
    df = synthetic16({("a", "hsp-dqn"): [20.0, 25.0, 30.0, 35.0, 96.0], ("a", "dqn"): [56.0, 57.0, 58.0, 55.0, 60.0],
                      ("a", "hsp-gated"): [50.0] * 5})
    t = study.paper_run_placement(df, n_boot=500).set_index("algorithm")
    assert set(t.index) == {"dqn", "hsp-dqn"}  # Table 9 gives no gated variant
    h = t.loc["hsp-dqn"]
    assert h.paper_pct == paper and h.paper_quantile == 1.0 and h.nearest_seed_pct == 96.0
    assert h.nearest_dist_pts == pytest.approx(paper - 96.0) and bool(h.seed_within_5_pts)
    assert h.paper_in_ci == "no"  # the old flag: outside the mean's interval, yet one seed is within 2 points
    assert t.loc["dqn", "paper_quantile"] == pytest.approx(0.4)  # 56.67 above 55 and 56, below the rest


def test_floors_per_algorithm_beside_the_pooled_one():
    df = synthetic16({("a", "dqn"): [0.0] * 3, ("a", "hsp-dqn"): [0.0] * 3})
    t = study.distance_floors_by_algorithm(df).set_index("algorithm")
    # seeds 0, 1, 2 offset by 10 s (DQN) or s (HSP-DQN) points on every block: pairs differ by 10, 20, 10 / 1, 2, 1
    assert t.loc["dqn", "floor_pts"] == pytest.approx(40 / 3) and t.loc["hsp-dqn", "floor_pts"] == pytest.approx(4 / 3)
    assert t.loc["dqn", "pooled_floor_pts"] == pytest.approx((40 / 3 + 4 / 3) / 2)
    pooled = study.distance_table(df, n_boot=100).floor_pts.iloc[0]
    assert pooled == pytest.approx(t.loc["dqn", "pooled_floor_pts"])
    assert t.loc["hsp-dqn", "ratio"] == pytest.approx(1.0 / (4 / 3))  # mean |offset| 1 over the floor


def test_the_papers_epsilon_per_block():
    dqn, hsp = study.paper_epsilon(16, "dqn"), study.paper_epsilon(16, "hsp-dqn")
    assert len(dqn) == len(hsp) == 9 and dqn.block.iloc[1] == "501-1000" and dqn["first"].iloc[1] == 501
    assert dqn.paper_eps_end.iloc[-1] == 0.018 and hsp.paper_eps_end.iloc[-1] == 0.178  # the text's final values
    assert study.paper_epsilon(8, "hsp-dqn").paper_eps_start.tolist() == [1, 0.8, 0.8, 0.485]


def test_epsilon_evidence_reads_the_logs_at_the_paper_blocks(tiny_study, monkeypatch):
    root, runs = tiny_study
    fake = pd.DataFrame({"block": ["1-3", "4-6", "7-9"], "first": [1, 4, 7], "last": [3, 6, 9],
                         "paper_eps_start": [1.0, 0.5, 0.2], "paper_eps_end": [0.6, 0.3, 0.1]})
    monkeypatch.setattr(study.evidence, "paper_epsilon", lambda size, algo: fake)
    t = study.epsilon_evidence(runs, root, sizes=(8,))
    assert set(t.algorithm) == {"dqn", "hsp-dqn"}
    d = t[t.algorithm == "dqn"].set_index("block")
    assert list(d.index) == ["1-3", "4-6", "final"]  # the runs train 6 episodes: block 7-9 is not reached
    log = pd.read_csv(root / "8x8/a/8x8/dqn/seed0/log.csv.gz").set_index("episode").epsilon
    assert d.loc["4-6", "kit_eps_start"] == pytest.approx(log.loc[4]) and d.loc["1-3", "kit_eps_end"] == pytest.approx(log.loc[3])
    final = json.loads((root / "8x8/a/8x8/dqn/seed0/summary.json").read_text())["final_epsilon"]
    assert d.loc["final", "kit_eps_end"] == pytest.approx(final) and d.loc["final", "paper_eps_end"] == 0.3


def test_provenance_of_every_reading_and_rule():
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    t = study.provenance_table(repo)
    if t.empty:
        pytest.skip(t.attrs["note"])
    readings = t[t.kind == "reading"]
    assert set(readings.item) == {f"reading ({k})" for k in study.READINGS}
    assert readings.commit.str.fullmatch(r"[0-9a-f]{10}").all()
    assert set(t[t.kind == "rule"].item) == set(study.PROVENANCE_RULES)
    assert {"runs_8x8", "runs_16x16", "results_at_commit"} <= set(t.columns)


def test_provenance_counts_finished_runs_only_not_one_committed_open(tmp_path):
    import subprocess

    def git(*args):
        subprocess.run(["git", "-C", str(tmp_path), "-c", "user.name=t", "-c", "user.email=t@t", *args], check=True,
                       capture_output=True)

    git("init", "-q")
    (tmp_path / "code.py").write_text('Reading("a"\nX_RULE = 1\n')
    for seed, files in ((0, ("summary.json", "qvalues.csv.gz")), (1, ("summary.json", "checkpoint.pt"))):
        d = tmp_path / f"results/study/runs/16x16/a/16x16/dqn/seed{seed}"
        d.mkdir(parents=True)
        for f in files:
            (d / f).write_text("{}")
    git("add", "-A")
    git("commit", "-q", "-m", "one finished run, one open")
    t = study.provenance_table(tmp_path, readings=["a"], rules={"X_RULE (a rule)": "X_RULE = "}).set_index("item")
    assert t.loc["X_RULE (a rule)", "runs_16x16"] == 1 and t.loc["reading (a)", "results_at_commit"] == "16x16/a/16x16: 1"


def test_provenance_without_git_is_an_empty_frame_with_a_note(tmp_path):
    t = study.provenance_table(tmp_path)
    assert t.empty and "no git history" in t.attrs["note"]


def test_the_claim_table_and_provenance_sentences():
    df = synthetic16({("a", "dqn"): [1.0, 2.0, 3.0], ("a", "hsp-dqn"): [94.0, 95.0, 60.0]})
    t = study.claim_table(study.hsp_minus_dqn_tests(df, n_boot=200), study.solved_share(df))
    assert len(t) == 1 and t.reading.iloc[0] == "a" and "exact" in t.p_permutation.iloc[0]
    assert t.filter(like="solved").iloc[0].tolist()[0].startswith("2/3")
    prov = pd.DataFrame([{"item": "rule x", "kind": "rule", "commit": "abc", "date": "2026-01-01T00:00:00",
                          "runs_8x8": 4, "runs_16x16": 0}, {"item": "rule y", "kind": "rule", "commit": "def",
                          "date": "2026-01-02T00:00:00", "runs_8x8": 4, "runs_16x16": 3}])
    words = study.provenance_words(prov)
    assert "before any 16x16 run" in words[0] and "after 3 16x16 runs" in words[1]
