"""The package layout: imports between subpackages point only downwards, and no module import cycle.

Layers (a module may import its own subpackage and the layers below it, never above or beside):
``kit`` (0) < ``rl``, ``vision`` (1, independent of each other) < ``robot`` (2).
"""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "hsp_lib"
MAY_IMPORT = {
    "kit": set(),
    "rl": {"kit"},
    "vision": {"kit"},
    "robot": {"kit", "rl", "vision"},
}


def _modules() -> dict[str, Path]:
    out = {}
    for p in sorted(PKG.rglob("*.py")):
        rel = p.relative_to(PKG.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The hsp_lib modules that module ``name`` imports (anywhere in the file, function bodies too)."""
    is_pkg = path.name == "__init__.py"
    package = name if is_pkg else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            targets = [mod] + [f"{mod}.{a.name}" for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in known:
                t = t.rpartition(".")[0]
            if t and t != name and t.startswith("hsp_lib."):
                found.add(t)
    return found


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    return {n: _imports(n, p, set(mods)) for n, p in mods.items()}


def _layer(mod: str) -> str | None:
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 else None


def test_every_module_sits_in_a_known_subpackage():
    loose = [m for m in _modules() if m != "hsp_lib" and _layer(m) not in MAY_IMPORT]
    assert not loose, f"modules outside the layered subpackages {sorted(MAY_IMPORT)}: {loose}"


def _upward(graph: dict[str, set[str]]) -> list[str]:
    bad = []
    for mod, deps in graph.items():
        here = _layer(mod)
        for d in deps:
            there = _layer(d)
            if here and there and there != here and there not in MAY_IMPORT[here]:
                bad.append(f"{mod} -> {d}")
    return sorted(bad)


def test_imports_point_downwards():
    bad = _upward(_graph())
    assert not bad, "upward or sideways imports between subpackages:\n" + "\n".join(bad)


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(n: str) -> None:
        state[n] = 1
        stack.append(n)
        for d in sorted(graph.get(n, ())):
            if state.get(d) == 1:
                cycles.append(stack[stack.index(d):] + [d])
            elif d not in state:
                visit(d)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)
    return cycles


def test_no_import_cycles():
    cycles = _cycles(_graph())
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


@pytest.mark.slow
def test_the_real_hardware_path_does_not_import_the_simulator():
    """The live loop, the calibration and the session read the rig's constants from vision.rig, not
    from the renderer (scene) or the simulated robot (simrobot); those load only for a simulated run."""
    code = ("import sys, hsp_lib.robot.live, hsp_lib.robot.calibration, hsp_lib.robot.session, hsp_lib.robot.camera; "
            "print(sorted(m for m in sys.modules if m in ('hsp_lib.vision.scene', 'hsp_lib.robot.simrobot')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=PKG.parent).stdout.strip()
    assert out == "[]", out


def test_the_checker_sees_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == [["a", "b", "c", "a"]]


def test_the_checker_sees_an_upward_import(tmp_path):
    """The checker itself: an rl module importing robot is reported (a check that cannot fail is no check)."""
    p = tmp_path / "x.py"
    p.write_text("def f():\n    from ..robot import live\n")
    deps = _imports("hsp_lib.rl.x", p, {"hsp_lib.robot", "hsp_lib.robot.live", "hsp_lib.rl.x"})
    assert "hsp_lib.robot.live" in deps
    assert _upward({"hsp_lib.rl.x": deps}) == ["hsp_lib.rl.x -> hsp_lib.robot", "hsp_lib.rl.x -> hsp_lib.robot.live"]


def test_one_colour_blind_safe_palette():
    """The kit's colours are the Okabe-Ito palette; no red-green colour map or pair is the only cue anywhere."""
    from hsp_lib.kit import style

    okabe_ito = {"#E69F00", "#56B4E9", "#009E73", "#F0E442", "#0072B2", "#D55E00", "#CC79A7", "#999999", "#000000"}
    assert set(style.ALGORITHM_COLORS.values()) | set(style.OUTCOME_COLORS.values()) <= okabe_ito
    root = Path(__file__).resolve().parents[1]
    for path in [*(root / "notebooks").glob("*.py"), *(root / "hsp_lib").rglob("*.py")]:
        text = path.read_text()
        for bad in ("RdYlGn", "RdGn", '"tab:green"', '"tab:red"'):
            assert bad not in text, f"{path.relative_to(root)}: {bad}"
