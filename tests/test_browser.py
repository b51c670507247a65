"""Notebook 01 run from JupyterLab's own UI in a real (headless) Chromium, as a researcher would.

``make lab`` starts JupyterLab (as root here in CI, headless), the test opens notebook 01 in Chromium
through selenium, clicks Run > Run All Cells, waits for the last cell's output, and checks that the
figures rendered, that no cell printed an error (or anything on stderr), and that the run wrote its
metrics into the scratch folder (``HSP_SCRATCH_DIR``, so nothing lands in the repository). A
screenshot of the finished notebook is saved in the test's temporary folder (its path is printed).

The notebook is opened from a copy of ``notebooks/`` so that Lab's saving (the jupytext pairing
writes both files) cannot touch the repository's sources. Without Debian's ``chromium`` and
``chromium-driver`` (or without selenium) the test skips with the reason; with
``HSP_REQUIRE_BROWSER=1`` (set by .ci/run) it fails instead.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
REQUIRED = os.environ.get("HSP_REQUIRE_BROWSER", "") not in ("", "0")
NOTEBOOK = "01_environment_analysis"
RUN_TIMEOUT_S = 600  # notebook 01 takes about 30 s alone; generous for a loaded CI machine


def _browser_or_skip() -> tuple[str, str]:
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    missing = [name for name, path in (("chromium", chromium), ("chromedriver", driver)) if path is None]
    try:
        import selenium  # noqa: F401
    except ImportError:
        missing.append("the selenium package (environment.txt)")
    if missing:
        msg = (f"the browser test needs {', '.join(missing)} (Debian: apt-get install chromium chromium-driver; "
               "pip install -r environment.txt)")
        if REQUIRED:
            pytest.fail(f"HSP_REQUIRE_BROWSER is set but {msg}")
        pytest.skip(msg)
    return chromium, driver


def test_missing_browser_skips_or_fails_as_ci_demands(monkeypatch):
    """Without chromium the browser test skips with the reason; with HSP_REQUIRE_BROWSER it fails."""
    monkeypatch.setattr(shutil, "which", lambda name: None)
    for required, outcome in ((False, pytest.skip.Exception), (True, pytest.fail.Exception)):
        monkeypatch.setattr(sys.modules[__name__], "REQUIRED", required)
        with pytest.raises(outcome, match="chromium"):
            _browser_or_skip()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _lab_settings(settings: Path) -> None:
    """User settings for a disposable Lab: no autosave, every cell in the page, no news pop-up."""
    files = {
        "@jupyterlab/docmanager-extension/plugin.jupyterlab-settings": {"autosave": False},
        "@jupyterlab/notebook-extension/tracker.jupyterlab-settings": {"windowingMode": "none"},
        "@jupyterlab/apputils-extension/notification.jupyterlab-settings": {"fetchNews": "false",
                                                                              "checkForUpdates": False},
    }
    for rel, data in files.items():
        p = settings / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(data))


@pytest.fixture
def lab(tmp_path):
    """``make lab`` on a copy of the notebooks; yields (base URL with token, scratch folder)."""
    root = tmp_path / "lab_root"
    (root / "notebooks").mkdir(parents=True)
    for f in [*REPO.glob(f"notebooks/{NOTEBOOK}.*"), REPO / "notebooks" / "jupytext.toml"]:
        shutil.copy2(f, root / "notebooks" / f.name)
    scratch = tmp_path / "scratch"
    _lab_settings(tmp_path / "settings")
    port = _free_port()
    venv = Path(sys.prefix)
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "HSP_KIT_PROFILE")}
    env.update(HSP_SCRATCH_DIR=str(scratch), JUPYTERLAB_SETTINGS_DIR=str(tmp_path / "settings"),
               JUPYTERLAB_WORKSPACES_DIR=str(tmp_path / "workspaces"), JUPYTER_RUNTIME_DIR=str(tmp_path / "runtime"),
               PYTHONPATH=os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")])))
    log = open(tmp_path / "lab.log", "w+")
    # -o: the venv running these tests is installed already; make must not try to (re)install it.
    proc = subprocess.Popen(["make", "-s", "-C", str(REPO), "-o", f"{venv}/.installed", "lab", f"VENV={venv}",
                             f"LAB_PORT={port}", f"LAB_ROOT={root}"],
                            stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    try:
        url, t0 = None, time.monotonic()
        while url is None and time.monotonic() - t0 < 120:
            assert proc.poll() is None, (tmp_path / "lab.log").read_text()[-3000:]
            m = re.search(r"(http://127\.0\.0\.1:\d+)/lab[^\s?]*\?token=(\w+)", (tmp_path / "lab.log").read_text())
            url = m and (m.group(1), m.group(2))
            time.sleep(0.5)
        # As root (CI), JupyterLab refuses to start without --allow-root: a URL means make lab added it.
        assert url, "make lab printed no URL with a token:\n" + (tmp_path / "lab.log").read_text()[-3000:]
        yield url, scratch
    finally:
        os.killpg(proc.pid, signal.SIGTERM)  # the session make started: make and jupyter lab, ended by id
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        log.close()


@pytest.mark.notebook
@pytest.mark.slow
def test_lab_runs_notebook_01_from_the_ui(lab, tmp_path):
    chromium, driver_path = _browser_or_skip()
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support import expected_conditions as EC
    from selenium.webdriver.support.ui import WebDriverWait

    (base, token), scratch = lab
    opts = webdriver.ChromeOptions()
    opts.binary_location = chromium
    for a in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--disable-gpu", "--window-size=1400,1000",
              f"--user-data-dir={tmp_path / 'chromium'}"):
        opts.add_argument(a)
    driver = webdriver.Chrome(service=Service(driver_path), options=opts)
    shot = tmp_path / "lab_notebook01_after_run_all.png"
    try:
        driver.get(f"{base}/lab/tree/notebooks/{NOTEBOOK}.ipynb?token={token}")
        wait = WebDriverWait(driver, 180, poll_frequency=0.5)
        # loaded: every cell in the page (windowing off), and the status bar shows the kernel idle
        wait.until(lambda d: len(d.find_elements(By.CSS_SELECTOR, ".jp-NotebookPanel .jp-CodeCell")) >= 10)
        wait.until(lambda d: re.search(r"Python 3.*\|\s*Idle", d.find_element(By.CSS_SELECTOR, ".jp-StatusBar-Widget, #jp-main-statusbar").text))
        n_code = len(driver.find_elements(By.CSS_SELECTOR, ".jp-NotebookPanel .jp-CodeCell"))

        # Run > Run All Cells, from the menu bar, as a user would
        menu = [m for m in driver.find_elements(By.CSS_SELECTOR, ".lm-MenuBar-itemLabel") if m.text == "Run"]
        assert menu, "JupyterLab's menu bar has no Run menu"
        menu[0].click()
        WebDriverWait(driver, 20).until(EC.element_to_be_clickable(
            (By.XPATH, "//li[contains(@class, 'lm-Menu-item')][.//*[normalize-space() = 'Run All Cells']]"))).click()

        def finished(d):
            prompts = [p.text.strip() for p in d.find_elements(By.CSS_SELECTOR, ".jp-CodeCell .jp-InputPrompt")]
            last = d.find_elements(By.CSS_SELECTOR, ".jp-CodeCell:last-of-type .jp-OutputArea-output")
            return len(prompts) == n_code and all(re.fullmatch(r"\[\d+\]:", p) for p in prompts) and bool(last)

        WebDriverWait(driver, RUN_TIMEOUT_S, poll_frequency=1).until(finished)
        driver.save_screenshot(str(shot))
        print(f"screenshot: {shot}")

        errors = [e.text[:500] for e in driver.find_elements(
            By.CSS_SELECTOR, '.jp-OutputArea-output[data-mime-type="application/vnd.jupyter.stderr"]')]
        assert not errors, f"stderr/error output in the notebook: {errors}"
        images = driver.execute_script(
            "return Array.from(document.querySelectorAll('.jp-OutputArea-output img'))"
            ".map(i => [i.naturalWidth, i.naturalHeight]);")
        assert len(images) >= 5 and all(w > 100 and h > 50 for w, h in images), images
        # the run in Lab wrote to the scratch folder (the kernel starts in notebooks/ of the copy)
        metrics = json.loads((scratch / NOTEBOOK / "metrics.json").read_text())["metrics"]
        assert metrics["n_start_states"] == {"8": 140, "16": 780}
        assert (scratch / "figures" / "fig01_environments.png").exists()
        assert not (tmp_path / "lab_root" / "notebooks" / "results").exists()
    finally:
        if not shot.exists():
            driver.save_screenshot(str(tmp_path / "lab_notebook01_on_failure.png"))
        driver.quit()
