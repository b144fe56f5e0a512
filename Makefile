# wmbench: every target installs into .venv first if needed.
VENV    ?= .venv
PYTHON  ?= python3
WM       = $(VENV)/bin/wmbench
STAMP    = $(VENV)/.installed-stamp
SEEDS   ?= 10

.PHONY: install test lint demo bench clean-store

$(STAMP): pyproject.toml
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	# torch first, pinned: an unpinned torch (or a dependency's) pulls a multi-GB CUDA build.
	$(VENV)/bin/pip install -q torch==2.13.0
	$(VENV)/bin/pip install -q -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

lint: install
	$(VENV)/bin/ruff check .

test: install
	$(VENV)/bin/ruff check .
	$(VENV)/bin/python -m pytest

demo: install
	$(WM) simulate --conditions nominal,compound --seeds $(SEEDS)
	$(WM) replay --observers dr,ekf --conditions nominal,compound --seeds $(SEEDS)
	$(WM) closedloop --observers dr,ekf --conditions nominal,compound --seeds $(SEEDS)

bench: install
	$(VENV)/bin/python benchmarks/bench_closedloop.py

clean-store:
	rm -rf artifacts/*/
