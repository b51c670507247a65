"""The widened detector training recipe (issue 14): deterministic data, training seeds disjoint from
the measuring seeds, the recipe option validated."""
from __future__ import annotations

import json
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hsp_lib.kit import checks
from hsp_lib.vision import detector as D
from hsp_lib.vision import detector_eval as E
from hsp_lib.vision import scene, stress
from hsp_lib.vision import widened as W

ROOT = Path(__file__).resolve().parents[1]
TINY = W.WidenedRecipe(n_train=26, share_stress=0.4, share_camera=0.2, n_cameras=2, p_family_camera=0.5,
                       families=("occluder", "dark", "lookalike"))


@pytest.fixture(scope="module")
def tiny():
    return W.widened_dataset(TINY)


@pytest.mark.slow
def test_tiny_widened_dataset_is_deterministic_from_its_recipe(tiny):
    a, b = tiny, W.widened_dataset(TINY)
    n = TINY.counts()
    assert len(a) == len(b) == n["buckets"] + 3 * n["per_family"] + n["camera"] == 26
    for x, y in zip(a, b):
        assert x.bucket == y.bucket and np.array_equal(x.image, y.image) and x.objects == y.objects
    kinds = [s.bucket.split(":")[0] for s in a]
    assert kinds.count("stress") == 3 * n["per_family"] and kinds.count("camera") == n["camera"]
    # another bucket seed gives other frames (the seed is what decides them)
    c = W.widened_dataset(replace(TINY, bucket_seed=3))
    assert not np.array_equal(a[0].image, c[0].image)
    # a dark family frame is trained on as the perception cycle shows it (auto gain): brighter than rendered
    dark = [s for s in a if s.bucket.startswith("stress:dark")]
    raw = D.preprocess(stress.render_scene(stress.family_scene("dark", 0))[0])
    assert dark and np.median(dark[0].image) > np.median(raw) + 10


def test_camera_frames_carry_the_cameras_truth(tiny):
    cam_frames = [s for s in tiny if s.bucket.startswith("camera:")]
    assert cam_frames
    for s in cam_frames:
        for o in s.objects:
            assert 0 <= o[3] < o[5] <= scene.IMAGE_W and 0 <= o[4] < o[6] <= scene.IMAGE_H


def _measured_cameras():
    """The hidden cameras the measuring code uses: floorcal_eval.compare / bench and SimCamera(hidden_camera)."""
    return [scene.sample_camera(np.random.default_rng([cs, 23])) for cs in range(10)] + \
        [scene.sample_camera(np.random.default_rng([cs, 23]), tilt_max_deg=8.0, tilt_min_deg=6.0) for cs in range(10)]


def test_the_phases_train_on_disjoint_seeds():
    a, b = (W.widened_seed_plan(p) for p in W.WIDENED_PHASES)
    assert a["bucket_seed"] != b["bucket_seed"] and not set(a["stress_seeds"]) & set(b["stress_seeds"])
    assert not set(a["camera_scene_seqs"]) & set(b["camera_scene_seqs"])
    with pytest.raises(ValueError, match="previous"):
        W.fit_widened_detector(W.WIDENED_PHASES[1], samples=[])


@pytest.mark.parametrize("phase", range(len(W.WIDENED_PHASES)))
def test_training_seeds_never_overlap_the_measurement_seeds(phase):
    r = W.WIDENED_PHASES[phase]
    plan = W.widened_seed_plan(r)
    # stress families: training seeds all below the held-out range the stress table measures on
    held = set(stress.held_out_seeds(5000))
    assert max(plan["stress_seeds"]) < stress.HELD_OUT_START and not held & set(plan["stress_seeds"])
    with pytest.raises(ValueError, match="held-out"):
        stress.stress_rows(None, ["clean"], seeds=[plan["stress_seeds"][0]])
    with pytest.raises(ValueError, match="below"):
        W.widened_seed_plan(W.WidenedRecipe(stress_offset=stress.HELD_OUT_START - 10))
    # bucket frames: not the shipped phases' seeds nor any held-out evaluation seed of notebook 04's profiles
    eval_seeds = {E.EVAL_SEED}
    for prof in (ROOT / "notebooks" / "profiles").glob("*.yaml"):
        eval_seeds |= {int(v) for v in re.findall(r"eval_seed: (\d+)", prof.read_text())}
    nb = (ROOT / "notebooks" / "04_detector_training.py").read_text()
    eval_seeds.add(int(re.search(r"^eval_seed: int = ([\d_]+)", nb, re.M).group(1)))
    assert E.EVAL_SEED in eval_seeds and r.bucket_seed not in eval_seeds | {p.seed for p in D.PHASES}
    # cameras: no training camera is one the floor-calibration measurement or SimCamera draws
    measured = _measured_cameras()
    train = [W.training_camera(k, r.camera_tilt_max_deg) for k in range(r.n_cameras)]
    assert not [c for c in train if c in measured]
    assert all(s[0] == W.WIDEN_CAMERA_TAG for s in plan["camera_seqs"] + plan["camera_scene_seqs"])
    # the check can fail: the measured cameras' own sequence is caught
    assert scene.sample_camera(np.random.default_rng([0, 23])) in measured


