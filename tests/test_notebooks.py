"""Notebook runner and the notebooks themselves, run headless in the smoke profile.

The notebooks run once per test session (through the real CLI) into a temporary results folder;
the tests then assert on the numbers each notebook recorded and on the manifest.
"""
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

from hsp_lib.kit import notebooks as runner
from hsp_lib.kit.record import sha256_of

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session")
def smoke_results(tmp_path_factory):
    out = tmp_path_factory.mktemp("smoke_results")
    proc = subprocess.run(
        [sys.executable, "-m", "hsp_lib.kit.notebooks", "run", "--profile", "smoke", "--results", str(out)],
        cwd=REPO, capture_output=True, text=True,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-5000:]
    return out


def metrics(results, nb):
    return json.loads((results / nb / "metrics.json").read_text())["metrics"]


# ----------------------------------------------------------------------------- the notebooks' numbers
@pytest.mark.notebook
def test_01_environment_analysis_numbers(smoke_results):
    m = metrics(smoke_results, "01_environment_analysis")
    assert m["obs_size"] == {"8": 108, "16": 588}
    assert m["n_start_states"] == {"8": 140, "16": 780}
    assert m["table7_start_states_16"] == [32, 96, 192, 320, 480, 672, 780]
    assert m["table7_start_states_8"][-1] == 140
    assert m["twin_agrees_on_starts"] == {"8": 140, "16": 780}
    assert m["example_agent_triplet"] == [10, 0, 1]
    assert m["action_results"] == {"turn left": [3, 2, 0], "turn right": [3, 2, 2], "forward": [3, 3, 1]}
    assert m["reward_at_1_and_50_steps"] == pytest.approx([0.982, 0.1])
    assert m["optimal"]["16"]["max"] == 28 and m["optimal"]["8"]["min"] == 1
    assert m["optimal"]["16"]["mean"] == pytest.approx(14.5, abs=0.01)
    figs = list((smoke_results / "figures").glob("fig0[123]_*.png"))
    assert len(figs) >= 3


@pytest.mark.notebook
def test_02_training_numbers(smoke_results):
    m = metrics(smoke_results, "02_training")
    runs = m["runs"]
    # smoke: 2 sizes x 3 algorithms x 2 seeds, each trained to its episode count
    assert len(runs) == 12
    for name, s in runs.items():
        n = 40 if name.startswith("8x8") else 20
        assert s["episodes"] == n
        assert s["updates"] > 0 and s["env_steps"] >= n
        assert s["env_steps"] <= 50 * n
    for key, b in m["blocks"].items():
        assert all(0 <= r <= 100 for r in b["success_rate_pct_per_block"]), key
    # HSP-DQN starts next to the goal, so it succeeds more often than DQN early on (the paper's point)
    assert m["blocks"]["16x16/hsp-dqn"]["success_rate_pct_per_block"][0] > m["blocks"]["16x16/dqn"]["success_rate_pct_per_block"][0]
    for name in runs:
        log = smoke_results / "runs" / name / "log.csv.gz"
        assert log.exists() and (smoke_results / "runs" / name / "model.pt").exists()
    assert (smoke_results / "tables" / "table2_blocks_16x16.md").read_text().count("|") > 20


@pytest.mark.notebook
def test_03_evaluation_numbers(smoke_results):
    m = metrics(smoke_results, "03_evaluation")
    for key, v in m.items():
        if key.startswith("success_rate_pct/"):
            assert 0 <= v <= 100
    z = m["zones"]
    assert z["conditions"] == z["goals"] * 780 and z["goals"] == 4
    assert z["bfs_policy_arrived"] == z["conditions"]  # the mapping itself loses nothing
    assert 0 <= z["arrived"] <= z["conditions"]
    assert all(ms < 5000 for ms in m["eval_ms_per_checkpoint"].values())
    text = (smoke_results / "03_evaluation" / "paper_vs_kit.md").read_text()
    assert "Table 9" in text and "97.95" in text and "56.67" in text
    joined = (smoke_results / "paper_vs_kit.md").read_text()  # the runner joins the sections in notebook order
    assert joined.index("<!-- 03_evaluation") < joined.index("<!-- 08_open_choices")
    assert "Section 5.4 and Table 9" in joined


@pytest.mark.notebook
def test_04_detector_numbers(smoke_results):
    m = metrics(smoke_results, "04_detector_training")
    assert m["evaluated_weights"] == "shipped"
    for cls in ("robot", "target"):
        assert m[f"{cls}_recall"] >= 0.99 and m[f"{cls}_precision"] == 1.0
        assert m[f"{cls}_false_on_absent"] == 0
        assert m[f"{cls}_err_cm_p95"] <= 1.0
    assert m["two_robots_reported_not_found"] is True
    assert m["train_steps_run"] == 30


@pytest.mark.notebook
def test_05_heading_numbers(smoke_results):
    m = metrics(smoke_results, "05_angle_algorithm")
    assert m["robust_mean_deg"] <= 1.0 and m["robust_p99_deg"] <= 3.0 and m["robust_flip_rate"] == 0.0
    assert m["paper_mean_deg"] >= m["robust_mean_deg"]  # reported honestly, whatever it scores
    # equation 2's box-based step scales the plot's distance from the target by the box's size error
    bound = 0.5 + m["grid_step_error_pct"] / 100 * m["plot_from_target_cm"]
    assert m["corrected_distance_true_cm"] < min(bound, 2.0), (m["corrected_distance_true_cm"], bound)
    assert m["n_frames_swept"] > 0


