"""Headless notebook runner: ``python -m hsp_lib.kit.notebooks``.

    python -m hsp_lib.kit.notebooks --list                       # notebooks in order, with parameters
    python -m hsp_lib.kit.notebooks run --profile smoke          # all of them, quick look
    python -m hsp_lib.kit.notebooks run 01_environment_analysis --profile paper -p seed 3 --results /tmp/mine
    python -m hsp_lib.kit.notebooks sync                         # regenerate .ipynb from the .py sources

Notebooks are authored as jupytext percent-format ``notebooks/NN_name.py`` files (readable diffs)
and paired with an output-free ``notebooks/NN_name.ipynb`` that papermill executes; ``sync``
writes the ``.ipynb`` and the tests check the pair agrees. A profile is a YAML file in
``notebooks/profiles/`` giving each notebook's parameters.

Before running anything the runner refuses: a notebook without exactly one cell tagged
``parameters``, a parameter name the notebook does not declare, and a value of the wrong type.
It stops at the first failing notebook with a non-zero exit and that cell's error. For every
executed notebook ``<results>/manifest.json`` records commit, profile, parameters, seeds, times,
library versions and the files written (path, sha256).

Where results go: ``--results`` if given, else the profile's ``results_dir``, else the git-ignored
scratch folder ``results/scratch/``. Only the ``paper`` profile may write the committed ``results/``
(``hsp_lib.kit.record.results_root`` refuses it to everything else, plain papermill and JupyterLab
included), so the committed files and their manifest stay in step; and only with the profile's own
values: ``-p`` there is refused unless ``--results`` names the folder (naming ``results`` itself
replaces the committed results with the overridden ones, said on stderr before anything runs).

The console gets one line per notebook (its time and its folder); the cell-by-cell progress and the
notebooks' own output go to :func:`log_path` (git-ignored). Expected durations have one source, the
profiles' ``expected_minutes`` (:func:`expected_minutes`), which the runner prints and the README quotes.
"""
from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from . import checks, notebook_sync, provenance
from .record import COMMITTED_RESULTS, METRICS_FILE, PROFILE_ENV, scratch_root, sha256_of

REPO = Path(__file__).resolve().parents[2]
NOTEBOOK_DIR = REPO / "notebooks"
PROFILE_DIR = NOTEBOOK_DIR / "profiles"
KERNEL = notebook_sync.KERNEL
RESERVED = {"results_dir"}  # set by the runner, not by profiles or -p
# The kernel's own log carries nothing about the notebook (cell errors come back through the notebook):
# ipykernel's warning that a local kernel talks TCP without encryption, and the 'KeyboardInterrupt caught
# in kernel' that jupyter_client's interrupt-before-shutdown triggers, printed before a failing cell's error.
KERNEL_ARGS = ["--IPKernelApp.log_level=CRITICAL"]


class RunnerError(Exception):
    """A problem found before or while running; printed without a traceback."""


# ----------------------------------------------------------------------------- discovery
def notebook_names() -> list[str]:
    return sorted(p.stem for p in NOTEBOOK_DIR.glob("[0-9][0-9]_*.py"))


def ipynb_path(name: str) -> Path:
    return NOTEBOOK_DIR / f"{name}.ipynb"


def resolve(names: list[str]) -> list[str]:
    known = notebook_names()
    out = []
    for n in names:
        matches = [k for k in known if k == n or k.startswith(n + "_") or k.split("_", 1)[0] == n]
        if len(matches) != 1:
            raise RunnerError(f"unknown notebook {n!r}: choose from {', '.join(known)}")
        out.append(matches[0])
    return out


def sync(check: bool = False, prefer: str | None = None) -> list[str]:
    """Keep every notebook's ``.py`` and ``.ipynb`` in step (:func:`hsp_lib.kit.notebook_sync.sync`)."""
    try:
        return notebook_sync.sync(NOTEBOOK_DIR, notebook_names(), check, prefer)
    except notebook_sync.SyncError as exc:
        raise RunnerError(str(exc)) from exc


# ----------------------------------------------------------------------------- parameters
@dataclass
class Param:
    name: str
    type: str
    default: Any
    help: str


