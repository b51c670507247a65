"""The ways a researcher works with the notebooks besides the runner: plain papermill, JupyterLab's
pairing of each ``.py`` with its ``.ipynb``, ``make sync``; where their results go.
(The real-browser run of a notebook from Lab's UI is tests/test_browser.py.)"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import nbformat
import pytest

from hsp_lib.kit import notebooks as runner
from hsp_lib.kit import record

REPO = Path(__file__).resolve().parents[1]
NB01 = "01_environment_analysis"


# ----------------------------------------------------------------------------- where results go
def test_results_root_scratch_repo_relative_and_committed_refused(tmp_path, monkeypatch):
    monkeypatch.delenv(record.SCRATCH_ENV, raising=False)
    monkeypatch.delenv(record.PROFILE_ENV, raising=False)
    monkeypatch.chdir(tmp_path)  # as a Lab kernel started in another folder
    assert record.results_root("") == REPO / "results" / "scratch"
    assert record.results_root("results/smoke") == REPO / "results" / "smoke"  # from the repo root, not the cwd
    assert record.results_root(tmp_path / "x") == tmp_path / "x"
    monkeypatch.setenv(record.SCRATCH_ENV, str(tmp_path / "s"))
    assert record.results_root("") == tmp_path / "s"
    for name in ("results", str(REPO / "results"), "results/../results"):
        with pytest.raises(record.CommittedResultsError, match="only the paper profile writes there"):
            record.results_root(name)
    monkeypatch.setenv(record.PROFILE_ENV, "smoke")
    with pytest.raises(record.CommittedResultsError):
        record.results_root("results")
    monkeypatch.setenv(record.PROFILE_ENV, "paper")  # what the runner sets for its kernels
    assert record.results_root("results") == REPO / "results"


def test_recorder_moves_the_kernel_to_the_repo_root(tmp_path, monkeypatch):
    monkeypatch.setenv(record.SCRATCH_ENV, str(tmp_path / "s"))
    monkeypatch.chdir(tmp_path)
    rec = record.Recorder("99_probe", "")
    assert Path.cwd() == REPO and rec.root == tmp_path / "s"
    assert Path("data/paper_results.json").exists()  # the notebooks' relative data paths now resolve


def test_runner_refuses_committed_results_for_other_profiles():
    p = subprocess.run([sys.executable, "-m", "hsp_lib.kit.notebooks", "run", "01", "--profile", "smoke",
                        "--results", "results"], cwd=REPO, capture_output=True, text=True)
    assert p.returncode == 2 and "written by the paper profile only" in p.stderr


def _committed_results() -> dict[str, str]:
    files = subprocess.run(["git", "ls-files", "results"], cwd=REPO, capture_output=True, text=True, check=True).stdout.split()
    return {f: hashlib.sha256((REPO / f).read_bytes()).hexdigest() for f in files if (REPO / f).exists()}


@pytest.mark.notebook
def test_plain_papermill_leaves_committed_results_untouched(tmp_path):
    """The issue's trap: papermill on notebook 01 used to write into the committed results/."""
    before = _committed_results()
    assert before, "no committed results to protect?"
    env = {k: v for k, v in os.environ.items() if k != record.PROFILE_ENV}
    env[record.SCRATCH_ENV] = str(tmp_path / "scratch")
    out = tmp_path / "out.ipynb"
    # started in notebooks/, as JupyterLab starts its kernels
    p = subprocess.run([sys.executable, "-m", "papermill", f"{NB01}.ipynb", str(out), "-p", "tile_size", "8",
                        "--cwd", str(REPO / "notebooks")], cwd=REPO / "notebooks", env=env, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-3000:]
    m = json.loads((tmp_path / "scratch" / NB01 / "metrics.json").read_text())
    assert m["metrics"]["n_start_states"] == {"8": 140, "16": 780}
    assert (tmp_path / "scratch" / "figures" / "fig01_environments.png").exists()
    assert not (REPO / "notebooks" / "results").exists()
    assert _committed_results() == before
    # naming the committed folder from papermill is refused before anything is written
    p = subprocess.run([sys.executable, "-m", "papermill", f"{NB01}.ipynb", str(tmp_path / "out2.ipynb"),
                        "-p", "results_dir", "results"], cwd=REPO / "notebooks", env=env, capture_output=True, text=True)
    assert p.returncode != 0 and "CommittedResultsError" in p.stderr
    assert _committed_results() == before


# ----------------------------------------------------------------------------- pairing and sync
@pytest.fixture
def nbcopy(tmp_path, monkeypatch):
    """A copy of notebook 01's pair and the jupytext config; the runner pointed at it."""
    nbdir = tmp_path / "notebooks"
    nbdir.mkdir()
    for f in [*REPO.glob(f"notebooks/{NB01}.*"), REPO / "notebooks" / "jupytext.toml"]:
        shutil.copy2(f, nbdir / f.name)
    monkeypatch.setattr(runner, "NOTEBOOK_DIR", nbdir)
    return nbdir


def _bump(path: Path, seconds: float) -> None:
    st = path.stat()
    os.utime(path, (st.st_atime, st.st_mtime + seconds))


