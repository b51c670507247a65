"""The variant stages: their runs and names, the factorial's effects, the 8x8 screen's rule, the comparisons
of a variant with its reference cell."""
import numpy as np
import pandas as pd
import pytest

from hsp_lib.rl import study
from hsp_lib.rl.agent import DQNConfig


def frame(cells):
    """Runs frame rows: ``{(stage, algorithm, variant): [greedy success per seed]}``, reading g."""
    rows = []
    for (stage, algo, variant), values in cells.items():
        for s, v in enumerate(values):
            rows.append({"stage": stage, "reading": "g", "variant": variant, "algorithm": algo, "seed": s,
                         "size": 8 if stage.startswith("8x8") else 16, "success_pct": float(v),
                         "block <1-500>": float(v) / 2, "block <501-1000>": float(v)})
    return pd.DataFrame(rows)


def test_the_factorial_runs_keep_their_names_and_configs():
    """The committed checkpoints of the factorial resume only if names and configs stay what they were."""
    runs = study.stage_runs(study.StudyPlan(), study.FACTORIAL_STAGE)
    assert len(runs) == 20
    cfg = runs["16x16-factorial/g/16x16/dqn/eps_resets=schedule/seed0"]
    assert cfg == study.make_config("g", 16, "dqn", 0, 8000, {"checkpoint_every": 250, "eps_resets": "schedule"})
    assert runs["16x16-factorial/g/16x16/hsp-dqn/eps_resets=none/seed9"].eps_resets == "none"


def test_the_screen_and_choices_stages():
    plan = study.StudyPlan()
    screen = study.stage_runs(plan, study.SCREEN_STAGE)
    assert len(screen) == 3 * 2 * 10
    cfg = screen["8x8-template/g/8x8/hsp-dqn/rms_eps_in_sqrt=True/seed3"]
    assert cfg.size == 8 and cfg.n_episodes == 3000 and cfg.rms_eps_in_sqrt and cfg.loss_reduction == "keras_batched"
    assert screen["8x8-template/g/8x8/dqn/update_on_last_step=False/seed0"].update_on_last_step is False
    assert DQNConfig().init == "torch" and DQNConfig().update_on_last_step and not DQNConfig().rms_eps_in_sqrt
    choices = study.variant_runs(plan, study.CHOICES_STAGE)  # before the screen: the floor and the initialisation
    cells = {(c.algorithm, study.variant_of(n)) for n, c in choices.items()}
    assert cells == {(a, v) for a in ("dqn", "hsp-dqn") for v in ("eps_min=0.01", "init=keras")}
    assert sum(1 for n in choices if "/dqn/init=keras/" in n) == 10 and sum(1 for n in choices if "/hsp-dqn/init=keras/" in n) == 5
    assert choices["16x16-choices/g/16x16/dqn/eps_min=0.01/seed9"].eps_min == 0.01
    carried = study.variant_runs(plan, study.CHOICES_STAGE, ["update_on_last_step=False"])
    assert len(carried) == len(choices) + 15
    with pytest.raises(study.StudyError, match="'eps_min=0.01' is not a template variant"):
        study.variant_runs(plan, study.CHOICES_STAGE, ["eps_min=0.01"])
    assert study.variant_of("8x8/g/8x8/dqn/seed0") == "" and study.variant_of("8x8-template/g/8x8/dqn/init=keras/seed0") == "init=keras"


def test_the_conditional_cell_is_reading_a_dqn_with_hsps_resets():
    runs = study.stage_runs(study.StudyPlan(), study.RESETS_A_STAGE)
    assert len(runs) == 10 and {c.algorithm for c in runs.values()} == {"dqn"}
    cfg = runs["16x16-a-resets/a/16x16/dqn/eps_resets=schedule/seed9"]
    assert cfg == study.make_config("a", 16, "dqn", 9, 8000, {"checkpoint_every": 250, "eps_resets": "schedule"})
    assert cfg.eps_decay_per == "episode" and cfg.loss_reduction == "sum"  # (a), not the profile's reading
    assert len(study.stage_runs(study.StudyPlan(resets_a_seeds=3), study.RESETS_A_STAGE)) == 3
    with pytest.raises(ValueError, match="resets_a_seeds"):
        study.StudyPlan(resets_a_seeds=0)


