"""What a result was computed on and by: the machine (CPU model, the ISA torch dispatches to, threads,
numeric packages) and the code commit. Recorded in every run's ``summary.json`` and every notebook's
manifest entry, because bits reproduce only on the same CPU with the same kernels."""
from __future__ import annotations

import ast
import contextlib
import hashlib
import os
import platform
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
NUMERIC_PACKAGES = ("torch", "numpy", "gymnasium", "minigrid")
"""The packages whose kernels decide a training run's bits (with the CPU)."""


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``), else what :mod:`platform` knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def package_versions(names: tuple[str, ...] = NUMERIC_PACKAGES) -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in names:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    return out


def machine_record() -> dict[str, Any]:
    """CPU model, cores, platform, the ISA torch's CPU kernels use, torch's thread count and the numeric
    packages' versions: what the bits of a result depend on besides the code."""
    rec: dict[str, Any] = {"cpu": cpu_model(), "cores": os.cpu_count(), "platform": platform.platform()}
    try:
        import torch

        rec["isa"] = torch.backends.cpu.get_cpu_capability()
        rec["threads"] = torch.get_num_threads()
    except ImportError:
        rec["isa"], rec["threads"] = "unknown", None
    rec["packages"] = package_versions()
    return rec


def git(*args: str) -> str:
    """``git <args>`` in the repository ("" when git or the repository is not there)."""
    try:
        return subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return ""


def code_commit(paths: tuple[str, ...] = ("hsp_lib",)) -> dict[str, Any]:
    """``{"commit": HEAD or "unknown", "dirty": uncommitted changes under paths (None without git)}``."""
    commit = git("rev-parse", "HEAD")
    if not commit:
        return {"commit": "unknown", "dirty": None}
    return {"commit": commit, "dirty": bool(git("status", "--porcelain", "--untracked-files=normal", "--", *paths))}


def keep_freed_memory() -> None:
    """Ask glibc to keep freed blocks instead of returning them to the OS (process-wide: call it at an
    entry point that owns its process, such as a sweep's worker, never from library code a notebook
    imports). Every training update allocates temporaries of a few MB, which otherwise come back as
    fresh pages to fault in each time (measured: the backward pass about 2x faster). No effect off glibc."""
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        libc.mallopt(-3, 1 << 30)  # M_MMAP_THRESHOLD: blocks below 1 GiB come from the heap
        libc.mallopt(-1, 1 << 30)  # M_TRIM_THRESHOLD: keep up to 1 GiB of freed heap
    except (OSError, AttributeError):
        pass


def flush_denormal_enabled() -> bool:
    """Whether torch flushes denormal floats to zero in this thread (torch has no getter: tested)."""
    import torch

    return bool(torch.tensor([1e-39], dtype=torch.float32).mul(1.0).item() == 0.0)


@contextlib.contextmanager
def torch_settings(threads: int | None = 1, flush_denormal: bool | None = True) -> Iterator[None]:
    """Set torch's intra-op thread count and denormal flushing for the block, then restore both (a Lab
    kernel's settings survive a training run started from it)."""
    import torch

    old_threads, old_flush = torch.get_num_threads(), flush_denormal_enabled()
    try:
        if threads is not None:
            torch.set_num_threads(threads)
        if flush_denormal is not None:
            torch.set_flush_denormal(flush_denormal)
        yield
    finally:
        torch.set_num_threads(old_threads)
        torch.set_flush_denormal(old_flush)


def _strip_docstrings(tree: ast.AST) -> ast.AST:
    """Drop every statement that is a bare string (docstrings of modules, classes, functions, attributes)."""
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list):
            kept = [s for s in body if not (isinstance(s, ast.Expr) and isinstance(s.value, ast.Constant)
                                            and isinstance(s.value.value, str))]
            node.body = kept or [ast.Pass()]  # type: ignore[attr-defined]
    return tree


def source_hash(path: str | Path) -> str:
    """sha256 (16 hex digits) of a Python file's syntax tree without docstrings and comments: the same for
    two files that differ only in those (or in layout), different when any code differs. A notebook's
    ``.py`` twin hashes its code cells (its markdown cells are comments). "missing" for no file, and the
    bytes' hash for a file that does not parse."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        return "missing"
    try:
        tree = _strip_docstrings(ast.parse(text))
        data = ast.dump(tree, annotate_fields=False, include_attributes=False).encode()
    except SyntaxError:
        data = text.encode()
    return hashlib.sha256(data).hexdigest()[:16]


def module_hashes(modules: list[str]) -> dict[str, str]:
    """``module -> source_hash`` for the given ``hsp_lib`` modules (as files of this repository)."""
    out = {}
    for name in sorted(set(modules)):
        rel = Path(*name.split("."))
        path = REPO / (str(rel) + ".py")
        if not path.exists():
            path = REPO / rel / "__init__.py"
        out[name] = source_hash(path)
    return out
