import json

import numpy as np
import pytest
import torch

from hsp_lib.vision import detector as D
from hsp_lib.vision import detector_eval as E
from hsp_lib.vision import scene
from hsp_lib.vision.frames import check_frame
from hsp_lib.vision.heading import angle_error
from hsp_lib.vision.perception import perceive


@pytest.fixture(scope="module")
def det():
    return D.load_detector()          # the shipped weights in data/detector/


def test_shipped_weights_are_small():
    assert D.DEFAULT_WEIGHTS.stat().st_size < 5e6
    cfg = json.loads(D.DEFAULT_WEIGHTS.with_suffix(".json").read_text())
    assert cfg["arch"] == "CenterNet" and cfg["classes"] == ["robot", "target"]


@pytest.mark.slow
def test_detects_on_fresh_renders(det):
    samples = D.make_dataset(60, seed=777_000, p_robot=0.8, p_target=0.8)
    s = E.summarise(E.match_rows(det, samples))
    for cls in ("robot", "target"):
        assert s[cls]["n_truth"] > 30 and s[cls]["n_absent"] > 5
        assert s[cls]["recall"] == 1.0 and s[cls]["precision"] == 1.0 and s[cls]["false_on_absent"] == 0
        assert s[cls]["err_cm_p95"] <= 1.0


@pytest.mark.slow
def test_empty_frame_has_no_detection(det):
    for seed in range(3):
        f, t = scene.render(None, None, scene.sample_conditions(np.random.default_rng(seed), "all"))
        d = det.detect(f)
        assert d.robot is None and d.target is None


def test_two_robots_are_not_a_confident_pose(det):
    f, _ = scene.render(scene.Pose(60, 60, 0), (150, 100), extra_robots=[scene.Pose(150, 40, 90)])
    d = det.detect(f)
    assert d.robot is None and d.candidates["robot"] == 2 and "2 robots" in d.notes[0]
    assert d.target is not None
    p = perceive(f, det)
    assert not p.ok and p.heading is None


@pytest.mark.parametrize("make,msg", [
    (lambda f: np.zeros_like(f), "uniform"),
    (lambda f: np.full_like(f, 255), "uniform"),
    (lambda f: np.clip(f.astype(int) * 3, 0, 255).astype(np.uint8), "saturated"),
    (lambda f: f[..., 1], "greyscale"),
    (lambda f: f[..., :1], "greyscale"),
    (lambda f: f.astype(np.float32) / 255, "dtype"),
    (lambda f: f[:300], "expected 800x600"),
    (lambda f: f.tolist(), "numpy array"),
    (lambda f: np.dstack([f, f[..., :1]]), "shape"),
])
def test_bad_frames_are_clear_errors(det, make, msg):
    f, _ = scene.render(scene.Pose(60, 60, 30), (150, 100))
    bad = make(f)
    with pytest.raises(ValueError, match=msg):
        det.detect(bad)
    with pytest.raises(ValueError, match=msg):
        perceive(bad, det)


def test_perceive_full_cycle_matches_truth(det):
    target = (45.0, 125.0)
    f, t = scene.render(scene.Pose(target[0] + 60 + 5, target[1] - 30 - 4, 97.0), target)
    p = perceive(f, det)
    assert p.ok, p.notes
    assert angle_error(p.heading.heading, 97.0) < 2
    assert p.grid.robot_offset == (2, -1)
    assert p.correction.dx_cm == pytest.approx(-5, abs=1.0) and p.correction.dy_cm == pytest.approx(4, abs=1.0)
    assert p.correction.turn.direction == 1 and p.correction.turn.turn == "left"


def test_checkpoint_round_trip_and_bad_files(tmp_path):
    torch.manual_seed(0)
    m = D.CenterNet(8)
    p = D.save_detector(m, tmp_path / "m.pt", {"threshold": 0.4})
    d = D.load_detector(p)
    x = D._tensor(D.preprocess(scene.random_frame(1)[0]))[None]
    with torch.no_grad():
        assert all(torch.equal(a, b) for a, b in zip(m.eval()(x), d.model(x)))
    assert d.threshold == 0.4
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    (tmp_path / "bad.json").write_text(json.dumps(m.config))
    with pytest.raises(ValueError, match="bad.pt"):
        D.load_detector(tmp_path / "bad.pt")
    torch.save([1, 2, 3], tmp_path / "list.pt")
    (tmp_path / "list.json").write_text(json.dumps(m.config))
    with pytest.raises(ValueError, match="list.pt"):
        D.load_detector(tmp_path / "list.pt")
    torch.save(D.CenterNet(16).state_dict(), tmp_path / "wide.pt")
    (tmp_path / "wide.json").write_text(json.dumps(m.config))
    with pytest.raises(ValueError, match="wide.pt.*do not fit"):
        D.load_detector(tmp_path / "wide.pt")
    (tmp_path / "foreign.pt").write_bytes(b"")
    (tmp_path / "foreign.json").write_text('{"arch": "ResNet"}')
    with pytest.raises(ValueError, match="foreign.json"):
        D.load_detector(tmp_path / "foreign.pt")
    with pytest.raises(ValueError, match="missing"):
        D.load_detector(tmp_path / "nothing.pt")