def test_resets_by_reading_compares_within_each_reading_only():
    rows = []
    cells = {("16x16", "g", "dqn", ""): [0, 10, 20], (study.FACTORIAL_STAGE, "g", "dqn", "eps_resets=schedule"): [40, 50, 60],
             ("16x16", "g", "hsp-dqn", ""): [90, 90, 90], ("16x16", "a", "dqn", ""): [70, 80, 90],
             (study.RESETS_A_STAGE, "a", "dqn", "eps_resets=schedule"): [60, 70, 80], ("16x16", "a", "hsp-dqn", ""): [40, 50, 60],
             (study.FACTORIAL_STAGE, "a", "dqn", "eps_resets=schedule"): [100, 100, 100]}  # not a cell of (a): ignored
    for (stage, reading, algo, variant), values in cells.items():
        rows += [{"stage": stage, "reading": reading, "algorithm": algo, "variant": variant, "seed": i,
                  "success_pct": float(v)} for i, v in enumerate(values)]
    t = study.resets_by_reading(pd.DataFrame(rows), n_boot=200).set_index(["reading", "comparison"])
    assert t.loc[("g", "dqn with resets - dqn"), "difference_pts"] == pytest.approx(40.0)
    assert t.loc[("g", "hsp-dqn - dqn with resets"), "difference_pts"] == pytest.approx(40.0)
    assert t.loc[("a", "dqn with resets - dqn"), "difference_pts"] == pytest.approx(-10.0)
    assert t.loc[("a", "hsp-dqn - dqn with resets"), "difference_pts"] == pytest.approx(-20.0)
    assert t.loc[("a", "dqn with resets - dqn"), "per_seed_first"] == "60 70 80" and bool(t.exact.all())
    assert study.resets_by_reading(pd.DataFrame(rows[:3])).empty  # one cell alone compares nothing


def test_the_profile_readings_16x16_cells_get_their_seeds():
    plan = study.StudyPlan()
    assert dict(plan.profile_seeds_16) == {"dqn": 20, "hsp-dqn": 10}
    with pytest.raises(ValueError, match="profile_seeds_16"):
        study.StudyPlan(profile_seeds_16={"dqn": 0})


def test_factorial_effects_are_the_contrasts_of_the_four_cell_means():
    un, ur, hn, hr = [0, 10, 20, 30], [20, 30, 40, 50], [50, 60, 70, 80], [90, 95, 100, 85]
    df = frame({("16x16", "dqn", ""): un, (study.FACTORIAL_STAGE, "dqn", "eps_resets=schedule"): ur,
                ("16x16", "hsp-dqn", ""): hr, (study.FACTORIAL_STAGE, "hsp-dqn", "eps_resets=none"): hn})
    m = {k: float(np.mean(v)) for k, v in dict(un=un, ur=ur, hn=hn, hr=hr).items()}
    eff = study.factorial_effects(df, n_boot=2000).set_index("effect")
    est = eff.estimate_pts
    whole = est.filter(like="paper's comparison").iloc[0]
    alone, on_top = est.filter(like="curriculum alone").iloc[0], est.filter(like="resets on top").iloc[0]
    assert whole == pytest.approx(m["hr"] - m["un"]) and alone + on_top == pytest.approx(whole)
    assert est.filter(like="main effect of the curriculum").iloc[0] == pytest.approx((m["hr"] + m["hn"] - m["ur"] - m["un"]) / 2)
    assert est.filter(like="main effect of the resets").iloc[0] == pytest.approx((m["hr"] + m["ur"] - m["hn"] - m["un"]) / 2)
    assert est.filter(like="interaction").iloc[0] == pytest.approx((m["hr"] - m["ur"]) - (m["hn"] - m["un"]))
    assert (eff.ci_lo <= eff.estimate_pts).all() and (eff.estimate_pts <= eff.ci_hi).all() and eff.complete.all()
    assert eff.p_permutation.iloc[0] == "0.0286 (exact)"  # 4 against 4 seeds, fully separated: 2 of 70 splits
    cells = study.factorial_cells(df, n_boot=200)
    assert cells.per_seed.tolist() == ["0 10 20 30", "20 30 40 50", "90 95 100 85", "50 60 70 80"]
    assert cells.solved.iloc[2] == "3/4 [19%, 99%]"
    partial = study.factorial_effects(df[df.stage == "16x16"], n_boot=200)
    assert not partial.complete.any() and partial.estimate_pts.iloc[0] == pytest.approx(m["hr"] - m["un"])
    assert partial.estimate_pts.iloc[1:].isna().all()