def test_lab_pairing_edits_both_files_and_sync_keeps_the_cell(nbcopy):
    """JupyterLab's contents manager (jupytext's, as Lab uses it) pairs .ipynb and .py through
    notebooks/jupytext.toml; a cell added in Lab survives `make sync`."""
    from jupytext import TextFileContentsManager

    cm = TextFileContentsManager(root_dir=str(nbcopy.parent))
    for opened in (f"notebooks/{NB01}.ipynb", f"notebooks/{NB01}.py"):
        model = cm.get(opened)
        assert model["type"] == "notebook"
        nb = model["content"]
        nb.cells.append(nbformat.v4.new_code_cell(f"print('added in Lab via {opened}')"))
        nb.cells[-2].outputs = [nbformat.v4.new_output("stream", text="some output\n")]
        cm.save({"type": "notebook", "content": nb}, opened)
        for f in (nbcopy / f"{NB01}.py", nbcopy / f"{NB01}.ipynb"):
            assert f"added in Lab via {opened}" in f.read_text(), f
    py_text = (nbcopy / f"{NB01}.py").read_text()
    assert not py_text.startswith("# ---")  # no YAML header: the pairing comes from jupytext.toml
    assert runner.sync(check=True) == [NB01]  # the .ipynb has outputs now
    assert runner.sync() == [NB01]
    book = nbformat.read(nbcopy / f"{NB01}.ipynb", as_version=4)
    assert sum("added in Lab" in c.source for c in book.cells) == 2
    assert all(not c.get("outputs") for c in book.cells)  # back to the repository's output-free form
    assert (nbcopy / f"{NB01}.py").read_text() == py_text
    assert runner.sync(check=True) == []


def _jupyter_save(path: Path, extra_source: str) -> None:
    """Save the notebook as Jupyter would without the pairing: cell ids, a new cell."""
    nb = nbformat.read(path, as_version=4)
    nb.cells.append(nbformat.v4.new_code_cell(extra_source))
    nbformat.validator.normalize(nb)
    nb.nbformat_minor = 5
    for i, c in enumerate(nb.cells):
        c["id"] = f"cell-{i}"
    nbformat.write(nb, path)


def test_sync_takes_a_newer_jupyter_saved_ipynb(nbcopy):
    ipynb, py = nbcopy / f"{NB01}.ipynb", nbcopy / f"{NB01}.py"
    _jupyter_save(ipynb, "x_added_in_the_ipynb = 1")
    _bump(ipynb, 5)
    assert runner.sync() == [NB01]
    assert "x_added_in_the_ipynb = 1" in py.read_text()
    assert "x_added_in_the_ipynb = 1" in ipynb.read_text()
    assert runner.sync(check=True) == []


def test_sync_refuses_when_both_were_edited_and_names_the_notebook(nbcopy):
    ipynb, py = nbcopy / f"{NB01}.ipynb", nbcopy / f"{NB01}.py"
    _jupyter_save(ipynb, "x_added_in_the_ipynb = 1")
    py.write_text(py.read_text() + "\n# %%\ny_added_in_the_py = 2\n")
    _bump(py, 5)
    before = (ipynb.read_text(), py.read_text())
    with pytest.raises(runner.RunnerError, match=f"notebooks/{NB01}.ipynb has cells notebooks/{NB01}.py lacks"):
        runner.sync()
    assert (ipynb.read_text(), py.read_text()) == before  # nothing overwritten
    runner.sync(prefer="py")
    assert "y_added_in_the_py" in ipynb.read_text() and "x_added_in_the_ipynb" not in ipynb.read_text()


def test_sync_rewrites_an_untouched_ipynb_from_an_edited_py(nbcopy):
    """The everyday case (edit the .py, run sync): the .ipynb sync wrote holds no edits of its own."""
    ipynb, py = nbcopy / f"{NB01}.ipynb", nbcopy / f"{NB01}.py"
    py.write_text(py.read_text().replace("rec.save()", "rec.save()  # edited in the .py"))
    time.sleep(0.01)
    assert runner.sync() == [NB01]
    assert "edited in the .py" in ipynb.read_text()
    assert ipynb.stat().st_mtime_ns == py.stat().st_mtime_ns  # jupytext in Lab opens the pair without complaint


# ----------------------------------------------------------------------------- runner messages
@pytest.mark.slow
def test_unknown_parameter_lists_the_valid_names_and_points_to_list():
    p = subprocess.run([sys.executable, "-m", "hsp_lib.kit.notebooks", "run", "01", "--profile", "smoke",
                        "-p", "no_such_param", "1"], cwd=REPO, capture_output=True, text=True)
    assert p.returncode == 2
    assert "-p no_such_param: unknown parameter name" in p.stderr
    assert "example_state, seed, tile_size" in p.stderr and "--list" in p.stderr


def test_expected_minutes_wording():
    assert runner.minutes_str(0) == "under 1 min" and runner.minutes_str(0.5) == "under 1 min"
    assert runner.minutes_str(1.2) == "about 1 min" and runner.minutes_str(45) == "about 45 min"


def test_runner_tells_its_kernels_the_profile(tmp_path, monkeypatch):
    """The kernel sees HSP_KIT_PROFILE, which is what lets the paper profile (only) write results/."""
    nbdir = tmp_path / "notebooks"
    (nbdir / "profiles").mkdir(parents=True)
    (nbdir / "profiles" / "paper.yaml").write_text("notebooks: {}\n")
    (nbdir / "01_probe.py").write_text(
        '# %% tags=["parameters"]\nresults_dir: str = ""  # out\n\n'
        "# %%\nimport os\nfrom hsp_lib.kit.record import Recorder\nrec = Recorder('01_probe', results_dir)\n"
        "rec.metric('profile', os.environ.get('HSP_KIT_PROFILE'))\nrec.save()\n")
    monkeypatch.setattr(runner, "NOTEBOOK_DIR", nbdir)
    monkeypatch.setattr(runner, "PROFILE_DIR", nbdir / "profiles")
    monkeypatch.delenv(record.PROFILE_ENV, raising=False)
    runner.sync()
    assert runner.main(["run", "--profile", "paper", "--results", str(tmp_path / "r")]) == 0
    assert json.loads((tmp_path / "r" / "01_probe" / "metrics.json").read_text())["metrics"]["profile"] == "paper"
    assert record.PROFILE_ENV not in os.environ  # restored after the run