@pytest.mark.notebook
def test_06_calibration_numbers(smoke_results):
    m = metrics(smoke_results, "06_robot_calibration")
    assert m["simulated"] and abs(m["error_counts_per_cm"]) < 0.02 and abs(m["error_counts_per_deg"]) < 0.02
    assert m["counts_per_unit_30cm"] == pytest.approx(30 * m["counts_per_cm"])
    cal = json.loads((smoke_results / "calibration" / "calibration.json").read_text())
    assert cal["counts_per_cm"] == pytest.approx(m["counts_per_cm"])
    t3 = (smoke_results / "tables" / "table3_encoder_counts.csv").read_text()
    assert "2070" in t3 and "900" in t3
    # the floor-plane calibration recovers the hidden camera and beats the single scale under it
    assert abs(m["floor_error_tilt_deg"]) < 0.5 and abs(m["floor_error_height_cm"]) < 3.0 and abs(m["floor_error_k1"]) < 0.02
    assert m["floor_calibrated_centre_err_mean_cm"] < m["floor_uncalibrated_centre_err_mean_cm"]
    assert m["floor_calibrated_wrong_cell_pct"] <= m["floor_uncalibrated_wrong_cell_pct"]
    # saved by default: notebook 07's simulated camera is this hidden camera and measures through it
    assert m["floor_saved"] is True and cal["floor"]["rms_px"] == pytest.approx(m["floor_rms_px"])


@pytest.mark.notebook
def test_07_live_run_numbers(smoke_results):
    m = metrics(smoke_results, "07_live_run")
    assert m["outcome"] == "reached" and m["blind_moves"] == 0 and m["stopped_at_exit"]
    assert m["final_distance_to_target_cm"] < 15.0
    # by default through notebook 06's hidden camera, cells and corrections in floor cm
    assert m["sim_camera_model"] == "hidden" and m["grid_step"] == "floor" and m["floor_reprojection_px"] < 1.0
    assert m["pose_floor_err_mean_cm"] < 2.0
    assert m["floor_centre_err_mean_cm"] < m["box_centre_err_mean_cm"] and m["floor_wrong_cell_pct"] <= m["box_wrong_cell_pct"]
    assert (smoke_results / "tables" / "table_box_vs_floor.csv").exists()
    assert "wrong cells: paper's box step" in (smoke_results / "07_live_run" / "paper_vs_kit.md").read_text()
    cov = m["planner_coverage"]
    assert cov["repair_reaches"] == cov["situations"] > 0 and cov["greedy_valid"] <= cov["situations"]
    assert m["moves_sent"] == m["moves_executed"] == m["actions"] + m["corrections"]
    assert m["mapping"]["zone"] in (1, 2, 3, 4)
    if m["deviations"] == 0:                       # no replanning: the actions are the plan
        assert m["actions"] == len(m["plan"])
    t11 = (smoke_results / "tables" / "table11_stage_times.csv").read_text()
    assert "object detection" in t11 and "sending the motion signal" in t11
    assert "nan" not in t11.lower() and "nan" not in (smoke_results / "tables" / "table11_stage_times.md").read_text()
    from PIL import Image
    with Image.open(smoke_results / "figures" / "live_run.gif") as gif:
        assert gif.n_frames == m["animation_frames"] > 0


@pytest.mark.notebook
def test_09_fleet_numbers(smoke_results):
    m = metrics(smoke_results, "09_fleet")
    assert m["outcome"] == "reached" and m["reached"] == m["robots"] == 3
    assert m["blind_moves"] == 0 and m["executed_twice"] == 0 and m["collisions"] == 0 and m["stops_confirmed"]
    assert m["min_distance_cm"] > 2 * m["robot_radius_cm"] and m["track_err_mean_cm"] < 3.0
    assert m["floor_reprojection_px"] < 1.0 and set(m["plans"]) == {"1", "2", "3"}
    table = (smoke_results / "tables" / "table_fleet_robots.csv").read_text()
    assert table.count("\n") == 4 and "executed_twice" in table
    section = (smoke_results / "09_fleet" / "paper_vs_kit.md").read_text()
    assert "the paper's future work" in section and "3 of 3 on their targets" in section
    joined = (smoke_results / "paper_vs_kit.md").read_text()
    assert joined.index("<!-- 08_open_choices") < joined.index("<!-- 09_fleet")
    from PIL import Image
    with Image.open(smoke_results / "figures" / "fleet_run.gif") as gif:
        assert gif.n_frames == m["animation_frames"] > 0
    log = json.loads((smoke_results / "fleet" / "fleet_log.json").read_text())
    assert log["summary"]["outcome"] == "reached" and set(log["tracks"]) == {"1", "2", "3"}


