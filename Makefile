# hsp-kit: two commands on a fresh clone (see README): `make reproduce` and `make test`.
PYTHON ?= python3.11
VENV   ?= .venv
PY     := $(VENV)/bin/python

.PHONY: install reproduce smoke test lint lab sync bench

$(VENV)/.installed: environment.txt pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r environment.txt
	$(PY) -m pip install -q --no-deps -e .
	touch $@

install: $(VENV)/.installed  ## local virtual environment from environment.txt

reproduce: install  ## the whole reproduction: paper profile, simulated robot, results/ rewritten
	$(PY) -m hsp_lib.kit.notebooks run --profile paper

smoke: install  ## the quick look: every notebook with small parameters, into results/smoke/
	$(PY) -m hsp_lib.kit.notebooks run --profile smoke

test: install  ## the test suite (runs every notebook in the smoke profile)
	$(PY) -m pytest

lint: install  ## ruff on the whole tree (configured in pyproject.toml)
	$(PY) -m ruff check .

lab: install  ## open the notebooks in JupyterLab
	$(VENV)/bin/jupyter lab notebooks/

sync: install  ## regenerate notebooks/*.ipynb from the .py sources
	$(PY) -m hsp_lib.kit.notebooks sync

bench: install  ## the benchmarks under bench/ (train_throughput needs bench/requirements.txt)
	$(PY) bench/eval_speed.py
	$(PY) bench/perception.py
	$(PY) bench/live_reliability.py
	$(PY) bench/sweep_scaling.py
	$(PY) -m pip install -q -r bench/requirements.txt
	$(PY) bench/train_throughput.py