def parameters(name: str) -> dict[str, Param]:
    """The notebook's parameters (papermill's inspection), after checking the parameters tag."""
    import nbformat
    from papermill.inspection import inspect_notebook

    path = ipynb_path(name)
    if not path.exists():
        raise RunnerError(f"{path} does not exist: run `python -m hsp_lib.kit.notebooks sync`")
    nb = nbformat.read(path, as_version=4)
    tagged = [c for c in nb.cells if "parameters" in c.get("metadata", {}).get("tags", [])]
    if len(tagged) != 1:
        raise RunnerError(f"{path.name}: needs exactly one cell tagged 'parameters', found {len(tagged)}")
    found = inspect_notebook(str(path))
    import re

    for line in tagged[0].source.splitlines():
        m = re.match(r"\s*([A-Za-z_]\w*)\s*[:=]", line)
        if m and m.group(1) not in found:
            raise RunnerError(f"{path.name}: papermill could not parse the parameter line {line.strip()!r} "
                              "(keep '=' out of its comment)")
    out = {}
    for k, p in found.items():
        default = p["default"]
        try:
            default = yaml.safe_load(default)
        except yaml.YAMLError:
            pass
        out[k] = Param(k, p["inferred_type_name"], default, p["help"])
    return out


def _check_type(nb: str, p: Param, value: Any, where: str | None = None) -> Any:
    """Return ``value`` coerced to ``p.type`` or raise naming where it came from (``where``: the file or
    the command line, and the field; default the notebook and the parameter)."""
    t = p.type.replace(" ", "")

    def bad():
        return RunnerError(f"{where or f'{nb}: parameter {p.name!r}'}: must be {p.type}, got {value!r} "
                           f"({type(value).__name__})")

    def scalar(kind, v):
        if kind == "int":
            if isinstance(v, bool) or not isinstance(v, int):
                raise bad()
            return v
        if kind == "float":
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise bad()
            return float(v)
        if kind == "bool":
            if not isinstance(v, bool):
                raise bad()
            return v
        if kind == "str":
            if not isinstance(v, str):
                raise bad()
            return v
        raise RunnerError(f"{nb}: parameter {p.name!r} has an unsupported type annotation {p.type!r}")

    if t.startswith("list[") and t.endswith("]"):
        if not isinstance(value, list):
            raise bad()
        return [scalar(t[5:-1], v) for v in value]
    return scalar(t, value)


def _parse_cli(value: str, p: Param) -> Any:
    if p.type == "str":
        return value
    try:
        return checks.strict_yaml(value)               # decimal numbers, true/false (hsp_lib.kit.checks)
    except yaml.YAMLError:
        return value


def profile_path(profile: str) -> Path:
    return PROFILE_DIR / f"{profile}.yaml"


def load_profile(profile: str) -> dict:
    path = profile_path(profile)
    if not path.exists():
        choices = ", ".join(sorted(p.stem for p in PROFILE_DIR.glob("*.yaml")))
        raise RunnerError(f"unknown profile {profile!r}: choose from {choices}")
    data = checks.read_profile(path, RunnerError)     # YAML, its shape and types (hsp_lib.kit.checks)
    unknown = set(data) - {"results_dir", "timeout_s", "notebooks"}
    name = checks.shown_path(path)
    if unknown:
        raise RunnerError(f"{name}: unknown key(s) {sorted(unknown)}")
    for nb, entry in (data.get("notebooks") or {}).items():
        if nb not in notebook_names():
            raise RunnerError(f"{name}: unknown notebook {nb!r}")
        extra = set(entry or {}) - {"parameters", "expected_minutes", "timeout_s"}
        if extra:
            raise RunnerError(f"{name}: notebook {nb}: unknown key(s) {sorted(extra)}")
    return data