def test_real_photo_folder_round_trip(tmp_path):
    samples, frames = D.make_dataset(3, seed=5, keep_frames=True)
    D.save_folder(tmp_path, frames, split="test")
    back = D.load_folder(tmp_path, "test")
    assert len(back) == 3 and D.load_folder(tmp_path, "train") == []
    for a, b in zip(samples, back):
        assert np.array_equal(a.image, b.image)
        assert np.allclose([o[1:] for o in a.objects], [o[1:] for o in b.objects], atol=0.01)
    # a real photo at another resolution is resized with its labels
    import json as js

    import cv2
    img = cv2.resize(frames[0][0], (1600, 1200))
    cv2.imwrite(str(tmp_path / "big.png"), img)
    lab = js.loads((tmp_path / "labels.json").read_text())
    o = [{"class": "robot", "box": [2 * v for v in frames[0][1].robot_box]}]
    lab["images"].append({"file": "big.png", "split": "train", "objects": o})
    (tmp_path / "labels.json").write_text(js.dumps(lab))
    big = D.load_folder(tmp_path, "train")[0]
    assert big.image.shape == (150, 200, 3)
    assert big.objects[0][1:3] == pytest.approx(frames[0][1].robot_center, abs=0.6)
    with pytest.raises(ValueError, match="labels.json"):
        D.load_folder(tmp_path / "nowhere")


@pytest.mark.slow
def test_training_reduces_the_loss():
    torch.set_num_threads(1)
    samples = D.make_dataset(24, seed=3)
    m = D.CenterNet(8)
    log = D.train(m, samples, steps=40, batch=8, log_every=10, seed=0, lr=5e-3)
    assert log[-1]["loss"] < 0.5 * log[0]["loss"] and log[-1]["step"] == 40


def test_check_frame_accepts_a_render():
    f, _ = scene.random_frame(9, "all")
    assert check_frame(f) is f


def test_detector_config_is_validated_and_the_threshold_lives_in_one_place():
    assert D.DetectorConfig().threshold == D.DEFAULT_THRESHOLD == D.Detector(D.CenterNet()).threshold
    assert D.load_detector().threshold == D.DEFAULT_THRESHOLD          # the shipped weights' file agrees
    for bad in (dict(threshold=7), dict(threshold=0.0), dict(width=0), dict(p_robot=1.5), dict(steps=0)):
        with pytest.raises(ValueError, match=next(iter(bad))):
            D.DetectorConfig(**bad)


def test_fit_detector_takes_a_config_and_saves_it(tmp_path):
    cfg = D.DetectorConfig(n_train=4, steps=2, batch=2, width=4, threshold=0.4, time_limit_s=None, seed=3)
    det, log = D.fit_detector(cfg, out=tmp_path / "d.pt")
    assert det.threshold == 0.4 and log[-1]["step"] == 2
    back = D.load_detector(tmp_path / "d.pt")
    assert back.threshold == 0.4 and back.model.config["width"] == 4
    saved = json.loads((tmp_path / "d.json").read_text())
    assert saved["config"]["n_train"] == 4 and saved["config"]["seed"] == 3


@pytest.mark.parametrize("config,problem", [
    ([], "a detector config is a JSON object, got list"),
    ({"width": -8}, "field 'width' = -8 must be an integer 1..256"),
    ({"width": "8"}, "field 'width' = '8' must be an integer"),
    ({"threshold": 7}, "field 'threshold' = 7 must be a number between 0 and 1"),
    ({"threshold": "high"}, "field 'threshold' = 'high' must be a number"),
    ({"threshold": 0}, "field 'threshold' = 0 must be a number between 0 and 1"),
    ({"dominance": 0.5}, "field 'dominance': a dict"),
    ({"rig_match": True}, "field 'rig_match': a dict"),
    ({"rig_match": {"robot": 1.5}}, "field 'rig_match': ratio of 'robot' = 1.5 must be a number between 0 and 1"),
    ({"dominance": {"robt": 0.5}}, "field 'dominance': unknown class 'robt'"),
    ({"dominance": {"robot": 1.5}}, "field 'dominance': ratio of 'robot' = 1.5 must be a number between 0 and 1"),
])
def test_bad_detector_config_names_the_file_and_the_field(tmp_path, config, problem):
    m = D.CenterNet(8)
    p = D.save_detector(m, tmp_path / "m.pt", {"threshold": 0.4})
    cfg = json.loads(p.with_suffix(".json").read_text())
    p.with_suffix(".json").write_text(json.dumps(cfg | config if isinstance(config, dict) else config))
    with pytest.raises(ValueError, match=f"{p.with_suffix('.json')}: {problem}"):
        D.load_detector(p)


