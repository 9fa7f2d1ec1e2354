# sb3_vlog developer commands. `make test` and `make main` set up .venv first (idempotent).
PYTHON ?= python3
# the PyTorch build: e.g. `make setup TORCH_INDEX=https://download.pytorch.org/whl/cpu` for the CPU-only
# wheels (a plain `pip install torch` on Linux pulls the CUDA build); TORCH_SPEC pins the version
TORCH_SPEC ?= torch==2.13.0
TORCH_INDEX ?=
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: setup test lint type docs pytest main benchmarks clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q "$(TORCH_SPEC)" $(if $(TORCH_INDEX),--index-url $(TORCH_INDEX))
	$(PY) -m pip install -q -e ".[dev]"
	touch $(STAMP)

setup: $(STAMP)

# lint: ruff on the code, ruff format on the docs' code blocks at their 88 columns, the import layers
lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/ruff format --check --line-length 88 README.md $$(find docs -name '*.md' -not -path 'docs/_build/*')
	$(VENV)/bin/lint-imports --no-cache

type: setup
	$(VENV)/bin/mypy

docs: setup
	$(VENV)/bin/sphinx-build -n -W --keep-going -q -b html docs docs/_build/html

pytest: setup
	$(PY) -m pytest -n 2 -q --durations=15

# the README's test command: lint, types, the docs build (warnings are errors) and the tests
test: lint type docs pytest

# the README's main job: VLOG against its comparisons on the oracle-hint bandit, 8 seeds (prints a table, writes a PNG)
main: setup
	$(PY) benchmarks/hint_bandit.py --seeds 0-7 --out runs/hint_bandit

benchmarks: setup
	$(PY) benchmarks/memory.py
	$(PY) benchmarks/throughput.py

clean:
	rm -rf docs/_build runs plots .pytest_cache .mypy_cache .ruff_cache