def plan(names: list[str], profile: str, overrides: list[tuple[str, str]]) -> list[tuple[str, dict, dict, float]]:
    """Validate everything up front.

    Returns per notebook ``(name, parameters to pass, effective parameters, expected minutes)``, the
    effective ones being the notebook's defaults overlaid with the profile's and ``-p`` values. A bad
    value is refused naming its source: the profile file and the field, or the command line.
    """
    prof = load_profile(profile)
    source = checks.shown_path(profile_path(profile))
    entries = prof.get("notebooks") or {}
    jobs = []
    used = set()
    for nb in names:
        declared = parameters(nb)
        entry = entries.get(nb) or {}
        params, where = {}, {}
        for k, v in (entry.get("parameters") or {}).items():
            where[k] = f"{source}: notebooks.{nb}.parameters.{k}"
            if k in RESERVED:
                raise RunnerError(f"{where[k]}: set by the runner (use --results)")
            if k not in declared:
                raise RunnerError(f"{where[k]}: unknown parameter; {nb} declares {sorted(declared)}")
            params[k] = _check_type(nb, declared[k], v, where[k])
        for k, raw in overrides:
            if k in declared and k not in RESERVED:
                where[k] = f"command line: -p {k} (for {nb})"
                params[k] = _check_type(nb, declared[k], _parse_cli(raw, declared[k]), where[k])
                used.add(k)
        effective = {k: p.default for k, p in declared.items() if k not in RESERVED} | params
        checks.check_values(nb, params, RunnerError, where)  # ranges and choices, before anything runs
        jobs.append((nb, params, effective, float(entry.get("expected_minutes", 0))))
    for k, _ in overrides:
        if k in RESERVED:
            raise RunnerError(f"-p {k}: set by the runner; use --results instead")
        if k not in used:
            valid = sorted({p for nb in names for p in parameters(nb)} - RESERVED)
            raise RunnerError(f"-p {k}: unknown parameter name for {', '.join(names)}; valid names: {', '.join(valid)} "
                              "(`python -m hsp_lib.kit.notebooks --list` shows each notebook's parameters with types and defaults)")
    return jobs


def expected_minutes(profile: str) -> float:
    """A profile's expected duration, all notebooks in order: the sum of its ``expected_minutes``."""
    return sum(float((e or {}).get("expected_minutes", 0)) for e in (load_profile(profile).get("notebooks") or {}).values())


def log_path(profile: str) -> Path:
    """Where a run of ``profile`` logs its cells and the notebooks' output (rewritten by every run)."""
    return scratch_root() / "logs" / f"{profile}.log"


def _shown(path: Path) -> str:
    return str(path.relative_to(REPO)) if path.is_relative_to(REPO) else str(path)


def minutes_str(minutes: float) -> str:
    """'under 1 min' below a minute, else 'about N min'."""
    return "under 1 min" if minutes < 1 else f"about {minutes:.0f} min"


# ----------------------------------------------------------------------------- manifest
def _git(*args: str) -> str:
    return provenance.git(REPO, *args)


def code_record(nb: str, modules: list[str]) -> dict[str, Any]:
    """The code a notebook's results depend on (:func:`hsp_lib.kit.provenance.code_record`)."""
    return provenance.code_record(NOTEBOOK_DIR / f"{nb}.py", modules)


def check_results(results: Path = COMMITTED_RESULTS) -> list[tuple[str, bool, str]]:
    """Per notebook: ``(name, ok, why)``, whether its committed results still match the current code:
    its manifest entry is ``ok``, not made from a changed working tree, with today's paper-profile
    parameters, the same code (its ``.py`` and every library module it imported, compared without
    docstrings and comments; the training semantics key is part of that code), and every file it
    recorded has the bytes it recorded. ``why`` says what it promises: the same bits on the CPU it ran on, the same semantics
    everywhere."""
    path = results / "manifest.json"
    entries = json.loads(path.read_text()).get("notebooks", {}) if path.exists() else {}
    committed = results.resolve() == COMMITTED_RESULTS.resolve()
    out = []
    for nb in notebook_names():
        e = entries.get(nb)
        if e is None:
            out.append((nb, False, "never run by the runner into this folder"))
            continue
        commit, problems = str(e.get("git_commit", "")), []
        if e.get("status") != "ok":
            problems.append(f"status {e.get('status')!r}")
        if e.get("profile") != "paper" and committed:
            problems.append(f"profile {e.get('profile')!r}, not paper")
        if e.get("git_dirty"):
            problems.append("made from a working tree with uncommitted code changes")
        if e.get("profile") == "paper" and not e.get("overridden") and "parameters" in e:
            try:
                today = plan([nb], "paper", [])[0][2]
            except RunnerError as exc:
                today = {"?": str(exc)}
            ran = {k: v for k, v in (e.get("parameters") or {}).items() if k != "results_dir"}
            diff = sorted(k for k in set(today) | set(ran) if today.get(k) != ran.get(k))
            if diff:
                problems.append(f"paper-profile parameters changed since: {', '.join(diff[:4])}")
        problems += provenance.same_code(REPO, NOTEBOOK_DIR / f"{nb}.py", e)
        bad = [f["path"] for f in e.get("files", []) if not (results / f["path"]).exists()
               or sha256_of(results / f["path"]) != f["sha256"]]
        if bad:
            problems.append(f"{len(bad)} recorded file(s) differ or are missing, e.g. {bad[0]}")
        ok = not problems
        why = "; ".join(problems) if problems else f"matches today's code (commit {commit[:7]}, {e.get('wall_s')} s): {provenance.bits_promise(e)}"
        out.append((nb, ok, why))
    return out