def test_recipe_option_is_validated():
    assert checks.TRAIN_RECIPES == D.TRAIN_RECIPES
    checks.check_values("04_detector_training", {"train_recipe": "widened"})
    with pytest.raises(ValueError, match="train_recipe.*'bogus'"):
        checks.check_values("04_detector_training", {"train_recipe": "bogus"})
    assert D.check_recipe("widened") == "widened"
    with pytest.raises(ValueError, match="unknown detector training recipe 'wide'"):
        D.check_recipe("wide")
    with pytest.raises(ValueError, match="extreme"):
        W.WidenedRecipe(families=("dark_extreme",))
    with pytest.raises(ValueError, match="share_stress"):
        W.WidenedRecipe(share_stress=0.8, share_camera=0.4)
    with pytest.raises(ValueError, match="base"):
        W.WidenedRecipe(base="imagenet")


def test_widened_fit_saves_a_new_file_with_its_recipe(tmp_path, tiny):
    r = W.WidenedRecipe(base="scratch", steps=2, batch=2, time_limit_s=None)
    samples = tiny[:6]
    out = tmp_path / "detector_widened.pt"
    det, log = W.fit_widened_detector(r, out, samples=samples)
    cfg = json.loads(out.with_suffix(".json").read_text())
    assert cfg["recipe"] == "widened" and cfg["steps_run"] == [2] and cfg["widened_phases"][0]["families"] == list(r.families)
    assert D.load_detector(out).threshold == r.threshold and log[-1]["step"] == 2
    with pytest.raises(ValueError, match="does not overwrite"):
        W.fit_widened_detector(r, out, base_weights=out, samples=samples)
    # with tune_decoding (notebook 04's widened recipe) the json carries the tuned decoding rules
    t = W.DominanceTuning(n_buckets=4, n_stress=0, n_two_robots=2, two_robot_seed=98)
    det2, _ = W.fit_widened_detector(r, tmp_path / "tuned.pt", samples=samples, tune_decoding=t)
    cfg2 = json.loads((tmp_path / "tuned.json").read_text())
    assert {"dominance", "rig_match", "dominance_cases", "rig_match_cases", "dominance_tuning"} <= set(cfg2)
    back = D.load_detector(tmp_path / "tuned.pt")
    assert back.dominance == det2.dominance and back.rig_match == det2.rig_match


def test_every_phase_trains_on_its_own_seeds():
    plans = [W.widened_seed_plan(p) for p in W.WIDENED_PHASES]
    for i in range(len(plans)):
        for j in range(i + 1, len(plans)):
            a, b = plans[i], plans[j]
            assert a["bucket_seed"] != b["bucket_seed"] and not set(a["stress_seeds"]) & set(b["stress_seeds"])
            assert not set(a["camera_scene_seqs"]) & set(b["camera_scene_seqs"])
            assert not set(a["decoy_seqs"]) & set(b["decoy_seqs"])


def test_dominance_tuning_uses_none_of_the_training_or_measuring_seeds():
    t = W.DominanceTuning()
    plans = [W.widened_seed_plan(p) for p in W.WIDENED_PHASES]
    tuning = set(stress.training_seeds(t.n_stress, t.stress_offset))
    assert max(tuning) < stress.HELD_OUT_START
    for plan in plans:
        assert not tuning & set(plan["stress_seeds"])
        assert t.bucket_seed != plan["bucket_seed"]
    assert t.bucket_seed not in {E.EVAL_SEED} | {p.seed for p in D.PHASES}
    with pytest.raises(ValueError, match="margin"):
        W.DominanceTuning(margin=1.5)
    with pytest.raises(ValueError, match="unknown classes"):
        W.DominanceTuning(classes=("robt",))
    with pytest.raises(ValueError, match="below"):
        W.DominanceTuning(stress_offset=stress.HELD_OUT_START - 5)


def test_tune_dominance_stays_below_every_case_that_must_stay_ambiguous():
    import pandas as pd
    cases = pd.DataFrame({"cls": ["robot"] * 4 + ["target"],
                          "ratio": [0.40, 0.45, 0.70, 0.90, 0.3],
                          "must_stay_ambiguous": [False, False, True, True, False]})
    t = W.DominanceTuning(margin=0.8, classes=("robot", "target"))
    dom = W.tune_dominance(cases, t)
    assert dom == {"robot": 0.56}            # 0.8 x 0.70, rounded down; target: no evidence, stays strict
    resolved = cases[(cases.cls == "robot") & (cases.ratio < dom["robot"])]
    assert len(resolved) == 2 and not resolved.must_stay_ambiguous.any()