def test_the_screen_rules_out_a_variant_only_inside_the_margin_for_both_algorithms_and_measures():
    plan = study.StudyPlan(screen_seeds=4)
    ref = {("8x8", a, ""): [98, 99, 100, 99] for a in ("dqn", "hsp-dqn")}
    same = {(study.SCREEN_STAGE, a, "rms_eps_in_sqrt=True"): [99, 98, 100, 99] for a in ("dqn", "hsp-dqn")}
    worse = {(study.SCREEN_STAGE, "dqn", "update_on_last_step=False"): [60, 70, 99, 80],
             (study.SCREEN_STAGE, "hsp-dqn", "update_on_last_step=False"): [99, 98, 100, 99]}
    half = {(study.SCREEN_STAGE, "dqn", "init=keras"): [99, 98, 100, 99]}
    t = study.template_screen(frame({**ref, **same, **worse, **half}), plan, n_boot=2000)
    carried = t.groupby("variant").carried.first()
    assert not carried["rms_eps_in_sqrt=True"] and carried["update_on_last_step=False"] and carried["init=keras"]
    assert t[t.variant == "rms_eps_in_sqrt=True"].screened.all() and not t[t.variant == "init=keras"].screened.all()
    row = t[(t.variant == "update_on_last_step=False") & (t.algorithm == "dqn") & (t.measure == "success_pct")].iloc[0]
    assert row.difference_pts == pytest.approx(np.mean([60, 70, 99, 80]) - 99) and not row.within_margin


def test_variant_comparisons_and_the_reading_tables_leave_variants_out():
    df = frame({("16x16", "dqn", ""): [0, 50, 100], ("16x16", "hsp-dqn", ""): [90, 95, 100],
                (study.CHOICES_STAGE, "dqn", "eps_min=0.01"): [80, 90, 100],
                (study.CHOICES_STAGE, "hsp-dqn", "eps_min=0.01"): [95, 96, 97]})
    t = study.variant_comparisons(df, study.CHOICES_STAGE, "16x16").set_index("comparison")
    assert t.loc["dqn: variant - reference", "difference_pts"] == pytest.approx(40.0)
    assert t.loc["hsp-dqn - dqn under the variant", "difference_pts"] == pytest.approx(6.0)
    assert t.loc["dqn: variant - reference", "per_seed_reference"] == "0 50 100"
    assert len(study.plain(df)) == 6
    tests = study.hsp_minus_dqn_tests(df.assign(success_pct=df.success_pct), sizes=(16,), n_boot=200)
    assert list(tests.stage) == ["16x16"]  # the choices stage's variants are not a reading's comparison


def test_the_step_distance_is_the_mean_relative_difference_from_the_papers_step_counts():
    rows = []
    for algo in ("dqn", "hsp-dqn"):
        paper = study.paper_steps(8, algo)
        for s, f in enumerate((1.1, 1.3)):  # the seeds take 10% and 30% more steps than the paper in every block
            rows.append({"stage": "8x8", "reading": "g", "variant": "", "algorithm": algo, "seed": s, "size": 8,
                         "episodes": 3000, **{c: f * v for c, v in paper.items()}})
    t = study.step_distance_table(pd.DataFrame(rows), n_boot=500).iloc[0]
    assert t.step_distance_pct == pytest.approx(20.0) and t.floor_pct == pytest.approx(20.0)
    assert t.kit_over_paper_dqn == pytest.approx(1.2) and t.ci_lo <= 20.0 <= t.ci_hi
    assert list(study.paper_steps(8, "dqn").index) == ["steps 1-500", "steps 501-1000", "steps 1001-2000", "steps 2001-3000"]