REPORT = "paper_vs_kit.md"
"""Each notebook that compares with the paper writes ``<results>/<notebook>/paper_vs_kit.md`` (its section);
the runner joins the sections, in notebook order, into ``<results>/paper_vs_kit.md`` after every notebook."""
HEADLINE = "verdict.md"
"""A notebook that answers the paper's question also writes ``<results>/<notebook>/verdict.md``: the answer in
a few lines, which opens ``<results>/paper_vs_kit.md`` before every section."""


def write_report(results: Path) -> Path | None:
    """``<results>/paper_vs_kit.md`` from the notebooks' sections there (None if none wrote one). Each
    section is headed by the commit and status its manifest entry records, so a section from an older run
    says so."""
    sections = [(nb, results / nb / REPORT) for nb in notebook_names() if (results / nb / REPORT).exists()]
    if not sections:
        return None
    manifest = json.loads((results / "manifest.json").read_text()) if (results / "manifest.json").exists() else {}
    entries = manifest.get("notebooks", {})
    lines = ["# The paper beside the kit", "",
             "Joined by the notebook runner from the sections the notebooks write (`<results>/<notebook>/paper_vs_kit.md`); "
             "each number is computed by the notebook named above its section, from the runs its manifest entry records.", ""]
    for nb in notebook_names():
        head = results / nb / HEADLINE
        if head.exists():
            commit = str(entries.get(nb, {}).get("git_commit", "unknown"))[:7]
            lines += ["## The verdict in one minute", "", f"*From `notebooks/{nb}` (commit {commit}); its section below "
                      "has every table behind it.*", "", head.read_text().rstrip(), ""]
    for nb, path in sections:
        e = entries.get(nb, {})
        commit = str(e.get("git_commit", "unknown"))[:7]
        lines += [f"<!-- {nb}: commit {commit}{' (dirty)' if e.get('git_dirty') else ''}, profile {e.get('profile', '?')}, "
                  f"status {e.get('status', 'not run by the runner')} -->",
                  f"*From `notebooks/{nb}` (commit {commit}, profile {e.get('profile', '?')}).*", "",
                  path.read_text().rstrip(), ""]
    out = results / REPORT
    out.write_text("\n".join(lines).rstrip() + "\n")
    return out