def test_decoy_frames_are_deterministic_and_hold_only_the_robot_and_the_target():
    rng = lambda i: np.random.default_rng([W.WIDEN_CAMERA_TAG, 3, i])   # noqa: E731
    for i in range(4):
        (f1, t1), (f2, _) = W.decoy_frame(rng(i)), W.decoy_frame(rng(i))
        assert np.array_equal(f1, f2) and len(t1.robot_centers) <= 1
        assert len(D.truth_objects(t1)) == (t1.robot_center is not None) + (t1.target_center is not None)
    r = replace(TINY, share_decoy=0.2, share_stress=0.2)
    n = r.counts()
    kinds = [s.bucket for s in W.widened_dataset(r)]
    assert n["decoy"] == 5 and kinds.count("decoy") == 5
    with pytest.raises(ValueError, match="share_decoy"):
        W.WidenedRecipe(share_stress=0.5, share_camera=0.3, share_decoy=0.3)


def test_two_robot_frames_stay_ambiguous_and_set_the_dominance_ratio(tmp_path):
    import shutil
    t = W.DominanceTuning(n_buckets=0, n_stress=0, n_two_robots=3, two_robot_seed=99)
    samples = W.tuning_samples(t)
    assert [s.bucket for s in samples] == ["two_robots"] * 3
    for _, _, truth in W.tuning_frames(t):
        assert len(truth.robot_centers) == 2
    src = tmp_path / "w.pt"
    shutil.copyfile(D.SHIPPED_V1_WEIGHTS, src)
    shutil.copyfile(D.SHIPPED_V1_WEIGHTS.with_suffix(".json"), src.with_suffix(".json"))
    cases = W.peak_cases(D.load_detector(src), samples)
    assert len(cases) >= 2 and cases.must_stay_ambiguous.all()
    det, summary = W.save_with_decoding(src, tmp_path / "d.pt", t)
    # the one-pass tuning gives what the two passes give
    d1, s1 = W.fit_rig_match(*W.fit_dominance(D.load_detector(src), t)[:1], t)
    assert s1["rig_match"] == summary["rig_match"] and s1["rig_match_cases"] == summary["rig_match_cases"]
    expect = np.floor(0.8 * cases.ratio.min() * 100) / 100
    assert summary["dominance"] == {"robot": pytest.approx(expect)} and det.dominance == summary["dominance"]
    assert summary["dominance_cases"]["robot"]["resolved_wrong"] == 0
    # the rig-match step: with two robots in view nothing is resolved under the tuned ratio
    rc = summary["rig_match_cases"]
    assert rc["two_robot_frames"] >= 2 and rc["two_robot_frames_resolved"] == 0 and rc["wrong"] == 0
    assert det.rig_match == (summary["rig_match"] or {})
    cfg = json.loads((tmp_path / "d.json").read_text())
    assert cfg["dominance"] == summary["dominance"] and cfg["rig_match"] == summary["rig_match"]
    back = D.load_detector(tmp_path / "d.pt")
    assert back.dominance == summary["dominance"] and back.rig_match == det.rig_match
    for _, frame, _ in W.tuning_frames(t):       # the rules still refuse every two-robot frame they were tuned on
        assert back.detect(frame).robot is None
    with pytest.raises(ValueError, match="does not overwrite"):
        W.save_with_decoding(src, src, t)


def test_fit_rig_match_stays_below_every_wrongly_resolved_case(monkeypatch):
    import pandas as pd
    cases = pd.DataFrame({"frame": range(5), "bucket": ["all", "all", "two_robots", "two_robots", "all"],
                          "peaks": 2, "ratio": [0.45, 0.6, 0.93, 0.8, 0.7],
                          "resolved": [True, True, True, False, False], "right": [True, True, False, False, False],
                          "wrong": [False, False, True, False, False]})
    monkeypatch.setattr(W, "rig_match_cases", lambda det, t, frames=None: cases)
    det = D.Detector(D.CenterNet(4), dominance={"robot": 0.44})
    out, s = W.fit_rig_match(det, W.DominanceTuning(margin=0.8))
    assert s["rig_match"] == {"robot": 0.74} and out.rig_match == {"robot": 0.74}     # 0.8 x 0.93, rounded down
    c = s["rig_match_cases"]
    assert (c["resolved"], c["right"], c["wrong"], c["two_robot_frames_resolved"]) == (2, 2, 0, 0)
    # not above the dominance ratio: off
    out2, s2 = W.fit_rig_match(D.Detector(D.CenterNet(4), dominance={"robot": 0.8}), W.DominanceTuning(margin=0.8))
    assert s2["rig_match"] is None and out2.rig_match == {}
