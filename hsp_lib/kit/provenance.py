"""What a notebook's results depend on, as the runner records it in ``manifest.json`` and checks it later:
the commit and whether the code was dirty, library versions, the machine, a hash of the code of the
notebook and of every library module it imported, and what a matching entry promises (the same bits on
the CPU it ran on, the same semantics everywhere)."""
from __future__ import annotations

import hashlib
import json
import os
import platform
import subprocess
from pathlib import Path
from typing import Any


def git(repo: Path, *args: str) -> str:
    """``git args`` in ``repo``, its stripped output ("" where git fails or is missing)."""
    try:
        return subprocess.run(["git", *args], cwd=repo, capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return ""


def versions() -> dict[str, str]:
    from .machine import package_versions

    return {"python": platform.python_version(), **package_versions(
        ("torch", "numpy", "minigrid", "gymnasium", "papermill", "opencv-python-headless", "pandas", "pyserial"))}


def machine() -> dict[str, Any]:
    """The machine a notebook ran on (:func:`hsp_lib.kit.machine.machine_record`)."""
    from .machine import machine_record

    return machine_record()


def update_manifest(results: Path, nb: str, record: dict) -> None:
    """Merge one notebook's record into ``manifest.json`` (locked: two runners may share a folder)."""
    import fcntl

    path = results / "manifest.json"
    with open(results / ".manifest.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        data = json.loads(path.read_text()) if path.exists() else {}
        data.setdefault("notebooks", {})[nb] = record
        data["updated"] = record["end"]
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
        os.replace(tmp, path)


CODE_PATHS = ("hsp_lib", "notebooks")
"""Where a notebook's code lives: a run from a working tree with uncommitted changes here is marked dirty."""


def code_dirty(repo: Path) -> bool:
    """Changes (tracked or new files) under :data:`CODE_PATHS` not in HEAD. Results written by an earlier
    notebook of the same run do not count: they are outputs, not code."""
    return bool(git(repo, "status", "--porcelain", "--untracked-files=normal", "--", *CODE_PATHS))


COMPILED_SOURCES: dict[str, str] = {"hsp_lib.rl.rmsprop_kernel": "hsp_lib/rl/kernels"}
"""Modules that compile and run sources of another language, and the folder of this repository holding them:
those files are part of the module's code (:func:`code_record`)."""


def code_record(notebook_py: Path, modules: list[str]) -> dict[str, Any]:
    """What decides a notebook's results besides its parameters and the machine: the code of its ``.py``
    and of every ``hsp_lib`` module its kernel had imported, each as a hash of its syntax tree without
    docstrings and comments (:func:`hsp_lib.kit.machine.source_hash`); for a module of
    :data:`COMPILED_SOURCES`, a hash of that and of every file of its folder (name and bytes). The training
    semantics key is a constant in ``hsp_lib.rl.rundir``, so a notebook that trains or reads runs sees a
    change of it as a change of that module's code."""
    from .machine import REPO, module_hashes, source_hash

    hashes = module_hashes(modules)
    for name, folder in COMPILED_SOURCES.items():
        if name in hashes:
            digest = hashlib.sha256(hashes[name].encode())
            for f in sorted((REPO / folder).glob("*")):
                if f.is_file():
                    digest.update(f.name.encode() + b"\0" + f.read_bytes())
            hashes[name] = digest.hexdigest()[:16]
    return {"notebook": source_hash(notebook_py), "modules": hashes}


def same_code(repo: Path, notebook_py: Path, e: dict) -> list[str]:
    """What changed in the code of a manifest entry of the notebook ``notebook_py`` since it ran (empty: nothing)."""
    code = e.get("code")
    if not isinstance(code, dict):  # an entry of a runner that recorded only the commit
        commit = str(e.get("git_commit", ""))
        changed = [p for p in (*CODE_PATHS, "environment.txt")
                   if git(repo, "rev-parse", f"{commit}:{p}") != git(repo, "rev-parse", f"HEAD:{p}")]
        return [f"commit {commit[:7]}: {', '.join(changed)} changed since (an entry without module hashes)"] if changed else []
    today = code_record(notebook_py, list(code.get("modules", {})))
    out = []
    if code.get("notebook") != today["notebook"]:
        out.append(f"notebooks/{notebook_py.name} changed")
    mods = [m for m, h in code.get("modules", {}).items() if today["modules"].get(m) != h]
    if mods:
        out.append(f"code of {', '.join(mods[:4])}{' ...' if len(mods) > 4 else ''} changed")
    return out


BIT_KEYS = ("cpu", "isa", "packages")
"""The fields of :func:`hsp_lib.kit.machine.machine_record` that decide a notebook's bits besides its code
(the same tuple as ``hsp_lib.rl.rundir.BIT_KEYS``, which a test holds them to)."""


def bits_promise(e: dict) -> str:
    """What a matching entry promises here: the same bits on its CPU, the same semantics everywhere. (A change
    of the training arithmetic is a change of ``hsp_lib.rl.rundir``'s code, so an entry made under another
    arithmetic is stale, never ok.)"""
    from .machine import machine_record

    then, now = e.get("machine") or {}, machine_record()
    where = f"{then.get('cpu', 'an unrecorded CPU')} ({then.get('isa', 'ISA not recorded')})"
    if all(then.get(k) == now.get(k) for k in BIT_KEYS):
        return f"same bits expected here (same CPU, ISA and numeric packages: {where})"
    return f"bits reproduce on {where}; here the same code and semantics, so the same results up to rounding"