# ----------------------------------------------------------------------------- execution
def run(names: list[str], profile: str, overrides: list[tuple[str, str]], results: Path | None, timeout_s: int | None) -> int:
    import logging

    import papermill as pm
    from papermill.exceptions import PapermillExecutionError

    prof = load_profile(profile)
    named = results is not None
    results = Path(results or prof.get("results_dir") or scratch_root())
    if not results.is_absolute():
        results = REPO / results
    if results.resolve() == COMMITTED_RESULTS.resolve() and profile != "paper":
        raise RunnerError(f"--results {results}: the committed results are written by the paper profile only "
                          "(with their manifest); leave --results out to write under the profile's folder or scratch")
    stale = sync(check=True)
    if stale:
        raise RunnerError(f"notebooks out of sync with their .py sources: {stale}; run `python -m hsp_lib.kit.notebooks sync`")
    jobs = plan(names, profile, overrides)
    if overrides and results.resolve() == COMMITTED_RESULTS.resolve():
        given = " ".join(f"-p {k} {v}" for k, v in overrides)
        if not named:
            raise RunnerError(f"{given}: the {profile} profile writes the committed results/, which hold its own values; "
                              "name a results folder for a run with other values (--results DIR), or --results results "
                              "to replace the committed results with these on purpose")
        print(f"WARNING: {given} replaces the committed results of {', '.join(j[0] for j in jobs)} in {results} "
              "(its files and manifest entries) with results of other values than the profile's", file=sys.stderr)
    timeout = int(timeout_s or prof.get("timeout_s") or 3600)
    total = sum(job[-1] for job in jobs)
    log_file = log_path(profile)
    log_file.parent.mkdir(parents=True, exist_ok=True)
    print(f"profile {profile}: {len(jobs)} notebook(s), expected {minutes_str(total)} on 2 cores; "
          f"results -> {_shown(results)}; details -> {_shown(log_file)}", flush=True)
    # Cell-by-cell progress and the notebooks' own output (tqdm bars included) go to the log file only.
    pm_logger = logging.getLogger("papermill")
    handler = logging.FileHandler(log_file, mode="w")
    handler.setFormatter(logging.Formatter("    %(message)s"))
    saved = pm_logger.level, pm_logger.propagate
    pm_logger.addHandler(handler)
    pm_logger.setLevel(logging.INFO)
    pm_logger.propagate = False
    t_run = time.perf_counter()
    commit = _git("rev-parse", "HEAD") or "unknown"
    dirty = provenance.code_dirty(REPO)
    previous = os.environ.get(PROFILE_ENV)
    os.environ[PROFILE_ENV] = profile  # the kernels inherit it: results_root() lets only 'paper' write results/
    def cell_timeout(nb: str) -> int:  # --timeout, else the notebook's own timeout_s, else the profile's
        return int(timeout_s or ((prof.get("notebooks") or {}).get(nb) or {}).get("timeout_s") or timeout)

    try:
        for i, (nb, params, effective, minutes) in enumerate(jobs, 1):
            out_dir = results / nb
            out_dir.mkdir(parents=True, exist_ok=True)
            (out_dir / METRICS_FILE).unlink(missing_ok=True)
            executed = out_dir / f"{nb}.ipynb"
            all_params = {**params, "results_dir": str(results)}
            pm_logger.info(f"[{i}/{len(jobs)}] {nb}: parameters {params}")
            start, t0 = dt.datetime.now(dt.UTC), time.perf_counter()
            error = None
            try:
                pm.execute_notebook(
                    str(ipynb_path(nb)), str(executed), parameters=all_params, kernel_name=KERNEL,
                    cwd=str(REPO), execution_timeout=cell_timeout(nb), log_output=True, progress_bar=False,
                    report_mode=False, extra_arguments=KERNEL_ARGS,
                )
            except PapermillExecutionError as exc:
                error = f"cell {exc.exec_count}: {exc.ename}: {exc.evalue}"
            except Exception as exc:  # kernel died, timeout, ...
                error = f"{type(exc).__name__}: {exc}"
            wall = time.perf_counter() - t0
            files, modules = [], []
            metrics_path = out_dir / METRICS_FILE
            if metrics_path.exists():
                recorded = json.loads(metrics_path.read_text())
                files = recorded.get("files", [])
                modules = recorded.get("modules", [])
                files.append({"path": str(metrics_path.relative_to(results)), "sha256": sha256_of(metrics_path)})
            if executed.exists():
                files.append({"path": str(executed.relative_to(results)), "sha256": sha256_of(executed)})
            provenance.update_manifest(results, nb, {
                "status": "failed" if error else "ok",
                "error": error,
                "git_commit": commit,
                "git_dirty": dirty,
                "profile": profile,
                "parameters": effective | {"results_dir": str(results.relative_to(REPO)) if results.is_relative_to(REPO) else str(results)},
                "overridden": sorted(params),
                "seeds": {k: v for k, v in effective.items() if "seed" in k},
                "start": start.isoformat(timespec="seconds"),
                "end": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
                "wall_s": round(wall, 2),
                "versions": provenance.versions(),
                "machine": provenance.machine(),
                "code": code_record(nb, modules),
                "files": files,
            })
            if error:
                print(f"[{i}/{len(jobs)}] {nb}: FAILED after {wall:.1f} s: {error}\n  executed copy: {executed}; "
                      f"log: {_shown(log_file)}", file=sys.stderr)
                return 1
            if not metrics_path.exists():
                print(f"[{i}/{len(jobs)}] {nb}: FAILED: it recorded no {METRICS_FILE} (the notebook must call rec.save())",
                      file=sys.stderr)
                return 1
            write_report(results)
            print(f"[{i}/{len(jobs)}] {nb}: ok in {wall:.1f} s (expected {minutes_str(minutes)}) -> {_shown(out_dir)}/",
                  flush=True)
        print(f"{len(jobs)} notebook(s) in {(time.perf_counter() - t_run) / 60:.1f} min; results in {_shown(results)}"
              + (f", the paper beside the kit in {_shown(results / REPORT)}" if (results / REPORT).exists() else ""))
        return 0
    finally:
        pm_logger.removeHandler(handler)
        handler.close()
        pm_logger.setLevel(saved[0])
        pm_logger.propagate = saved[1]
        if previous is None:
            os.environ.pop(PROFILE_ENV, None)
        else:
            os.environ[PROFILE_ENV] = previous