def _maps(peaks, h=38, w=50):
    """Heat (2, h, w) with the given {class index: [(y, x, score)]} peaks; zero offsets, 1-unit boxes."""
    heat = torch.zeros(2, h, w)
    for ci, pk in peaks.items():
        for y, x, sc in pk:
            heat[ci, y, x] = sc
    return heat, torch.zeros(2, h, w), torch.ones(4, h, w)


def test_dominance_takes_a_clear_best_peak_and_keeps_comparable_peaks_ambiguous():
    heat, off, box = _maps({0: [(10, 10, 0.9), (30, 40, 0.4)], 1: [(5, 5, 0.8), (20, 30, 0.3)]})
    strict = D._decode(heat, off, box, 0.35)
    assert strict.robot is None and strict.target is not None and strict.candidates == {"robot": 2, "target": 1}
    assert "ambiguous" in strict.notes[0]
    d = D._decode(heat, off, box, 0.35, dominance={"robot": 0.5})
    assert d.robot is not None and d.robot.score == pytest.approx(0.9)
    assert d.robot.center == pytest.approx((D._from_cell(10), D._from_cell(10)))
    assert len(d.alternatives["robot"]) == 2 and "dominates" in d.notes[0]
    assert d.target is not None        # one target peak above the threshold: found either way
    # a second peak at or above ratio x best stays ambiguous (two real robots)
    heat2, _, _ = _maps({0: [(10, 10, 0.9), (30, 40, 0.45)]})
    assert D._decode(heat2, off, box, 0.35, dominance={"robot": 0.5}).robot is None
    # the rule is per class: a class not named stays strict
    heat3, _, _ = _maps({1: [(10, 10, 0.9), (30, 40, 0.4)]})
    assert D._decode(heat3, off, box, 0.35, dominance={"robot": 0.5}).target is None


def test_dominance_is_read_from_the_weights_file_and_can_be_overridden(tmp_path):
    p = D.save_detector(D.CenterNet(8), tmp_path / "m.pt", {"threshold": 0.4, "dominance": {"robot": 0.44}})
    assert D.load_detector(p).dominance == {"robot": 0.44}
    assert D.load_detector(p, dominance={}).dominance == {}
    q = D.save_detector(D.CenterNet(8), tmp_path / "n.pt", {"threshold": 0.4})
    assert D.load_detector(q).dominance == {}          # weights without the field keep the strict rule
    with pytest.raises(ValueError, match="unknown class"):
        D.Detector(D.CenterNet(8), dominance={"box": 0.5})


def test_rig_match_keeps_the_best_peak_only_when_it_alone_holds_the_rigs_plate_and_triangle():
    f, t = scene.render(scene.Pose(60, 60, 30), (150, 100))
    robot = D.Detection("robot", 0.9, t.robot_center, t.robot_box)
    cx, cy = 560.0, 420.0                        # bare floor: no plate, no triangle
    half = (t.robot_box[2] - t.robot_box[0]) / 2
    floor = D.Detection("robot", 0.5, (cx, cy), (cx - half, cy - half, cx + half, cy + half))

    def amb(alts):
        return D.Detections(None, None, ["2 robots found (scores ...); ambiguous"], {"robot": len(alts)}, {"robot": alts})
    d = amb([robot, floor])
    assert D.resolve_by_rig(f, d, 0.7) and d.robot is robot and "holds the rig's plate" in d.notes[-1]
    assert not any("robots found" in n for n in d.notes)
    # a second peak at or above max_ratio x the best stays ambiguous, checks or not
    assert not D.resolve_by_rig(f, d2 := amb([robot, floor]), 0.5) and d2.robot is None
    # the matching peak must be the best one
    weak = D.Detection("robot", 0.4, t.robot_center, t.robot_box)
    assert not D.resolve_by_rig(f, d3 := amb([floor, weak])) and d3.robot is None
    # two real robots: both match, still ambiguous
    f2, t2 = scene.render(scene.Pose(60, 60, 0), (150, 100), extra_robots=[scene.Pose(150, 40, 90)])
    a, b = (D.Detection("robot", s, c, (c[0] - half, c[1] - half, c[0] + half, c[1] + half))
            for s, c in zip((0.9, 0.5), t2.robot_centers))
    assert not D.resolve_by_rig(f2, d4 := amb([a, b])) and d4.robot is None
    # the weights' json switches it on; the first shipped weights have it off
    base = D.load_detector(D.SHIPPED_V1_WEIGHTS)
    assert base.rig_match == {} and base.dominance == {} and base.detect(f2).robot is None
    assert D.load_detector(D.SHIPPED_V1_WEIGHTS, rig_match={"robot": 1.0}).detect(f2).robot is None