@pytest.mark.notebook
def test_02_reruns_on_a_fresh_clone_of_its_runs(smoke_results, tmp_path):
    """A fresh clone has the committed run files only: what .gitignore leaves out of results/runs/
    (the plain log.csv, checkpoints) is absent. Notebook 02 run again must skip the finished runs and
    rebuild its figures and numbers from what git keeps, not fail on a missing git-ignored file."""
    shutil.copytree(smoke_results / "runs", tmp_path / "runs")
    files = sorted(str(p.relative_to(tmp_path)) for p in (tmp_path / "runs").rglob("*") if p.is_file())
    ignored = subprocess.run(["git", "check-ignore", "--no-index", "--stdin"], cwd=REPO, text=True,
                             input="".join(f"results/{f}\n" for f in files), capture_output=True).stdout.split()
    for f in ignored:
        (tmp_path / f.removeprefix("results/")).unlink()
    assert any(f.endswith("/log.csv") for f in ignored)      # the case the test is about did arise
    proc = subprocess.run([sys.executable, "-m", "hsp_lib.kit.notebooks", "run", "02", "--profile", "smoke",
                           "--results", str(tmp_path)], cwd=REPO, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    again, first = metrics(tmp_path, "02_training"), metrics(smoke_results, "02_training")
    assert again["runs"] == first["runs"] and again["blocks"] == first["blocks"]


@pytest.mark.notebook
def test_manifest_records_every_notebook(smoke_results):
    man = json.loads((smoke_results / "manifest.json").read_text())
    assert set(man["notebooks"]) == set(runner.notebook_names())
    for nb, entry in man["notebooks"].items():
        assert entry["status"] == "ok" and entry["error"] is None
        assert entry["profile"] == "smoke"
        assert re.fullmatch(r"[0-9a-f]{40}|unknown", entry["git_commit"])
        assert isinstance(entry["git_dirty"], bool)
        assert entry["wall_s"] > 0 and entry["start"] <= entry["end"]
        assert entry["versions"]["minigrid"] == "3.2.0" and entry["versions"]["torch"].startswith("2.13.0")
        assert "results_dir" in entry["parameters"]
        assert all("seed" in k for k in entry["seeds"])
        paths = [f["path"] for f in entry["files"]]
        assert f"{nb}/{nb}.ipynb" in paths and f"{nb}/metrics.json" in paths
        for f in entry["files"]:
            assert sha256_of(smoke_results / f["path"]) == f["sha256"], f["path"]
        executed = nbformat.read(smoke_results / nb / f"{nb}.ipynb", as_version=4)
        assert any(c.get("outputs") for c in executed.cells if c.cell_type == "code")


# ----------------------------------------------------------------------------- committed notebooks
def test_notebooks_in_sync_without_outputs():
    assert runner.sync(check=True) == []
    for nb in runner.notebook_names():
        book = nbformat.read(runner.ipynb_path(nb), as_version=4)
        code = [c for c in book.cells if c.cell_type == "code"]
        assert all(not c.outputs and c.execution_count is None for c in code), nb
        tagged = [c for c in book.cells if "parameters" in c.metadata.get("tags", [])]
        assert len(tagged) == 1, nb
        assert "results_dir" in runner.parameters(nb)
        for c in code:  # papermill ignores failures of shell escapes: none allowed
            for line in c.source.splitlines():
                assert not re.match(r"\s*(!|%%?(bash|sh|system|script))", line), f"{nb}: {line}"


def test_every_parameter_is_typed_and_documented():
    for nb in runner.notebook_names():
        for p in runner.parameters(nb).values():
            assert p.type != "None", f"{nb}: parameter {p.name} has no type annotation"
            assert p.help.strip(), f"{nb}: parameter {p.name} has no comment"


def test_profiles_name_only_declared_parameters():
    for profile in ("smoke", "paper"):
        jobs = runner.plan(runner.notebook_names(), profile, [])
        assert [j[0] for j in jobs] == runner.notebook_names()


# ----------------------------------------------------------------------------- refusals
def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "hsp_lib.kit.notebooks", *args], cwd=REPO, capture_output=True, text=True)


@pytest.mark.slow
def test_refuses_unknown_parameter_and_wrong_type(tmp_path):
    p = run_cli("run", "01", "--profile", "smoke", "--results", str(tmp_path), "-p", "n_episodez", "5")
    assert p.returncode == 2 and "-p n_episodez: unknown parameter name" in p.stderr
    p = run_cli("run", "01", "--profile", "smoke", "--results", str(tmp_path), "-p", "seed", "1.5")
    assert p.returncode == 2 and "command line: -p seed (for 01_environment_analysis): must be int" in p.stderr
    p = run_cli("run", "01", "--profile", "nope", "--results", str(tmp_path))
    assert p.returncode == 2 and "unknown profile 'nope'" in p.stderr
    p = run_cli("run", "01", "--profile", "smoke", "--results", str(tmp_path), "-p", "results_dir", "x")
    assert p.returncode == 2 and "set by the runner" in p.stderr
    assert not (tmp_path / "manifest.json").exists()  # refused before running anything


def test_list_prints_parameters():
    p = run_cli("--list")
    assert p.returncode == 0
    assert "01_environment_analysis" in p.stdout and "seed: int = 0" in p.stdout