def list_notebooks() -> None:
    for nb in notebook_names():
        print(nb)
        for p in parameters(nb).values():
            print(f"    {p.name}: {p.type} = {p.default!r}    # {p.help}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hsp_lib.kit.notebooks", description=__doc__.split("\n\n")[0])
    ap.add_argument("--list", action="store_true", help="print the notebooks in order with their parameters")
    sub = ap.add_subparsers(dest="cmd")
    r = sub.add_parser("run", help="execute notebooks headless with papermill")
    r.add_argument("names", nargs="*", help="notebooks to run (default: all, in order); '01' or full name")
    r.add_argument("--profile", required=True, help="smoke or paper (a YAML file in notebooks/profiles/)")
    r.add_argument("-p", nargs=2, action="append", default=[], metavar=("NAME", "VALUE"), help="override a parameter")
    r.add_argument("--results", type=Path, default=None, help="results folder (default: the profile's)")
    r.add_argument("--timeout", type=int, default=None, help="per-cell execution timeout in seconds")
    c = sub.add_parser("check-results", help="per notebook: do its committed results still match the current code?")
    c.add_argument("--results", type=Path, default=COMMITTED_RESULTS, help="results folder (default: the committed one)")
    s = sub.add_parser("sync", help="write notebooks/*.ipynb from the .py sources")
    s.add_argument("--check", action="store_true", help="only report notebooks out of sync (exit 1 if any)")
    s.add_argument("--from", dest="prefer", choices=("py", "ipynb"), default=None,
                   help="where both files were edited: keep this side (default: refuse, naming the notebook)")
    args = ap.parse_args(argv)
    try:
        if args.list:
            list_notebooks()
            return 0
        if args.cmd == "run":
            names = resolve(args.names) if args.names else notebook_names()
            return run(names, args.profile, [tuple(p) for p in args.p], args.results, args.timeout)
        if args.cmd == "check-results":
            rows = check_results(args.results)
            for nb, ok, why in rows:
                print(f"{'ok   ' if ok else 'STALE'} {nb}: {why}")
            if provenance.code_dirty(REPO):
                print("note: the working tree has uncommitted changes under " + ", ".join(provenance.CODE_PATHS))
            return 0 if all(ok for _, ok, _ in rows) else 1
        if args.cmd == "sync":
            stale = sync(check=args.check, prefer=args.prefer)
            print(("out of sync: " if args.check else "wrote: ") + (", ".join(stale) or "nothing"))
            return 1 if (args.check and stale) else 0
        ap.print_help()
        return 2
    except RunnerError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
