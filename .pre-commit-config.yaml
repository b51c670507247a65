# pre-commit hooks: the same checks as `make lint` (ruff on the tree, mypy on hsp_lib/), run from the
# project's virtual environment (`make install` first; then `.venv/bin/pre-commit install`).
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: .venv/bin/python -m ruff check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: mypy
        name: mypy (hsp_lib/, configured in pyproject.toml)
        entry: .venv/bin/python -m mypy
        language: system
        pass_filenames: false
        files: ^(hsp_lib/.*\.py|pyproject\.toml)$
