# flexarm: derive -> generated -> runtime.  `make run` sets up and runs the main job; `make test` tests.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
N      ?= 2
BASIS  ?= clamped-free
QUICK  ?= 0
OUT    ?= out

.PHONY: all setup run derive test bench clean

all: run

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	@echo "installing flexarm and its dependencies into $(VENV) (log: $(VENV)/install.log)"
	@$(PY) -m pip install --upgrade pip > $(VENV)/install.log 2>&1 || { cat $(VENV)/install.log; exit 1; }
	@$(PY) -m pip install -e ".[test]" >> $(VENV)/install.log 2>&1 || { cat $(VENV)/install.log; exit 1; }
	@$(PY) -m pip install -e ".[fe]" >> $(VENV)/install.log 2>&1 || echo "exudyn did not install: the Exudyn checks will be skipped"
	@touch $@

setup: $(VENV)/.installed

## main job: case 3B on the shipped default arm, figure and metrics under $(OUT)/
run: setup
	$(VENV)/bin/flexarm simulate 3B --out $(OUT)

## regenerate generated/n$(N) (BASIS=loaded: generated/n$(N)-loaded) from the SymPy derivation
derive: setup
	$(VENV)/bin/flexarm derive --n $(N) --basis $(BASIS)

test: setup
	$(PY) -m pytest -q

bench: setup
	$(PY) bench/run.py $(if $(filter 1,$(QUICK)),--quick,)

clean:
	rm -rf $(OUT) build *.egg-info .pytest_cache
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