def test_the_headline_decides_each_claim_by_the_permutation_test_and_defines_readings_once():
    from hsp_lib.rl.study.report import decide, epsilon_match, headline

    assert decide(5.0, 0.01) == "holds" and decide(-5.0, 0.01) == "reversed" and decide(50.0, 0.06) == "not decided"
    tests = pd.DataFrame([{"stage": "16x16", "reading": "g", "difference_pts": 54.4, "ci_lo": 29.5, "ci_hi": 78.8,
                           "p_permutation": 0.016, "exact": True, "n_better": 5, "n_baseline": 10},
                          {"stage": "16x16", "reading": "f", "difference_pts": 30.1, "ci_lo": 2.1, "ci_hi": 59.4,
                           "p_permutation": 0.155, "exact": False, "n_better": 5, "n_baseline": 10}])
    eps = pd.DataFrame([{"stage": "16x16", "reading": r, "algorithm": "dqn", "block": "1-500", "paper_eps_start": 1.0,
                         "kit_eps_start": 1.0, "paper_eps_end": 0.779, "kit_eps_end": end} for r, end in (("a", 0.7788), ("g", 0.001))])
    assert epsilon_match(eps).set_index("reading").matches.to_dict() == {"a": True, "g": False}
    effects = study.factorial_effects(pd.DataFrame(columns=["stage", "reading", "variant", "algorithm", "seed", "success_pct"]))
    lines = headline(tests, eps, pd.DataFrame(), effects, pd.DataFrame(), pd.DataFrame(), pd.DataFrame(),
                     {"16x16": (65, 75), study.FACTORIAL_STAGE: (0, 20)}, "g")
    text = "\n".join(lines)
    assert lines[0].startswith("**Status: partial.**") and "16x16-factorial 0/20 runs finished" in lines[0]
    assert "+54.4 points [+29.5, +78.8], p = 0.016 (exact; 5 HSP-DQN, 10 DQN seeds): **holds**" in text
    assert "p = 0.155 (Monte Carlo; 5 HSP-DQN, 10 DQN seeds): **not decided**" in text
    assert "exact permutation" not in text  # the test's kind is said per claim
    assert text.count("(g) [") == 1 and text.count("(a) [") == 1  # each reading defined where first used
    assert "is what (a) [" in text and "(g) is up to 0.778 off" in text
    assert "**The mechanism**" in text and "not answered yet" in text


def test_reading_differences_give_every_pair_with_an_interval():
    rows = []
    for reading, shift, greedy in (("f", 0.0, 60.0), ("g", 10.0, 90.0)):
        for algo in ("dqn", "hsp-dqn"):
            paper = study.paper_curve(8, algo)
            for s in range(4):
                rows.append({"stage": "8x8", "reading": reading, "variant": "", "algorithm": algo, "seed": s, "size": 8,
                             "episodes": 3000, "success_pct": greedy + s, **{c: min(100.0, v + shift) for c, v in paper.items()}})
    t = study.reading_differences(pd.DataFrame(rows), n_boot=500)
    dist = t[t.measure == "distance to the paper's blocks"].iloc[0]
    assert (dist["first"], dist["second"]) == ("f", "g") and dist.difference_pts < 0 and dist.excludes_0
    greedy = t[(t.measure == "greedy success") & (t.algorithm == "dqn")].iloc[0]
    assert greedy.difference_pts == pytest.approx(-30.0) and greedy.ci_lo < -30.0 < greedy.ci_hi and greedy.n == "4 / 4"


