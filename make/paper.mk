# The study pipeline, run by `make paper` (and `make models|eval|rank|report`).
# `wmbench study run` computes a study's units design by design, in one process, with
# --jobs workers; every unit is a cache hit when its artifact exists, so a warm rerun
# is quick. `wmbench report` only reads. Invoked by the top-level Makefile as:
#   $(MAKE) -f make/paper.mk WM=... STUDY=... [DESIGN=paper,robust] [SEEDS=N] [JOBS=N]

WM     ?= .venv/bin/wmbench
STUDY  ?= configs/paper.toml
OUT    ?= report
JOBS   ?= 2
DESIGN ?=
SEL     = $(if $(DESIGN),--design $(DESIGN)) $(if $(SEEDS),--seeds $(SEEDS))
RUN     = $(WM) --jobs $(JOBS) study run $(STUDY) $(SEL)

.PHONY: paper models eval rank report

paper:
	$(RUN)
	$(WM) --jobs $(JOBS) report --study $(STUDY) $(SEL) --out $(OUT)

models:
	$(RUN) --stage models

eval:
	$(RUN) --stage models,sim,main,rollout,modes,extra

rank:
	$(RUN)

report:
	$(WM) --jobs $(JOBS) report --study $(STUDY) $(SEL) --out $(OUT)