def _fake_project(tmp_path, monkeypatch, cells):
    nbdir = tmp_path / "notebooks"
    (nbdir / "profiles").mkdir(parents=True, exist_ok=True)
    (nbdir / "profiles" / "t.yaml").write_text("notebooks: {}\n")
    (nbdir / "01_fake.py").write_text(cells)
    monkeypatch.setattr(runner, "NOTEBOOK_DIR", nbdir)
    monkeypatch.setattr(runner, "PROFILE_DIR", nbdir / "profiles")
    runner.sync()
    return nbdir


def test_refuses_missing_or_double_parameters_tag(tmp_path, monkeypatch, capsys):
    _fake_project(tmp_path, monkeypatch, "# %%\nresults_dir: str = 'r'  # out\n")
    assert runner.main(["run", "--profile", "t", "--results", str(tmp_path / "r")]) == 2
    assert "exactly one cell tagged 'parameters', found 0" in capsys.readouterr().err
    _fake_project(tmp_path, monkeypatch, '# %% tags=["parameters"]\na: int = 1  # a\n\n# %% tags=["parameters"]\nb: int = 2  # b\n')
    assert runner.main(["run", "--profile", "t", "--results", str(tmp_path / "r")]) == 2
    assert "found 2" in capsys.readouterr().err


def test_stops_at_failing_notebook_with_its_error(tmp_path, monkeypatch, capsys):
    _fake_project(tmp_path, monkeypatch, '# %% tags=["parameters"]\nresults_dir: str = "r"  # out\n\n# %%\nraise RuntimeError("boom from cell")\n')
    rc = runner.main(["run", "--profile", "t", "--results", str(tmp_path / "r")])
    assert rc == 1
    assert "RuntimeError: boom from cell" in capsys.readouterr().err
    man = json.loads((tmp_path / "r" / "manifest.json").read_text())
    assert man["notebooks"]["01_fake"]["status"] == "failed"


# ----------------------------------------------------------------------------- bad profiles and values
@pytest.mark.parametrize("content,problem", [
    ("notebooks: [01_environment_analysis", "not valid YAML"),
    (b"\xff\xfe\x00binary\x00", "not a text file"),
    ("- 01_environment_analysis\n", "a profile is a mapping .*got a list"),
    ("notebooks: [01_environment_analysis]\n", "notebooks must be a mapping .*got a list"),
    ("notebooks: {01_environment_analysis: {parameters: [tile_size, 16]}}\n", "notebook 01_environment_analysis: parameters must be a mapping"),
    ("results_dir: [a, b]\n", "results_dir must be a string"),
    ("results_dir: !!python/object/apply:os.system ['true']\n", "not valid YAML .*could not determine a constructor"),
    ("timeout_s: soon\n", "timeout_s must be a positive integer .*'soon'"),
    ("timeout_s: 0x10\n", "timeout_s must be a positive integer .*'0x10'"),
    ("notebooks: {01_environment_analysis: {expected_minutes: lots}}\n", "notebook 01_environment_analysis: expected_minutes must be a number >= 0, got 'lots'"),
    ("notebooks: {01_environment_analysis: {expected_minutes: .inf}}\n", "notebook 01_environment_analysis: expected_minutes must be a number >= 0, got '.inf'"),
    ("notebooks: {01_environment_analysis: {timeout_s: -5}}\n", "notebook 01_environment_analysis: timeout_s must be a positive integer"),
    ("notebooks: {01_environment_analysis: {timeout: 5}}\n", "notebook 01_environment_analysis: unknown key\\(s\\) \\['timeout'\\]"),
])
def test_bad_profile_names_the_file_and_the_problem(tmp_path, monkeypatch, content, problem):
    (tmp_path / "bad.yaml").write_bytes(content if isinstance(content, bytes) else content.encode())
    monkeypatch.setattr(runner, "PROFILE_DIR", tmp_path)
    with pytest.raises(runner.RunnerError, match=f"bad.yaml: {problem}"):
        runner.plan(["01_environment_analysis"], "bad", [])


@pytest.mark.parametrize("where,nb,name,value,problem", [
    ("profile", "01_environment_analysis", "tile_size", "-3", "must be an integer 1..256, got -3"),
    ("profile", "01_environment_analysis", "tile_size", "0x10", "must be int, got '0x10' \\(str\\)"),
    ("cli", "01_environment_analysis", "tile_size", "0x10", "must be int, got '0x10' \\(str\\)"),
    ("cli", "01_environment_analysis", "seed", "010", "must be int, got '010' \\(str\\)"),
    ("cli", "02_training", "algorithms", "[dqn, a2c]", "must be a non-empty list, each one of .*, got \\['dqn', 'a2c'\\]"),
    ("cli", "02_training", "skip_runs", "[16x16/ppo]", "must be a list of 'SIZExSIZE/algorithm'.*, got \\['16x16/ppo'\\]"),
    ("cli", "02_training", "sizes", "[12]", "must be a non-empty list of grid sizes.*, got \\[12\\]"),
    ("cli", "02_training", "resume", "yes", "must be bool, got 'yes' \\(str\\)"),
    ("cli", "06_robot_calibration", "sim_time_scale", ".inf", "must be float, got '.inf' \\(str\\)"),
    ("cli", "06_robot_calibration", "sim_time_scale", "0", "must be a finite number in \\(0, 1000\\], got 0.0"),
    ("cli", "06_robot_calibration", "p_loss", "1.5", "must be a finite number in \\[0, 1\\), got 1.5"),
    ("cli", "07_live_run", "planner", "astar", "must be one of \\['greedy', 'repair'\\], got 'astar'"),
    ("cli", "07_live_run", "sim_pose", "[1, 2]", "must be 3 finite numbers .*, got \\[1.0, 2.0\\]"),
])
def test_bad_parameter_values_are_refused_up_front(tmp_path, monkeypatch, where, nb, name, value, problem):
    """Decimal numbers only (0x10 and 010 are not integers, .inf is not a float), true/false only, and
    every value within its range or choices, refused before any notebook runs, naming where the value
    came from: the profile file and the field, or the command line."""
    (tmp_path / "t.yaml").write_text(f"notebooks: {{{nb}: {{parameters: {{{name}: {value}}}}}}}\n"
                                     if where == "profile" else "notebooks: {}\n")
    monkeypatch.setattr(runner, "PROFILE_DIR", tmp_path)
    source = (re.escape(f"{tmp_path / 't.yaml'}: notebooks.{nb}.parameters.{name}") if where == "profile"
              else re.escape(f"command line: -p {name} (for {nb})"))
    with pytest.raises(runner.RunnerError, match=f"^{source}: {problem}"):
        runner.plan([nb], "t", [(name, value)] if where == "cli" else [])


