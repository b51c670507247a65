"""JSON files the kit writes and reads back (calibrations, floor calibrations): one way to save them,
and one way to read them that turns a missing or broken file into one clear error naming the file."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any


def write_json(path: str | Path, data: Any) -> Path:
    """Write ``data`` to ``path`` as indented JSON (its folder made if needed); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=1) + "\n")
    return path


def read_json(path: str | Path, missing: str) -> Any:
    """The JSON value in ``path``. A missing file raises FileNotFoundError ``"<path>: <missing>"``;
    a file that is not JSON raises ValueError ``"<path>: not valid JSON (<why>)"``."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: {missing}") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON ({e.msg})") from None
