"""What a notebook writes into ``results/``, and the key numbers it records.

Every notebook makes one :class:`Recorder`. Figures go to ``results/figures/``, tables to
``results/tables/`` as CSV plus Markdown, other artefacts (logs, checkpoints) wherever the notebook
asks under ``results/``, and the key numbers to ``results/<notebook>/metrics.json``. The notebook
runner reads that JSON back to fill ``results/manifest.json`` (files with sha256) and the tests
assert on the numbers in it, not on the fact that the notebook ran.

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
from pathlib import Path
from typing import Any

METRICS_FILE = "metrics.json"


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

    def __init__(self, notebook: str, results_dir: str | Path = "results"):
        self.notebook = notebook
        self.root = Path(results_dir)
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
        return p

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
        }
        p.write_text(json.dumps(payload, indent=2, sort_keys=True) + "\n")
        return p


def markdown_table(df, index: bool = False, floatfmt: str = ".4g") -> str:
    """A GitHub Markdown table without the optional ``tabulate`` dependency."""
    frame = df.reset_index() if index else df

    def fmt(v):
        if isinstance(v, float):
            return format(v, floatfmt)
        return str(v)

    cols = [str(c) for c in frame.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for row in frame.itertuples(index=False):
        lines.append("| " + " | ".join(fmt(v) for v in row) + " |")
    return "\n".join(lines)


def load_metrics(results_dir: str | Path, notebook: str) -> dict[str, Any]:
    p = Path(results_dir) / notebook / METRICS_FILE
    if not p.exists():
        raise FileNotFoundError(f"{p}: notebook {notebook!r} recorded no metrics (did it call rec.save()?)")
    return json.loads(p.read_text())