def test_bad_profile_value_names_the_profile_file_and_the_field(tmp_path, monkeypatch):
    """A wrong value in a profile names the file and the field in it; the same value given with -p names
    the command line; a -p value replaces the profile's, so a good one there fixes the bad one."""
    profile = tmp_path / "lab.yaml"
    profile.write_text("notebooks:\n  01_environment_analysis:\n    parameters:\n      tile_size: big\n")
    monkeypatch.setattr(runner, "PROFILE_DIR", tmp_path)
    with pytest.raises(runner.RunnerError) as e:
        runner.plan(["01_environment_analysis"], "lab", [])
    assert str(e.value) == (f"{profile}: notebooks.01_environment_analysis.parameters.tile_size: "
                            "must be int, got 'big' (str)")
    profile.write_text("notebooks:\n  01_environment_analysis:\n    parameters:\n      tile_size: 300\n")
    with pytest.raises(runner.RunnerError, match=re.escape(f"{profile}: notebooks.01_environment_analysis."
                                                           "parameters.tile_size: must be an integer 1..256, got 300")):
        runner.plan(["01_environment_analysis"], "lab", [])
    with pytest.raises(runner.RunnerError) as e:
        runner.plan(["01_environment_analysis"], "lab", [("tile_size", "big")])
    assert str(e.value) == "command line: -p tile_size (for 01_environment_analysis): must be int, got 'big' (str)"
    assert runner.plan(["01_environment_analysis"], "lab", [("tile_size", "16")])[0][1]["tile_size"] == 16
    (tmp_path / "lab.yaml").write_text("notebooks: {01_environment_analysis: {parameters: {tile_sise: 16}}}\n")
    with pytest.raises(runner.RunnerError, match=re.escape(f"{profile}: notebooks.01_environment_analysis."
                                                           "parameters.tile_sise: unknown parameter")):
        runner.plan(["01_environment_analysis"], "lab", [])


def test_shipped_profile_errors_name_the_file_relative_to_the_repository(monkeypatch):
    prof = runner.load_profile("smoke")
    prof["notebooks"]["01_environment_analysis"]["parameters"]["tile_size"] = 0
    monkeypatch.setattr(runner, "load_profile", lambda name: prof)
    with pytest.raises(runner.RunnerError, match="^notebooks/profiles/smoke.yaml: notebooks.01_environment_analysis."
                                                 "parameters.tile_size: must be an integer 1..256, got 0$"):
        runner.plan(["01_environment_analysis"], "smoke", [])


def test_good_values_pass_the_checks():
    """The shipped profiles and every notebook's defaults are within the rules; decimal spellings parse."""
    from hsp_lib.kit import checks
    for nb in runner.notebook_names():
        checks.check_values(nb, {k: p.default for k, p in runner.parameters(nb).items()})
    assert checks.strict_yaml("[16, -3, 0.5, 1e-3, true, 0x10, .inf, yes]") == [16, -3, 0.5, 1e-3, True, "0x10", ".inf", "yes"]
    jobs = runner.plan(["06_robot_calibration"], "smoke", [("p_loss", "0.25"), ("sim_time_scale", "1e2")])
    assert jobs[0][1]["p_loss"] == 0.25 and jobs[0][1]["sim_time_scale"] == 100.0


def joined_first(results):
    """The first section of the joined ``paper_vs_kit.md``, after its title and preamble."""
    text = (results / "paper_vs_kit.md").read_text()
    return text[text.index("\n## ") + 1:]


