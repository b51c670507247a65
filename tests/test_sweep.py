"""Sweeps on Ray: same results as training in process, a killed worker, an interrupted driver, bad input.

One local Ray (2 CPUs) serves the whole session (``ray_local`` in conftest.py).
"""
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pandas as pd
import pytest
import torch

from hsp_lib.rl import sweep
from hsp_lib.rl.agent import DQNConfig
from hsp_lib.rl.training import train_population

REPO = Path(__file__).resolve().parents[1]
GRID = {"size": [8], "algorithm": ["dqn", "hsp-dqn"], "seed": [0, 1], "n_episodes": 16, "checkpoint_every": 4,
        "memory": 300}


def log_without_time(path):
    return pd.read_csv(path).drop(columns=["wall_s"])


def attempts(run_dir):
    p = Path(run_dir) / sweep.ATTEMPTS
    return [json.loads(line) for line in p.read_text().splitlines()] if p.exists() else []


def interrupted_sweep(grid_file, root, address, ready, signum, *flags) -> tuple[int | None, str]:
    """Start the sweep's command line on ``grid_file``, send ``signum`` once ``ready()`` holds (polled every
    50 ms, for up to 300 s), and return its exit code and standard error."""
    cmd = [sys.executable, "-m", "hsp_lib.rl.sweep", str(grid_file), "--root", str(root), "--address", address,
           "--no-progress", *flags]
    proc = subprocess.Popen(cmd, env=dict(os.environ, PYTHONPATH=str(REPO), RAY_AUTH_MODE="token"), cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if ready():
                proc.send_signal(signum)
                break
            time.sleep(0.05)
        _, err = proc.communicate(timeout=150)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, err


def assert_same_run(a, b):
    pd.testing.assert_frame_equal(log_without_time(Path(a) / "log.csv"), log_without_time(Path(b) / "log.csv"))
    sa = torch.load(Path(a) / "model.pt", weights_only=True)
    sb = torch.load(Path(b) / "model.pt", weights_only=True)
    assert sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The grid's four runs trained directly in this process (no Ray)."""
    root = tmp_path_factory.mktemp("direct")
    runs = sweep.expand(GRID)
    train_population(list(runs.values()), [root / n for n in runs], progress=False)
    return root


def test_grid_names_axes_and_per_size_values():
    runs = sweep.expand({"size": [8, 16], "algorithm": "dqn", "seed": [0, 1], "gamma": [0.9, 0.95],
                         "n_episodes": {8: 30, 16: 80}, "hidden": [[64], [32, 32]]})
    assert len(runs) == 16
    cfg = runs["16x16/dqn/gamma=0.9,hidden=32-32/seed1"]
    assert (cfg.size, cfg.n_episodes, cfg.hidden, cfg.gamma, cfg.seed) == (16, 80, (32, 32), 0.9, 1)
    assert runs["8x8/dqn/gamma=0.95,hidden=64/seed0"].n_episodes == 30
    assert list(sweep.expand({"seed": [3], "hidden": [16, 16]})) == ["16x16/hsp-dqn/seed3"]  # one hidden value
    pops = sweep.populations(runs, slots=2)
    assert sorted(n for p in pops for n in p) == sorted(runs)
    # one size and one set of widths per population (tensor shapes), 2 populations per (size, hidden)
    assert all(len({(runs[n].size, runs[n].hidden) for n in p}) == 1 for p in pops) and len(pops) == 8
    keras = sweep.expand({"size": 8, "seed": [0, 1], "loss_reduction": ["sum", "keras_per_sample"]})
    assert sorted(map(sorted, sweep.populations(keras, slots=1))) == [
        ["8x8/hsp-dqn/loss_reduction=keras_per_sample/seed0", "8x8/hsp-dqn/loss_reduction=keras_per_sample/seed1"],
        ["8x8/hsp-dqn/loss_reduction=sum/seed0", "8x8/hsp-dqn/loss_reduction=sum/seed1"]]  # the Keras reading apart
    assert all(len(p) == 1 for p in sweep.populations(runs, slots=2, population=1))


@pytest.mark.slow
def test_sweep_on_ray_equals_direct_training(ray_local, reference, tmp_path):
    result = sweep.run(GRID, tmp_path, progress=False)
    assert sorted(result.trained) == sorted(result.runs) and len(result.runs) == 4
    for name in result.runs:
        assert_same_run(tmp_path / name, reference / name)
        (att,) = attempts(tmp_path / name)
        assert att["pid"] != os.getpid() and att["checkpoint_episode"] is None  # a Ray worker, from scratch
    table = pd.read_csv(tmp_path / "sweep.csv")
    assert list(table.run) == list(result.runs) and (table.episodes == 16).all() and (table.starts == 140).all()
    md = (tmp_path / "sweep.md").read_text()
    assert "| 8x8/dqn/seed0 | 8 | dqn | 0 | 16 |" in md  # integers printed as integers


@pytest.mark.slow
def test_killed_worker_is_retried_and_its_run_resumes(ray_local, reference, tmp_path):
    target = tmp_path / "8x8/hsp-dqn/seed1"
    out: dict = {}
    driver = threading.Thread(target=lambda: out.update(result=sweep.run(GRID, tmp_path, progress=False, poll_s=0.2)))
    driver.start()
    killed = None
    deadline = time.monotonic() + 300
    while killed is None and time.monotonic() < deadline and driver.is_alive():
        att = attempts(target)
        log = target / "log.csv"
        rows = log.read_text().count("\n") - 1 if log.exists() else 0
        if att and rows >= 4 and (target / "checkpoint.pt").exists() and not (target / "model.pt").exists():
            killed = att[-1]["pid"]
            os.kill(killed, signal.SIGKILL)  # the worker process training the target run, mid-run
        time.sleep(0.05)
    driver.join(300)
    assert killed is not None, "the target run finished before the test could kill its worker"
    result = out["result"]
    first, second = attempts(target)
    assert first["pid"] == killed and second["pid"] != killed and second["checkpoint_episode"] >= 4
    for name in result.runs:
        assert_same_run(tmp_path / name, reference / name)
    table = pd.read_csv(tmp_path / "sweep.csv")
    assert sorted(table.run) == sorted(result.runs) and len(table) == 4


@pytest.mark.slow
def test_interrupted_driver_restarts_without_retraining_finished_runs(ray_local, reference, tmp_path):
    order = list(sweep.expand(GRID))
    grid_file = tmp_path / "grid.json"
    grid_file.write_text(json.dumps(GRID))

    def finished_runs(root):
        return [n for n in order if (root / n / "summary.json").exists() and (root / n / "model.pt").exists()]

    def part_trained(root):
        return [n for n in order if n not in finished_runs(root) and (root / n / "checkpoint.pt").exists()]

    # A scheduler's stop (SIGTERM) once one run has finished and one is part-trained. The stop takes a
    # moment to reach the worker (the driver's poll, then Ray's cancel), and a 16-episode run can finish in
    # it; what counts is the state the stop left, read after it. Where the part-trained run finished before
    # the stop reached it, the stop is tried again on a fresh folder, so that a resume is always exercised.
    for attempt in range(3):
        root = tmp_path / f"s{attempt}"
        returncode, err = interrupted_sweep(grid_file, root, ray_local,
                                            lambda root=root: bool(finished_runs(root) and part_trained(root)),
                                            signal.SIGTERM, "--cpus", "1", "--population", "1")
        assert returncode == 130, err
        assert "sweep interrupted" in err
        finished, unfinished = finished_runs(root), part_trained(root)
        if finished and unfinished:
            break
    else:
        pytest.fail("in 3 tries the part-trained run always finished before the SIGTERM reached its worker")
    mtimes = {n: (root / n / "model.pt").stat().st_mtime_ns for n in finished}
    result = sweep.run(GRID, root, progress=False)  # the driver again (this process, same cluster)
    assert sorted(result.trained) == sorted(n for n in order if n not in finished)  # exactly the unfinished runs
    for n in finished:
        assert (root / n / "model.pt").stat().st_mtime_ns == mtimes[n] and len(attempts(root / n)) == 1
    for n in unfinished:
        assert attempts(root / n)[-1]["checkpoint_episode"] >= 4  # resumed, not restarted
    for name in order:
        assert_same_run(root / name, reference / name)
    assert len(pd.read_csv(root / "sweep.csv")) == 4
    again = sweep.run(GRID, root, progress=False)
    assert again.trained == []


@pytest.mark.slow
def test_a_failing_run_is_reported_and_the_others_finish(ray_local, tmp_path):
    grid = dict(GRID, algorithm=["dqn"], n_episodes=4)
    bad = tmp_path / "8x8/dqn/seed1"
    bad.mkdir(parents=True)
    (bad / "checkpoint.pt").write_bytes(b"not a checkpoint")  # not retried: a ValueError, not an OSError
    with pytest.raises(sweep.SweepError, match=r"1 of 2 runs failed(.|\n)*8x8/dqn/seed1: ValueError: .*checkpoint.pt: not a readable"):
        sweep.run(grid, tmp_path, progress=False)
    assert (tmp_path / "8x8/dqn/seed0/model.pt").exists() and len(attempts(bad)) == 1
    assert list(pd.read_csv(tmp_path / "sweep.csv").run) == ["8x8/dqn/seed0"]
    assert not list(tmp_path.glob(".hsp-sweep-*"))  # the sweep's marker is removed


def test_task_refuses_a_results_folder_it_does_not_share(tmp_path):
    with pytest.raises(sweep.SweepError, match=f"results folder {tmp_path} is not the driver's on node .*shared folder"):
        sweep._train_task(["8x8/dqn/seed0"], [DQNConfig(size=8).to_dict()], str(tmp_path), "0" * 32, "cpu", 1)
    assert not (tmp_path / "8x8").exists()


@pytest.mark.slow
def test_finished_run_with_another_config_is_refused(reference, tmp_path):
    shutil.copytree(reference / "8x8/dqn/seed0", tmp_path / "8x8/dqn/seed0")
    with pytest.raises(ValueError, match=r"8x8/dqn/seed0: made with a different config \{'gamma': \(0.95, 0.5\)\} \(folder, now\)"):
        sweep.run(dict(GRID, gamma=0.5), tmp_path, progress=False)


# ----------------------------------------------------------------------------- bad input
def _main(capsys, *argv):
    rc = sweep.main([str(a) for a in argv])
    return rc, capsys.readouterr().err


def test_unknown_config_field_is_named(tmp_path, capsys):
    grid = tmp_path / "grid.yaml"
    grid.write_text("size: [8]\ngama: [0.9, 0.95]\n")
    rc, err = _main(capsys, grid, "--root", tmp_path / "r")
    assert rc == 2 and "grid.yaml" in err and "unknown DQNConfig field 'gama'" in err and "'gamma'" in err
    rc, err = _main(capsys, "--root", tmp_path / "r", "--set", "gamm=0.9")
    assert rc == 2 and "--set 'gamm=0.9'" in err and "'gamm'" in err
    with pytest.raises(ValueError, match="unknown DQNConfig field 'lr_decay'"):
        sweep.run({"seed": [0], "lr_decay": 0.5}, tmp_path / "r")
    assert not (tmp_path / "r").exists()


def test_empty_grid_is_refused(tmp_path, capsys):
    grid = tmp_path / "grid.yaml"
    for text, what in [("", "empty grid"), ("{}", "empty grid"), ("size: [8]\nseed: []\n", "axis 'seed' is an empty list")]:
        grid.write_text(text)
        rc, err = _main(capsys, grid, "--root", tmp_path / "r")
        assert rc == 2 and "grid.yaml" in err and what in err, err
    with pytest.raises(ValueError, match="empty grid"):
        sweep.run([], tmp_path / "r")


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_unreachable_address_fails_quickly_naming_it(tmp_path):
    address = f"127.0.0.1:{_free_port()}"
    proc = subprocess.run([sys.executable, "-m", "hsp_lib.rl.sweep", "--root", str(tmp_path), "--size", "8",
                           "--set", "n_episodes=2", "--address", address], env=dict(os.environ, PYTHONPATH=str(REPO)),
                          cwd=REPO, capture_output=True, text=True, timeout=120)  # a hang fails here
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("error:") == 1 and f"Ray cluster at '{address}'" in proc.stderr
    assert "connection refused" in proc.stderr


@pytest.mark.slow
def test_open_port_that_is_not_a_ray_head_fails_within_the_timeout(tmp_path, monkeypatch):
    with socket.socket() as srv:  # listens (TCP connects succeed) but never answers Ray's protocol
        srv.bind(("127.0.0.1", 0))
        srv.listen()
        address = f"127.0.0.1:{srv.getsockname()[1]}"
        with pytest.raises(ConnectionError, match=f"Ray cluster at '{address}': port .* (no Ray head answered within 2 s|is not a Ray head)"):
            sweep.probe(address, timeout_s=2)
        monkeypatch.setenv("RAY_ADDRESS", address)  # the environment variable is read the same way
        with pytest.raises(ConnectionError, match=f"Ray cluster at '{address}'"):
            sweep.run({"size": [8], "n_episodes": 2}, tmp_path, connect_timeout_s=2)


@pytest.mark.slow
def test_probe_accepts_a_running_ray_head(ray_local):
    t0 = time.monotonic()
    sweep.probe(ray_local, timeout_s=5)  # the session's local Ray: its GCS answers the HTTP/2 handshake
    assert time.monotonic() - t0 < 5


def test_probe_names_a_server_of_another_protocol():
    with socket.socket() as srv:  # answers like an HTTP/1.1 server, then closes
        srv.bind(("127.0.0.1", 0))
        srv.listen()
        address = f"127.0.0.1:{srv.getsockname()[1]}"

        def answer():
            conn, _ = srv.accept()
            with conn:
                conn.recv(64)
                conn.sendall(b"HTTP/1.1 400 Bad Request\r\n\r\n")

        t = threading.Thread(target=answer, daemon=True)
        t.start()
        with pytest.raises(ConnectionError, match=f"Ray cluster at '{address}': port .* is not a Ray head .*it sent b'HTTP/1.1"):
            sweep.probe(address, timeout_s=5)
        t.join(5)


def test_local_default_asks_ray_for_a_new_local_instance(tmp_path, monkeypatch):
    """Without an address, and with --address local, ray.init is asked for a Ray of its own (address='local'),
    so a cluster file another Ray left under RAY_TMPDIR is not read; no probe of a host called 'local'."""
    import ray

    (tmp_path / "ray").mkdir()
    (tmp_path / "ray" / "ray_current_cluster").write_text("127.0.0.1:1\n")  # stale: nothing listens there
    monkeypatch.setenv("RAY_TMPDIR", str(tmp_path))
    monkeypatch.setenv("RAY_ADDRESS", "")
    calls = []
    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    monkeypatch.setattr(ray, "init", lambda **kw: calls.append(kw))
    monkeypatch.setattr(ray, "shutdown", lambda: None)
    monkeypatch.setattr(sweep, "probe", lambda *a, **k: pytest.fail("probed"))
    from hsp_lib.rl import raysession
    monkeypatch.setattr(raysession, "probe", lambda *a, **k: pytest.fail("probed"))
    for address in (None, "local"):
        with raysession.ray_session(address, cpus=1):
            pass
    assert [c["address"] for c in calls] == ["local", "local"] and calls[0]["num_cpus"] == 1


@pytest.mark.slow
def test_local_sweep_runs_beside_another_ray_whose_cluster_file_it_finds(ray_local, tmp_path):
    """The default local sweep with RAY_TMPDIR's cluster file naming another Ray that is up (the session's)."""
    tmpdir = Path(tempfile.mkdtemp(prefix="rt", dir="/tmp"))  # short: Ray's socket paths live under it
    try:
        (tmpdir / "ray").mkdir()
        (tmpdir / "ray" / "ray_current_cluster").write_text(ray_local + "\n")
        env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"} | {"PYTHONPATH": str(REPO), "RAY_TMPDIR": str(tmpdir)}
        proc = subprocess.run([sys.executable, "-m", "hsp_lib.rl.sweep", "--root", str(tmp_path), "--size", "8",
                               "--algorithm", "hsp-dqn", "--seeds", "0", "--set", "n_episodes=3", "--cpus", "1",
                               "--no-progress"], env=env, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "8x8/hsp-dqn/seed0/model.pt").exists()


def test_dry_run_names_the_episode_a_run_resumes_from(tmp_path, capsys):
    run = tmp_path / "8x8/dqn/seed0"
    run.mkdir(parents=True)
    torch.save({"episode": 7}, run / "checkpoint.pt")
    rc = sweep.main(["--root", str(tmp_path), "--size", "8", "--algorithm", "dqn", "hsp-dqn", "--seeds", "0",
                     "--set", "n_episodes=20", "--dry-run"])
    out = capsys.readouterr().out
    assert rc == 0
    assert "8x8/dqn/seed0  (20 episodes, resume from episode 7)" in out and "8x8/hsp-dqn/seed0  (20 episodes, to train)" in out


def test_progress_counts_the_last_complete_row_of_each_log(tmp_path):
    (tmp_path / "a").mkdir()
    counter = sweep._Episodes({"a": tmp_path / "a", "b": tmp_path / "b"})
    assert counter.count("b") == 0  # no log yet
    (tmp_path / "a" / "log.csv").write_text("episode,level\n")
    assert counter.count("a") == 0
    (tmp_path / "a" / "log.csv").write_text("episode,level\n1,1\n2,1\n3,1\n4,")  # a row being written
    assert counter.count("a") == 3
    (tmp_path / "a" / "log.csv").write_text("episode,level\n1,1\n")  # truncated to its checkpoint on resume
    assert counter.count("a") == 1


@pytest.mark.slow
def test_ctrl_c_saves_each_run_where_it_is_and_the_sweep_resumes_from_there(ray_local, tmp_path):
    """SIGINT to the sweep's driver: the task ends its episode and checkpoints it (no periodic checkpoint
    falls in the run), the driver names it; the sweep again resumes there and equals an uninterrupted run."""
    grid = {"size": 8, "algorithm": "hsp-dqn", "seed": 2, "n_episodes": 120, "checkpoint_every": 1000, "memory": 300}
    (name, cfg), = sweep.expand(grid).items()
    train_population([cfg], [tmp_path / "direct"], progress=False)
    grid_file = tmp_path / "grid.json"
    grid_file.write_text(json.dumps(grid))
    root = tmp_path / "s"
    log = root / name / "log.csv"
    returncode, err = interrupted_sweep(grid_file, root, ray_local,  # Ctrl-C once two episodes are flushed
                                        lambda: log.exists() and log.read_text().count("\n") >= 3, signal.SIGINT)
    assert returncode == 130, err
    episode = torch.load(root / name / "checkpoint.pt", weights_only=True)["episode"]
    assert 2 <= episode < 120 and f"{name} at episode {episode}" in err, err
    assert len(pd.read_csv(root / name / "log.csv")) == episode
    result = sweep.run(grid, root, progress=False)
    assert result.trained == [name] and attempts(root / name)[-1]["checkpoint_episode"] == episode
    assert_same_run(root / name, tmp_path / "direct")
