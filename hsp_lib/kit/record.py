"""What a notebook writes into its results folder, and the key numbers it records.

Every notebook makes one :class:`Recorder`. Figures go to ``<results>/figures/``, tables to
``<results>/tables/`` as CSV plus Markdown, other artefacts (logs, checkpoints) wherever the notebook
asks under ``<results>/``, and the key numbers to ``<results>/<notebook>/metrics.json``. The notebook
runner reads that JSON back to fill ``<results>/manifest.json`` (files with sha256) and the tests
assert on the numbers in it, not on the fact that the notebook ran.

Where ``<results>`` is (:func:`results_root`):

* ``results_dir`` empty (every notebook's default, so a plain papermill run or a run from JupyterLab):
  the git-ignored scratch folder ``results/scratch/`` (or ``$HSP_SCRATCH_DIR``), shared by the
  notebooks so that 03 finds 02's runs and 07 finds 06's calibration there too;
* a relative ``results_dir``: taken from the repository root, whatever the kernel's working
  directory (JupyterLab starts kernels in ``notebooks/``);
* the committed ``results/`` itself: only for the runner's ``paper`` profile, which writes
  ``results/manifest.json`` with it. Anything else is refused with the command to use instead.

The Recorder also moves the kernel to the repository root, so the notebooks' other relative paths
(``data/...``, ``model_dir``, detector weights) mean the same in JupyterLab as under the runner.

    rec = Recorder("01_environment_analysis", results_dir)
    rec.figure(fig, "fig01_environments")          # results/figures/fig01_environments.png
    rec.table(df, "table7_levels")                 # results/tables/table7_levels.{csv,md}
    rec.metric("n_start_states_16", 780)
    rec.save()                                     # results/01_environment_analysis/metrics.json
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

METRICS_FILE = "metrics.json"
REPO = Path(__file__).resolve().parents[2]
COMMITTED_RESULTS = REPO / "results"      # the paper profile's results, committed with their manifest
SCRATCH_ENV = "HSP_SCRATCH_DIR"           # overrides the scratch folder (the tests point it at a tmp folder)
PROFILE_ENV = "HSP_KIT_PROFILE"           # set by the runner for its kernels: the profile being run


if TYPE_CHECKING:
    _ConcretePath = Path
else:  # Python 3.11 cannot subclass Path itself, only the concrete class Path() makes (PosixPath, WindowsPath)
    _ConcretePath = type(Path())


class SavedPath(_ConcretePath):
    """The path of a file a Recorder wrote; shows nothing as a notebook cell's value (no
    ``PosixPath(...)`` line under every figure)."""

    def _ipython_display_(self):
        pass


class CommittedResultsError(RuntimeError):
    """A notebook was about to write into the committed results/ outside the paper profile."""


def scratch_root() -> Path:
    """Where notebooks write when no results folder is named: ``results/scratch/`` (git-ignored)."""
    env = os.environ.get(SCRATCH_ENV)
    return Path(env).expanduser().resolve() if env else REPO / "results" / "scratch"


def repo_path(path: str | Path) -> Path:
    """``path`` taken from the repository root when relative (not from the kernel's working directory)."""
    p = Path(path).expanduser()
    return p if p.is_absolute() else REPO / p


def results_root(results_dir: str | Path | None) -> Path:
    """The folder a notebook writes into: empty means scratch, relative means from the repo root.

    Raises :class:`CommittedResultsError` for the committed ``results/`` unless the runner is
    executing the ``paper`` profile (it keeps ``results/manifest.json`` in step with the files)."""
    if results_dir is None or not str(results_dir).strip():
        root = scratch_root()
    else:
        root = repo_path(results_dir).resolve()
    if root == COMMITTED_RESULTS.resolve() and os.environ.get(PROFILE_ENV) != "paper":
        raise CommittedResultsError(
            f"results_dir {str(results_dir)!r} is the committed results folder {COMMITTED_RESULTS}: only the paper "
            "profile writes there, together with results/manifest.json. Run "
            "`python -m hsp_lib.kit.notebooks run NN --profile paper`, or leave results_dir empty (scratch: "
            f"{scratch_root()}) or name another folder.")
    return root


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _jsonable(value: Any) -> Any:
    """Numpy scalars/arrays and tuples to plain JSON; NaN/inf refused (they hide bugs)."""
    if hasattr(value, "tolist"):
        value = value.tolist()
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"metric value {value!r} is not finite")
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise TypeError(f"metric value of type {type(value).__name__} is not JSON-serialisable")


