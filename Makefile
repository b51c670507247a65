# hsp-kit: two commands on a fresh clone (see README): `make reproduce` and `make test`.
# Python 3.11 named differently: `PYTHON=python3 make test` (any Python >= 3.11).
PYTHON   ?= python3.11
VENV     ?= .venv
PY       := $(VENV)/bin/python
LAB_PORT ?= 8888
LAB_ROOT ?= $(CURDIR)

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

# Works as root (--allow-root only then) and headless (no browser is started without a display:
# open the URL with its token that JupyterLab prints). Each .py/.ipynb pair opens as one notebook
# (notebooks/jupytext.toml); outputs of a run from Lab go to results/scratch/ (see README).
lab: install  ## JupyterLab on the repository, notebooks/ open (prints the URL with its token)
	@root=; if [ "$$(id -u)" = 0 ]; then root=--allow-root; fi; \
	browser=; if [ -z "$$DISPLAY$$WAYLAND_DISPLAY" ]; then browser=--no-browser; fi; \
	echo "make lab: JupyterLab on port $(LAB_PORT) (or the next free one); open the http://127.0.0.1:...?token=... URL it prints below."; \
	echo "make lab: on a remote machine, first ssh -L $(LAB_PORT):127.0.0.1:$(LAB_PORT) <this machine>, then open that URL locally."; \
	exec $(VENV)/bin/jupyter lab --ServerApp.root_dir="$(LAB_ROOT)" --LabApp.default_url=/lab/tree/notebooks \
		--ServerApp.ip=127.0.0.1 --ServerApp.port=$(LAB_PORT) $$root $$browser

sync: install  ## bring notebooks/*.py and their .ipynb in step (never deletes work: refuses, naming the notebook)
	$(PY) -m hsp_lib.kit.notebooks sync

bench: install  ## the benchmarks under bench/ (train_throughput needs bench/requirements.txt)
	$(PY) bench/eval_speed.py
	$(PY) bench/perception.py
	$(PY) bench/live_reliability.py
	$(PY) -m pip install -q -r bench/requirements.txt
	$(PY) bench/train_throughput.py