@pytest.mark.notebook
def test_08_open_choices_numbers(smoke_results):
    m = metrics(smoke_results, "08_open_choices")
    # smoke plan: 8x8 readings a, d x 2 algorithms x 2 seeds, short stage b, c x 2 x 2, 16x16 a x 3 x 2
    assert m["runs_8x8"] == {"planned": 16, "finished": 16, "open": 0}
    assert m["runs_16x16"] == {"planned": 6, "finished": 6}
    assert m["readings_16"] == ["a"]
    assert m["runs_variants"] == {"planned": 8, "finished": 8}  # factorial 1 seed x 2 cells, screen 1 x 3 x 2
    assert m["headline"][0].startswith("**Status: complete.**")  # every planned run of the smoke plan finished
    assert joined_first(smoke_results).startswith("## The verdict in one minute")
    assert any("16x16, reading (a)" in line for line in m["verdict"])
    worst = m["worst_hsp_run"]
    assert worst["run"].startswith("16x16/a/16x16/hsp-dqn/")
    assert sum(worst[k] for k in ("reached", "loop", "timeout")) == 780
    assert m["worst_dqn_run"]["run"].startswith("16x16/a/16x16/dqn/")
    import pandas as pd
    runs = pd.read_csv(smoke_results / "tables" / "study_runs.csv")
    assert len(runs) == 30 and runs.succeeded.between(0, runs.starts).all()
    assert set(runs.reading) == {"a", "b", "g", "d"}  # the short stage: (b) beside its batched partner (g); variants of (g)
    section = (smoke_results / "08_open_choices" / "paper_vs_kit.md").read_text()
    assert "All 30 planned runs finished." in section
    for fig in ("study_curves_8x8", "study_curves_16x16", "study_seed_curves_16x16", "study_forest_hsp_minus_dqn",
                "study_worst_hsp_failures", "study_worst_dqn_failures"):
        assert (smoke_results / "figures" / f"{fig}.png").exists()


@pytest.mark.notebook
def test_10_obstacles_numbers(smoke_results):
    m = metrics(smoke_results, "10_obstacles")
    # smoke plan: dynamic-8x8 and crossing-s9n1 x 4 algorithms x 1 seed, 4 episodes each, trained through the sweep
    assert m["runs"] == {"planned": 8, "finished": 8, "missing": 0}
    assert m["verdict"][0].startswith("**Status: complete.** 8 of 8")
    import pandas as pd
    runs = pd.read_csv(smoke_results / "tables" / "obstacles_runs.csv")
    assert set(runs.room) == {"dynamic-8x8", "crossing-s9n1"} and (runs.episodes == 4).all()
    assert ((runs.success_pct + runs.collision_pct + runs.timeout_pct - 100).abs() < 1e-6).all()
    assert (runs[runs.room == "crossing-s9n1"].collision_pct == 0).all()  # a bump into a wall is a no-op there
    diffs = pd.read_csv(smoke_results / "tables" / "obstacles_minus_dqn.csv")
    assert len(diffs) == 6 and set(diffs.decision) == {"not decided"}  # one seed against one decides nothing
    assert "## Rooms with obstacles (notebook 10)" in (smoke_results / "10_obstacles" / "paper_vs_kit.md").read_text()
    assert (smoke_results / "figures" / "obstacles_forest_minus_dqn.png").exists()


def test_the_report_joins_the_sections_in_notebook_order(tmp_path, monkeypatch):
    monkeypatch.setattr(runner, "notebook_names", lambda: ["03_evaluation", "05_angle_algorithm", "08_open_choices"])
    assert runner.write_report(tmp_path) is None  # no section: no report
    for nb, text in (("08_open_choices", "## Study\nverdict"), ("03_evaluation", "## Tables\n774 of 780")):
        (tmp_path / nb).mkdir()
        (tmp_path / nb / "paper_vs_kit.md").write_text(text + "\n")
    (tmp_path / "manifest.json").write_text(json.dumps({"notebooks": {
        "03_evaluation": {"git_commit": "abcdef0123", "git_dirty": True, "profile": "paper", "status": "ok"}}}))
    text = runner.write_report(tmp_path).read_text()
    assert text.index("774 of 780") < text.index("verdict")
    assert "commit abcdef0 (dirty), profile paper, status ok" in text
    assert "08_open_choices: commit unknown" in text  # a section without a manifest entry says so
    assert "The verdict in one minute" not in text
    (tmp_path / "08_open_choices" / "verdict.md").write_text("- **Status: partial.**\n")
    text = runner.write_report(tmp_path).read_text()
    assert text.index("## The verdict in one minute") < text.index("**Status: partial.**") < text.index("774 of 780")


def test_check_results_names_what_is_stale(tmp_path, monkeypatch):
    monkeypatch.setattr(runner, "notebook_names", lambda: ["01_a", "02_b", "03_c", "04_d"])
    head = runner._git("rev-parse", "HEAD")
    first = runner._git("rev-list", "--max-parents=0", "HEAD").splitlines()[0]
    (tmp_path / "f.txt").write_text("bytes\n")
    good = {"status": "ok", "git_commit": head, "git_dirty": False, "profile": "paper",
            "files": [{"path": "f.txt", "sha256": sha256_of(tmp_path / "f.txt")}]}
    (tmp_path / "manifest.json").write_text(json.dumps({"notebooks": {
        "01_a": good,
        "02_b": {**good, "git_commit": first},
        "03_c": {**good, "git_dirty": True, "files": [{"path": "f.txt", "sha256": "0" * 64}]},
    }}))
    rows = {nb: (ok, why) for nb, ok, why in runner.check_results(tmp_path)}
    assert rows["01_a"][0] and "matches today's code" in rows["01_a"][1]
    assert not rows["02_b"][0] and "hsp_lib" in rows["02_b"][1] and "changed since" in rows["02_b"][1]
    assert not rows["03_c"][0] and "uncommitted code changes" in rows["03_c"][1] and "differ or are missing" in rows["03_c"][1]
    assert rows["04_d"] == (False, "never run by the runner into this folder")