def test_open_runs_train_seed_by_seed_across_cells(tmp_path, monkeypatch):
    """A study cut short (``max_runs``, or stopped) leaves its cells balanced: every cell's seed 0 first."""
    import contextlib

    from hsp_lib.rl import sweep

    calls = []
    monkeypatch.setattr(sweep, "ray_session", lambda *a, **k: contextlib.nullcontext())
    monkeypatch.setattr(sweep, "run", lambda group, *a, **k: calls.append(list(group)) or type("R", (), {"trained": list(group)})())
    runs = study.stage_runs(study.StudyPlan(factorial_seeds=3), study.FACTORIAL_STAGE)
    trained = study.train(runs, tmp_path, max_runs=4)
    assert [study.variant_of(n) + f"/{runs[n].seed}" for n in trained] == [
        "eps_resets=schedule/0", "eps_resets=none/0", "eps_resets=schedule/1", "eps_resets=none/1"]
    assert [len(c) for c in calls] == [2, 2]  # a wave per seed: the sweep's own longest-first order cannot skip ahead
    calls.clear()
    assert len(study.train(runs, tmp_path, balanced=False)) == 6 and [len(c) for c in calls] == [6]


def test_the_status_of_every_stage_at_once(tmp_path, capsys):
    assert study.main(["all", "--status", "--root", str(tmp_path)]) == 0
    out = capsys.readouterr().out.splitlines()
    n = len(study.STAGES) + len(study.VARIANT_STAGES)
    assert [line.split(":")[0] for line in out[:n]] == [*study.STAGES, *study.VARIANT_STAGES]
    assert out[2] == "16x16: not planned yet (no 8x8 results to choose the 16x16 readings from)"
    assert out[n].startswith("total: 0 runs finished (0.0 CPU-h)") and "without an estimate" in out[n]
    assert study.main(["all", "--root", str(tmp_path)]) == 2
    assert "'all' is for --status only" in capsys.readouterr().err


def test_contradictions_name_the_papers_numbers_by_their_rules():
    from hsp_lib.rl.study.report import contradictions

    tests = pd.DataFrame([{"stage": "16x16", "reading": "a", "difference_pts": -31.5, "p_permutation": 0.012},
                          {"stage": "16x16", "reading": "g", "difference_pts": 54.4, "p_permutation": 0.016}])
    eps = pd.DataFrame([{"stage": "16x16", "reading": r, "algorithm": "dqn", "block": "1-500", "paper_eps_start": 1.0,
                         "kit_eps_start": 1.0, "paper_eps_end": 0.779, "kit_eps_end": end} for r, end in (("a", 0.7788), ("g", 0.001))])
    placement = pd.DataFrame([
        {"stage": "16x16", "reading": "a", "algorithm": "dqn", "n": 5, "paper_pct": 56.67, "paper_quantile": 0.0,
         "nearest_dist_pts": 38.3, "seed_within_5_pts": False},
        {"stage": "16x16", "reading": "g", "algorithm": "dqn", "n": 10, "paper_pct": 56.67, "paper_quantile": 0.6,
         "nearest_dist_pts": 12.8, "seed_within_5_pts": False}])
    eight = pd.DataFrame([{"stage": "8x8", "reading": "d", "difference_pts": 1.0, "p_permutation": 0.5}])
    c = contradictions(pd.concat([tests, eight]), eps, placement).set_index("reading").contradicts
    assert list(c.index) == ["a", "g"]  # the 8x8 stage's readings are not 16x16 rows
    assert c["a"] == "Table 9's ordering (reversed); Table 9's DQN 56.67% (below all 5 seeds, the nearest 38.3 points away)"
    assert c["g"] == "the printed epsilon (up to 0.778 off)"  # the paper's DQN value lies between (g)'s seeds


def test_a_partial_factorial_reports_what_its_finished_cells_give():
    from hsp_lib.rl.study.report import headline

    df = frame({("16x16", "dqn", ""): [0, 50, 100], ("16x16", "hsp-dqn", ""): [90, 95, 100],
                (study.FACTORIAL_STAGE, "dqn", "eps_resets=schedule"): [29, 97]})
    lines = headline(pd.DataFrame(), pd.DataFrame(), pd.DataFrame(), study.factorial_effects(df, n_boot=200),
                     pd.DataFrame(), pd.DataFrame(), pd.DataFrame(), {study.FACTORIAL_STAGE: (2, 20)}, "g")
    mech = next(x for x in lines if x.startswith("**The mechanism**"))
    assert "not answered yet, a cell has fewer than 5 finished seeds" in mech
    assert "resets, uniform starts: DQN with resets - DQN +13.0 points" in mech
    assert "(seeds 2 / 3, p = " in mech and "curriculum alone" not in mech  # that cell has no runs yet


