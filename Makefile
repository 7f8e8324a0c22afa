# Two commands set everything up on a fresh machine: `make demo` and `make test`.
# They install covplan (distribution covplan-slam) with every extra; a lean install without the
# optional heavy dependencies (OMPL, pyserial, Ray) is `make VENV=.venv-lean EXTRAS=test test`.
PYTHON ?= python3.11
VENV ?= .venv
EXTRAS ?= test,all
DEMO_OUT ?= runs/demo
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench clean

$(VENV): $(STAMP)

$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "need $(PYTHON) on PATH (set PYTHON=...)"; exit 1; }
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	@# a venv made before the distribution was renamed holds a second copy of the entry points
	@if $(BIN)/python -m pip show covplan 2>/dev/null | grep -qx "Editable project location: $(CURDIR)"; then \
	  $(BIN)/python -m pip uninstall --quiet -y covplan; fi
	$(BIN)/python -m pip install --quiet -e ".[$(EXTRAS)]"
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/covplan run missions/demo.yaml --out $(DEMO_OUT)

test: $(STAMP)
	$(BIN)/pytest -q

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/python benchmarks/run_all.py

clean:
	rm -rf runs .pytest_cache
