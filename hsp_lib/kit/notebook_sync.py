"""The pairing of a notebook's jupytext percent-format ``.py`` (the source, readable diffs) with its
output-free ``.ipynb`` (what papermill executes): the repository's canonical form and :func:`sync`."""
from __future__ import annotations

import os
from pathlib import Path

KERNEL = "python3"


class SyncError(Exception):
    """A pair that cannot be brought in step without losing an edit (or an unreadable ``.ipynb``)."""


def _canonical(nb):
    """The output-free, id-free form the repository keeps (``nb`` is changed in place)."""
    nb.metadata["kernelspec"] = {"display_name": "Python 3", "language": "python", "name": KERNEL}
    nb.metadata["language_info"] = {"name": "python"}
    nb.metadata.pop("jupytext", None)
    for cell in nb.cells:
        if cell.cell_type == "code":
            cell.outputs = []
            cell.execution_count = None
        cell.pop("id", None)
    nb.nbformat, nb.nbformat_minor = 4, 4
    return nb


def to_notebook(py: Path):
    import jupytext

    return _canonical(jupytext.read(py, fmt="py:percent"))


def notebook_text(py: Path) -> str:
    import nbformat

    return nbformat.writes(to_notebook(py), version=4) + "\n"


def _cells(nb) -> list[tuple]:
    """What counts as the notebook's work: each cell's type, source and tags (not outputs or ids)."""
    return [(c.cell_type, c.source.strip(), tuple(c.metadata.get("tags", ()))) for c in nb.cells]


def _write_py(nb, py: Path) -> None:
    """The percent-format source from a notebook, with only the cells' tags kept (as the sources are)."""
    import copy

    import jupytext

    nb = copy.deepcopy(nb)
    nb.metadata = {"jupytext": {"notebook_metadata_filter": "-all", "cell_metadata_filter": "tags,-all"}}
    jupytext.write(nb, py, fmt="py:percent")


def sync(notebook_dir: Path, names: list[str], check: bool = False, prefer: str | None = None) -> list[str]:
    """Keep each ``<notebook_dir>/NN_name.py`` of ``names`` and its output-free ``.ipynb`` in step; returns the
    names that were (or, with ``check``, are) out of step.

    Never deletes work. When the cells (source and tags) agree, the ``.ipynb`` is rewritten in the
    repository's form (outputs and cell ids dropped). When they differ:

    * an ``.ipynb`` in the repository's form was written by ``sync`` or git, so holds no edits: it is
      rewritten from the ``.py``;
    * an ``.ipynb`` saved by Jupyter (outside the pairing) newer than its ``.py``: the ``.py`` is
      regenerated from it (as ``jupytext --sync`` takes the newer file), then the ``.ipynb``;
    * an ``.ipynb`` saved by Jupyter but older than a ``.py`` edited since: both hold edits, and
      :class:`SyncError` names the notebook; ``prefer="py"`` or ``"ipynb"`` picks a side.

    The ``.ipynb`` gets its ``.py``'s modification time, so jupytext's pairing in JupyterLab (which
    refuses an ``.ipynb`` newer than its text file when they differ) opens it.
    """
    import nbformat

    if prefer not in (None, "py", "ipynb"):
        raise SyncError(f"sync: --from must be 'py' or 'ipynb', got {prefer!r}")
    stale, conflicts = [], []
    for name in names:
        py, target = notebook_dir / f"{name}.py", notebook_dir / f"{name}.ipynb"
        text = notebook_text(py)
        if target.exists() and target.read_text() == text:
            continue
        stale.append(name)
        if check:
            continue
        if target.exists():
            current = target.read_text()
            try:
                nb = nbformat.reads(current, as_version=4)
            except Exception as exc:  # not a notebook at all: the .py is the only source left
                raise SyncError(f"{target}: not a readable notebook ({exc}); move it away and run sync again") from exc
            if _cells(nb) != _cells(to_notebook(py)):
                import copy

                saved_by_jupyter = nbformat.writes(_canonical(copy.deepcopy(nb)), version=4) + "\n" != current
                ipynb_newer = target.stat().st_mtime > py.stat().st_mtime
                side = prefer or ("py" if not saved_by_jupyter else "ipynb" if ipynb_newer else None)
                if side is None:
                    conflicts.append(name)
                    continue
                if side == "ipynb":
                    _write_py(nb, py)
                    print(f"{name}: {py.name} regenerated from {target.name} (the newer file, saved by Jupyter)")
                    text = notebook_text(py)
        target.write_text(text)
        st = py.stat()
        os.utime(target, ns=(st.st_atime_ns, st.st_mtime_ns))
    if conflicts:
        raise SyncError(
            "both files were edited (the .ipynb saved by Jupyter without the pairing, the .py changed after it): "
            + ", ".join(f"notebooks/{n}.ipynb has cells notebooks/{n}.py lacks" for n in conflicts)
            + ". Nothing was overwritten for them; merge by hand, or run `python -m hsp_lib.kit.notebooks sync "
            "--from py` (keeps the .py) or `--from ipynb` (keeps the .ipynb)")
    return stale