def test_the_mechanism_is_answered_once_every_cell_has_its_minimum_of_seeds():
    from hsp_lib.rl.study.report import MIN_FACTORIAL_SEEDS, headline

    n = MIN_FACTORIAL_SEEDS
    cells = {("16x16", "dqn", ""): [10] * n, (study.FACTORIAL_STAGE, "dqn", "eps_resets=schedule"): [30] * n,
             ("16x16", "hsp-dqn", ""): [95] * n, (study.FACTORIAL_STAGE, "hsp-dqn", "eps_resets=none"): [90] * (n - 1)}
    args = (pd.DataFrame(), pd.DataFrame(), pd.DataFrame(), {}, "g")

    def mech(cells):
        lines = headline(pd.DataFrame(), pd.DataFrame(), pd.DataFrame(), study.factorial_effects(frame(cells), n_boot=200), *args)
        return next(x for x in lines if x.startswith("**The mechanism**"))

    assert "not answered yet" in mech(cells)
    cells[(study.FACTORIAL_STAGE, "hsp-dqn", "eps_resets=none")] = [90] * n
    assert "splits into the start curriculum alone +80.0" in mech(cells) and "resets on top +5.0" in mech(cells)


def test_the_headline_gives_the_resets_for_dqn_per_reading():
    from hsp_lib.rl.study.report import headline

    resets = pd.DataFrame([{"reading": "g", "comparison": "dqn with resets - dqn", "n": "6 / 15", "difference_pts": 40.0,
                            "ci_lo": 8.1, "ci_hi": 67.5, "p_permutation": 0.047, "exact": True},
                           {"reading": "g", "comparison": "hsp-dqn - dqn with resets", "n": "10 / 6", "difference_pts": 11.0,
                            "ci_lo": -1.4, "ci_hi": 34.2, "p_permutation": 0.25, "exact": True}])
    args = (pd.DataFrame(), pd.DataFrame(), pd.DataFrame(), pd.DataFrame(), pd.DataFrame(), pd.DataFrame(), pd.DataFrame(), {}, "g")
    line = next(x for x in headline(*args, resets=resets) if x.startswith("**HSP's epsilon resets given to DQN"))
    assert "+40.0 points [+8.1, +67.5], p = 0.047 (exact; seeds 6 / 15)" in line and "+11.0" not in line
    assert not any(x.startswith("**HSP's epsilon resets") for x in headline(*args))
    few = pd.concat([resets, pd.DataFrame([{"reading": "a", "comparison": "dqn with resets - dqn", "n": "1 / 10",
                                           "difference_pts": -3.0, "ci_lo": -9.0, "ci_hi": 2.0, "p_permutation": 0.9,
                                           "exact": True}])])
    line = next(x for x in headline(*args, resets=few) if x.startswith("**HSP's epsilon resets given to DQN"))
    assert "+40.0 points" in line and "not answered yet (seeds 1 / 10; at least 5 a cell)" in line and "-3.0" not in line


def test_the_headline_quotes_no_interval_for_a_choice_with_too_few_seeds():
    from hsp_lib.rl.study.report import MIN_FACTORIAL_SEEDS, headline

    def line(n):
        choices = pd.DataFrame([{"variant": "eps_min=0.01", "comparison": "dqn: variant - reference", "n": f"{n} / 20",
                                 "difference_pts": 49.9, "ci_lo": 30.8, "ci_hi": 68.8, "p_permutation": 0.571,
                                 "exact": False}])
        out = headline(pd.DataFrame(), pd.DataFrame(), pd.DataFrame(), pd.DataFrame(), pd.DataFrame(), choices,
                       pd.DataFrame(), {}, "g")
        return next(x for x in out if x.startswith("**16x16 under the template's choices:**"))

    assert "not answered yet (seeds 1 / 20" in line(1) and "+49.9" not in line(1)
    assert "+49.9 [+30.8, +68.8], p = 0.571 (Monte Carlo; n 5 / 20)" in line(MIN_FACTORIAL_SEEDS)
    assert "the claim" not in line(MIN_FACTORIAL_SEEDS)  # a variant minus the reference decides no claim


