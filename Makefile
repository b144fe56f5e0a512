# wmbench: every target installs into .venv first if needed.
VENV    ?= .venv
PYTHON  ?= python3
WM       = $(VENV)/bin/wmbench
STAMP    = $(VENV)/.installed-stamp
DEMO_SEEDS ?= 10

.PHONY: install test lint demo bench clean-store paper models eval rank report generalization platforms

STUDY   ?= configs/paper.toml
# SEEDS from the environment overrides the paper design's seeds (SEEDS=50 make paper);
# DESIGN=paper runs one design only; JOBS worker processes (2 on a 2-core machine).
JOBS    ?= 2
PAPER    = $(MAKE) --no-print-directory -f make/paper.mk WM=$(WM) STUDY=$(STUDY) JOBS=$(JOBS) \
           $(if $(DESIGN),DESIGN=$(DESIGN)) \
           $(if $(filter environment command,$(origin SEEDS)),SEEDS=$(SEEDS))

$(STAMP): pyproject.toml
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	# torch first, pinned: an unpinned torch (or a dependency's) pulls a multi-GB CUDA build.
	$(VENV)/bin/pip install -q torch==2.13.0
	$(VENV)/bin/pip install -q -e '.[dev,dask,gym]'
	touch $(STAMP)

install: $(STAMP)

lint: install
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy

# TEST_JOBS pytest-xdist workers (2 on a 2-core machine), whole test files per worker so a
# file's fixtures are built once.
TEST_JOBS ?= 2
test: install
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy
	$(VENV)/bin/python -m pytest -n $(TEST_JOBS) --dist loadfile

demo: install
	$(WM) simulate --conditions nominal,compound --seeds $(DEMO_SEEDS)
	$(WM) replay --observers dr,ekf --conditions nominal,compound --seeds $(DEMO_SEEDS)
	$(WM) closedloop --observers dr,ekf --conditions nominal,compound --seeds $(DEMO_SEEDS)

bench: install
	$(VENV)/bin/python benchmarks/bench_closedloop.py

# Every artifact of ./artifacts (and damaged ones, orphan and temp files), under the store's
# lock; `wmbench artifacts rm --all --dry-run` says what would go.
clean-store: install
	$(WM) --store artifacts artifacts rm --all

# The whole study (configs/paper.toml), both designs: train -> evaluate -> rank -> report.
paper models eval rank report: install
	$(PAPER) $@

# The paper's selection question on five scenarios (paper-bc: under the behaviour-cloned policy) (configs/generalization.toml).
generalization: install
	$(WM) --jobs $(JOBS) study run configs/generalization.toml
	$(WM) --jobs $(JOBS) report --study configs/generalization.toml --out report/generalization

# The paper's selection question on three robots: the unicycle, the car, the planar
# quadrotor (configs/platforms.toml; docs/platforms.md).
platforms: install
	$(WM) --jobs $(JOBS) study run configs/platforms.toml
	$(WM) --jobs $(JOBS) report --study configs/platforms.toml --out report/platforms