class Recorder:
    """Collects the files and numbers one notebook run produces."""

    def __init__(self, notebook: str, results_dir: str | Path | None = ""):
        self.notebook = notebook
        self.root = results_root(results_dir)
        if Path.cwd().resolve() != REPO.resolve():
            os.chdir(REPO)  # see the module docstring: relative paths in notebooks are from the repo root
        self.dir = self.root / notebook
        self.figures = self.root / "figures"
        self.tables = self.root / "tables"
        for d in (self.dir, self.figures, self.tables):
            d.mkdir(parents=True, exist_ok=True)
        self.metrics: dict[str, Any] = {}
        self.files: list[Path] = []

    def path(self, relative: str) -> Path:
        """A path under ``results/`` for an artefact; registered as written by this notebook."""
        p = self.root / relative
        p.parent.mkdir(parents=True, exist_ok=True)
        if p not in self.files:
            self.files.append(p)
        return SavedPath(p)

    def metric(self, key: str, value: Any) -> Any:
        self.metrics[key] = _jsonable(value)
        return value

    def figure(self, fig, name: str, dpi: int = 110) -> Path:
        p = self.path(f"figures/{name}.png")
        # Fixed metadata so the same run gives the same bytes.
        fig.savefig(p, dpi=dpi, bbox_inches="tight", metadata={"Software": None})
        return p

    def table(self, df, name: str, index: bool = False, floatfmt: str = ".4g") -> Path:
        csv = self.path(f"tables/{name}.csv")
        md = self.path(f"tables/{name}.md")
        df.to_csv(csv, index=index)
        md.write_text(markdown_table(df, index=index, floatfmt=floatfmt) + "\n")
        return csv

    def save(self) -> Path:
        p = self.dir / METRICS_FILE
        payload = {
            "notebook": self.notebook,
            "metrics": self.metrics,
            "files": [
                {"path": str(f.relative_to(self.root)), "sha256": sha256_of(f)}
                for f in self.files
                if f.exists()
            ],
            # the library modules this kernel imported: the runner hashes their code into the manifest
            "modules": sorted(m for m in sys.modules if m == "hsp_lib" or m.startswith("hsp_lib.")),
        }
        p.write_text(json.dumps(payload, indent=2, sort_keys=True) + "\n")
        print(f"{self.notebook}: {len(self.metrics)} metrics and {len(payload['files'])} files recorded in {p}")
        return SavedPath(p)


def markdown_table(df, index: bool = False, floatfmt: str = ".4g") -> str:
    """A GitHub Markdown table without the optional ``tabulate`` dependency."""
    frame = df.reset_index() if index else df

    def fmt(v):
        if isinstance(v, float):
            if not math.isfinite(v):
                return "not measured" if math.isnan(v) else str(v)
            if v.is_integer() and abs(v) < 1e15:
                return str(int(v))  # a count stored as float (a column that once held a NaN) stays a count
            text = format(v, floatfmt)
            return f"{v:.1f}" if "e" in text and 1e-3 < abs(v) < 1e12 else text
        if isinstance(v, (tuple, list)):  # e.g. a cell's per-seed values
            return ", ".join(fmt(float(x)) if isinstance(x, (int, float)) and not isinstance(x, bool) else fmt(x) for x in v)
        return str(v)

    cols = [str(c) for c in frame.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for row in frame.itertuples(index=False):
        lines.append("| " + " | ".join(fmt(v) for v in row) + " |")
    return "\n".join(lines)