def test_check_results_compares_code_without_docstrings_and_says_what_it_promises(tmp_path, monkeypatch):
    from hsp_lib.kit import machine

    monkeypatch.setattr(runner, "notebook_names", lambda: ["01_environment_analysis", "02_training"])
    (tmp_path / "f.txt").write_text("bytes\n")
    code = runner.code_record("01_environment_analysis", ["hsp_lib.rl.agent", "hsp_lib.rl.gridworld"])
    good = {"status": "ok", "git_commit": "abc1234", "git_dirty": False, "profile": "paper",
            "machine": machine.machine_record(), "code": code,
            "files": [{"path": "f.txt", "sha256": sha256_of(tmp_path / "f.txt")}]}
    changed = {**code, "modules": {**code["modules"], "hsp_lib.rl.agent": "0" * 16}}
    (tmp_path / "manifest.json").write_text(json.dumps({"notebooks": {
        "01_environment_analysis": good, "02_training": {**good, "code": changed, "machine": {"cpu": "Other CPU"}}}}))
    rows = {nb: (ok, why) for nb, ok, why in runner.check_results(tmp_path)}
    assert rows["01_environment_analysis"][0] and "same bits expected here" in rows["01_environment_analysis"][1]
    assert not rows["02_training"][0] and "code of hsp_lib.rl.agent changed" in rows["02_training"][1]
    # on another CPU a matching entry promises the semantics, not the bits
    (tmp_path / "manifest.json").write_text(json.dumps({"notebooks": {"01_environment_analysis": {
        **good, "machine": {"cpu": "Other CPU", "isa": "AVX2"}}}}))
    ok, why = {nb: (ok, why) for nb, ok, why in runner.check_results(tmp_path)}["01_environment_analysis"]
    assert ok and "bits reproduce on Other CPU (AVX2)" in why and "same code and semantics" in why


def test_source_hash_ignores_docstrings_comments_and_layout_but_not_code(tmp_path):
    from hsp_lib.kit.machine import source_hash

    a, b, c = tmp_path / "a.py", tmp_path / "b.py", tmp_path / "c.py"
    a.write_text('"""Module."""\ndef f(x):\n    """Doc."""\n    return x * 2  # twice\n')
    b.write_text('"""Another docstring."""\n\n\ndef f(x):\n    # a comment\n    return x*2\n')
    c.write_text('"""Module."""\ndef f(x):\n    """Doc."""\n    return x * 3\n')
    assert source_hash(a) == source_hash(b) != source_hash(c)
    assert source_hash(tmp_path / "none.py") == "missing"


def test_a_module_that_compiles_other_sources_hashes_them_too(tmp_path, monkeypatch):
    """The kernel's C++ files are part of its module's code: a change there stales the notebooks that ran it."""
    from hsp_lib.kit import machine, provenance

    assert (machine.REPO / provenance.COMPILED_SOURCES["hsp_lib.rl.rmsprop_kernel"] / "room.cpp").is_file()
    (tmp_path / "pkg" / "src").mkdir(parents=True)
    (tmp_path / "pkg" / "mod.py").write_text("X = 1\n")
    (tmp_path / "pkg" / "plain.py").write_text("X = 1\n")
    (tmp_path / "pkg" / "src" / "a.cpp").write_text("int f() { return 1; }\n")
    (tmp_path / "nb.py").write_text("print(1)\n")
    monkeypatch.setattr(machine, "REPO", tmp_path)
    monkeypatch.setattr(provenance, "COMPILED_SOURCES", {"pkg.mod": "pkg/src"})
    before = provenance.code_record(tmp_path / "nb.py", ["pkg.mod", "pkg.plain"])["modules"]
    assert before["pkg.mod"] != before["pkg.plain"] == machine.source_hash(tmp_path / "pkg" / "plain.py")
    (tmp_path / "pkg" / "src" / "a.cpp").write_text("int f() { return 2; }\n")
    after = provenance.code_record(tmp_path / "nb.py", ["pkg.mod", "pkg.plain"])["modules"]
    assert after["pkg.mod"] != before["pkg.mod"] and after["pkg.plain"] == before["pkg.plain"]


@pytest.mark.notebook
def test_paper_vs_kit_has_every_section(smoke_results):
    joined = (smoke_results / "paper_vs_kit.md").read_text()
    heads = ["## Training and greedy evaluation", "## Object detection", "## Heading of the robot",
             "## Robot calibration", "## Live run and stage times", "## The open-choice study"]
    at = [joined.index(h) for h in heads]
    assert at == sorted(at)  # notebook order
    assert "820-920 ms" in joined and "1085-1467 ms" in joined  # the paper's numbers, read from data/
    assert re.search(r"\| robot \| 1 \| 1 \| 0 \|", joined)  # smoke: every robot found, nothing false


def test_report_sections_name_a_missing_metric():
    from hsp_lib.robot import report as robot_report
    from hsp_lib.vision import report as vision_report

    with pytest.raises(KeyError, match="robot_recall"):
        vision_report.detector_section({})
    with pytest.raises(KeyError, match="'outcome'"):
        robot_report.live_section(__import__("pandas").DataFrame(), {})