@pytest.mark.parametrize("diff,p,word", [(71.8, 0.048, "holds"), (1.1, 0.444, "not decided"), (-20.0, 0.01, "reversed")])
def test_the_headline_decides_the_claim_under_each_choice(diff, p, word):
    """HSP-DQN minus DQN under a template choice is the paper's claim re-asked there: the line says what the test decides."""
    from hsp_lib.rl.study.report import headline

    choices = pd.DataFrame([{"variant": "init=keras", "comparison": "hsp-dqn - dqn under the variant", "n": "5 / 5",
                             "difference_pts": diff, "ci_lo": diff - 10, "ci_hi": diff + 10, "p_permutation": p,
                             "exact": True}])
    out = headline(pd.DataFrame(), pd.DataFrame(), pd.DataFrame(), pd.DataFrame(), pd.DataFrame(), choices,
                   pd.DataFrame(), {}, "g")
    line = next(x for x in out if x.startswith("**16x16 under the template's choices:**"))
    assert f"(exact; n 5 / 5): the claim **{word}**" in line


def test_holm_keeps_what_survives_testing_all_at_once():
    from hsp_lib.rl.study.report import holm

    # sorted 0.001 < 0.05/6, 0.008 < 0.05/5, 0.012 < 0.05/4, then 0.048 >= 0.05/3: the rest stay
    assert holm([0.012, 0.155, 0.001, 0.297, 0.048, 0.008]) == [True, False, True, False, False, True]
    assert holm([0.04]) == [True] and holm([0.06]) == [False] and holm([]) == []
    assert holm([0.001, float("nan")]) == [True, False]  # 0.001 < 0.05 / 2; a missing p rejects nothing
    assert holm([0.03, 0.03]) == [False, False]  # 0.03 >= 0.05 / 2 stops at once


def test_the_headline_reads_the_claim_lines_together():
    """Beside each claim decided alone at 0.05, the verdict says which decisions survive Holm's correction over all
    the claim lines it tests (three readings and each answered template choice)."""
    from hsp_lib.rl.study.report import headline

    tests = pd.DataFrame([{"stage": "16x16", "reading": rd, "difference_pts": d, "ci_lo": d - 10, "ci_hi": d + 10,
                           "p_permutation": p, "exact": True, "n_better": 10, "n_baseline": 5}
                          for rd, d, p in (("a", -31.5, 0.012), ("f", 30.1, 0.155), ("g", 52.1, 0.001))])
    choices = pd.DataFrame([{"variant": v, "comparison": "hsp-dqn - dqn under the variant", "n": "5 / 5",
                             "difference_pts": d, "ci_lo": d - 10, "ci_hi": d + 10, "p_permutation": p, "exact": True}
                            for v, d, p in (("eps_min=0.01", 4.0, 0.297), ("init=keras", 71.8, 0.048),
                                            ("rms_eps_in_sqrt=True", 91.1, 0.008))])
    out = headline(tests, pd.DataFrame(), pd.DataFrame(), pd.DataFrame(), pd.DataFrame(), choices, pd.DataFrame(),
                   {}, "g")
    line = next(x for x in out if x.startswith("**The claim lines together:**"))
    assert "all 6 at once" in line
    assert "(a): reversed; (g): holds; (g) with rms_eps_in_sqrt=True: holds" in line
    assert "no longer decided: (g) with init=keras (holds alone)" in line
    one = headline(tests[tests.reading == "g"], pd.DataFrame(), pd.DataFrame(), pd.DataFrame(), pd.DataFrame(),
                   pd.DataFrame(), pd.DataFrame(), {}, "g")
    assert not any(x.startswith("**The claim lines together:**") for x in one)  # one claim: nothing to correct