def test_detector_section_names_the_weakest_bucket():
    import pandas as pd

    from hsp_lib.vision import report as vision_report

    b = pd.DataFrame([
        {"bucket": "all", "class": "robot", "n": 30, "recall": 0.9, "err_cm_p95": 0.3},
        {"bucket": "cast", "class": "robot", "n": 10, "recall": 0.7, "err_cm_p95": 0.2},
        {"bucket": "blur", "class": "robot", "n": 20, "recall": 1.0, "err_cm_p95": 0.5},
        {"bucket": "cast", "class": "target", "n": 12, "recall": 1.0, "err_cm_p95": 0.1},
        {"bucket": "blur", "class": "target", "n": 14, "recall": 1.0, "err_cm_p95": 0.4},
        {"bucket": "jpeg", "class": "target", "n": 0, "recall": float("nan"), "err_cm_p95": float("nan")},
    ])
    line = vision_report.bucket_summary(b)
    assert line.startswith("- Per randomisation bucket (3: blur, cast, jpeg;")  # the 'all' row is not a bucket
    assert "robot: lowest recall 0.700 (cast, 10 frames with it), largest p95 centre error 0.50 cm (blur)" in line
    assert "target: recall 1.000 in every bucket (12-14 frames with it each)" in line
    with pytest.raises(KeyError, match="err_cm_p95"):
        vision_report.bucket_summary(b.drop(columns="err_cm_p95"))
    with pytest.raises(ValueError, match="no bucket besides 'all'"):
        vision_report.bucket_summary(b[b.bucket == "all"])


# ----------------------------------------------------------------------------- what a newcomer sees
def test_paper_profile_refuses_overrides_on_the_committed_results(capsys):
    manifest = REPO / "results" / "manifest.json"
    before = manifest.stat().st_mtime_ns
    assert runner.main(["run", "01", "--profile", "paper", "-p", "tile_size", "8"]) == 2
    err = capsys.readouterr().err
    assert "-p tile_size 8: the paper profile writes the committed results/" in err and "--results DIR" in err
    assert manifest.stat().st_mtime_ns == before  # nothing ran


def test_runner_prints_one_line_per_notebook_and_logs_the_rest(tmp_path, monkeypatch, capsys):
    _fake_project(tmp_path, monkeypatch, '# %% tags=["parameters"]\nresults_dir: str = ""  # out\n\n'
                  '# %%\nfrom hsp_lib.kit.record import Recorder\nprint("detail " * 50)\n'
                  'rec = Recorder("01_fake", results_dir)\nrec.save()\n')
    monkeypatch.setenv("HSP_SCRATCH_DIR", str(tmp_path / "scratch"))
    assert runner.main(["run", "--profile", "t", "--results", str(tmp_path / "r")]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    log = tmp_path / "scratch" / "logs" / "t.log"
    assert len(out) == 3 and f"details -> {log}" in out[0], out
    assert out[1].startswith("[1/1] 01_fake: ok in ") and out[1].endswith(f"-> {tmp_path / 'r' / '01_fake'}/")
    assert "detail detail" not in "\n".join(out) and "detail detail" in log.read_text()


@pytest.mark.slow
def test_plain_papermill_only_warns_about_an_unknown_name_where_the_runner_refuses(tmp_path, monkeypatch, capsys):
    """What the README says holds: the runner checks names and values; plain papermill passes an unknown
    name to the notebook with a warning (the notebook runs with its defaults)."""
    nbdir = _fake_project(tmp_path, monkeypatch, '# %% tags=["parameters"]\nresults_dir: str = ""  # out\n'
                          'tile_size: int = 32  # px\n\n# %%\nprint(tile_size)\n')
    assert runner.main(["run", "--profile", "t", "--results", str(tmp_path / "r"), "-p", "tile_sise", "8"]) == 2
    assert "-p tile_sise: unknown parameter name" in capsys.readouterr().err
    p = subprocess.run([str(Path(sys.executable).parent / "papermill"), str(nbdir / "01_fake.ipynb"), str(tmp_path / "o.ipynb"),
                        "-p", "tile_sise", "8", "--no-progress-bar", "-k", "python3"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0 and "Passed unknown parameter: tile_sise" in p.stderr, p.stderr[-2000:]


def test_readme_quotes_the_profiles_expected_durations():
    """One source for every expected duration: the profiles' expected_minutes (the runner prints them)."""
    readme = (REPO / "README.md").read_text()
    for target, profile in (("smoke", "smoke"), ("reproduce", "paper")):
        quoted = f"`make {target}` ({runner.minutes_str(runner.expected_minutes(profile))}"
        assert quoted in readme, quoted
    stated = re.compile(r"(make smoke|make reproduce|smoke profile|paper profile)[^.\n]{0,80}?\b\d+(\.\d+)? ?(min|minutes|h|hours)\b")
    for path in [REPO / "Makefile", *(REPO / "docs").glob("*.md"), *(REPO / "notebooks" / "profiles").glob("*.yaml")]:
        found = stated.search(path.read_text())
        assert found is None, f"{path.name} states a duration of its own: {found.group(0)!r}"
