# racepaper build entry point.  `make help` lists the public targets.
# On a fresh clone with only python3, any target below builds .venv from environment.txt first.

SHELL := bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := help
.DELETE_ON_ERROR:
.SUFFIXES:
MAKEFLAGS += --no-builtin-rules

PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PROFILE ?= full
BUILD := build
PYTEST_ARGS ?=

# Written last by the venv recipe: its presence means .venv is complete.
STAMP := $(VENV)/.installed
# The setuptools pin from environment.txt, installed before the editable install needs it.
SETUPTOOLS_PIN := $(shell grep -E '^setuptools==' environment.txt 2>/dev/null)

# Stage 1, `make data`: offline LMPC laps per track, written by notebooks/00_offline_lmpc.ipynb.
TRACKS := l_shape m_shape goggle ellipse m_shape_icra2022
N_LMPC_LAPS_full := 15
N_LMPC_LAPS_smoke := 4
# The LMPC data's profile; the smoke campaigns of `make test` race on the full data.
DATA_PROFILE ?= $(PROFILE)
N_LMPC_LAPS := $(N_LMPC_LAPS_$(DATA_PROFILE))
SEED ?= 0
DATA_FILES := $(TRACKS:%=data/%/laps.csv)

# Stage 2, `make campaigns`: the Monte Carlo campaigns of Tables II, III and the ablations, one
# papermill run of notebooks/04_campaign.ipynb each (per-case rows; cached per case, resumable).
# Tables II and III run on both configurations: the paper's track (m_shape as it was when the
# paper was written, racepaper.track.PAPER_TRACK) and l_shape; the ablations on the paper's.
PAPER_TRACK := m_shape_icra2022
TABLE_TRACKS := m_shape_icra2022 l_shape
ABLATIONS := ablation_mpc_cbf_only ablation_single_region ablation_no_switch_penalty \
             ablation_paper_range ablation_paper_barrier ablation_plan_linearization \
             ablation_centre_bound ablation_no_follow_margin ablation_width_corridor \
             ablation_no_separation_heading ablation_frenet_ds ablation_paper
# <track>/<campaign>: one per-case CSV each
CAMPAIGN_RUNS := $(foreach t,$(TABLE_TRACKS),$(t)/table2 $(t)/table3) $(ABLATIONS:%=$(PAPER_TRACK)/%)
PER_CELL_table2_full := 100
PER_CELL_table2_smoke := 2
PER_CELL_table3_full := 100
PER_CELL_table3_smoke := 2
PER_CELL_ablation_full := 25
PER_CELL_ablation_smoke := 1
SEED_table2 := 2022
SEED_table3 := 2023
SEED_ablation := 2023
# campaign name -> its size/seed class (table2, table3, ablation)
kind = $(if $(filter ablation_%,$(1)),ablation,$(1))
CAMPAIGN_DIR := $(BUILD)/$(PROFILE)/campaigns
CACHE_DIR := $(BUILD)/$(PROFILE)/cache
CAMPAIGN_FILES := $(CAMPAIGN_RUNS:%=$(CAMPAIGN_DIR)/%.csv)
# Optional Dask scheduler for the campaigns (also read from RACEPAPER_DASK_SCHEDULER).
SCHEDULER ?=
# Stage 3, `make tables`: full tables into tables/, the smoke profile's into build/smoke/tables.
TABLE_DIR_full := tables
TABLE_DIR_smoke := $(BUILD)/smoke/tables
TABLE_DIR := $(TABLE_DIR_$(PROFILE))
TABLE_STAMP := $(TABLE_DIR)/table3.csv

# Notebooks executed by `make figures`; each writes its figures into figures/.
FIGURE_NOTEBOOKS := notebooks/01_tracks_and_tracking.ipynb notebooks/02_lmpc.ipynb \
                    notebooks/03_overtaking.ipynb notebooks/06_campaign_figures.ipynb
EXECUTED_NOTEBOOKS := $(patsubst notebooks/%.ipynb,$(BUILD)/notebooks/%.ipynb,$(FIGURE_NOTEBOOKS))
PACKAGE_SOURCES := $(shell find src -name '*.py' 2>/dev/null)
# Holds the PROFILE of the last `make figures`; rewritten only when PROFILE changes.
PROFILE_FILE := $(BUILD)/.profile
DATA_PROFILE_FILE := $(BUILD)/.data_profile

.PHONY: help venv test bench data campaigns tables smoke-tables figures strip clean distclean FORCE

help: ## show this help (default goal)
	@echo "Usage: make <target> [PROFILE=$(PROFILE)] [PYTEST_ARGS=...]"
	@echo
	@printf '  %-10s %s\n' target description ------ -----------
	@grep -hE '^[a-zA-Z_-]+:.*## ' $(MAKEFILE_LIST) \
		| awk 'BEGIN {FS = ":.*## "} {printf "  %-10s %s\n", $$1, $$2}'

venv: $(STAMP) ## create/refresh .venv (from environment.txt, editable install, Jupyter kernel)

$(STAMP): environment.txt pyproject.toml
	@if [ ! -x $(PY) ]; then echo "creating $(VENV) with $(PYTHON)"; $(PYTHON) -m venv $(VENV); fi
	$(PY) -m pip install --upgrade pip $(SETUPTOOLS_PIN)
	$(PY) -m pip install -r environment.txt
	$(PY) -m pip install --no-deps --no-build-isolation -e .
	$(PY) -m ipykernel install --sys-prefix --name racepaper --display-name "racepaper (.venv)"
	touch $@

# The overtaking tests race on the stored l_shape laps, the LMPC tests check every track's
# stored laps against its limit, and the suite checks the smoke tables (every cell, rates in
# [0, 1], zero collisions, same seed -> same bytes): all are made first.
test: $(STAMP) $(DATA_FILES) smoke-tables ## run the test suite (extra pytest flags: PYTEST_ARGS=...)
	$(VENV)/bin/pytest -q $(PYTEST_ARGS)

bench: $(STAMP) data/l_shape/laps.csv ## print benchmark medians (+ the safety set) into build/bench.json
	@mkdir -p $(BUILD)
	$(PY) -m racepaper.bench --profile $(PROFILE) --out $(BUILD)/bench.json

data: $(DATA_FILES) ## offline LMPC laps + minimum-lap-time limit per track into data/

# One papermill run per track; each writes only data/<track>/ (and its executed copy): -j2 safe.
data/%/laps.csv: notebooks/00_offline_lmpc.ipynb $(STAMP) $(PACKAGE_SOURCES) $(DATA_PROFILE_FILE)
	@if [ -z "$(N_LMPC_LAPS)" ]; then echo "unknown PROFILE=$(DATA_PROFILE) (use full or smoke)"; exit 2; fi
	@mkdir -p $(BUILD)/notebooks data/$*
	$(VENV)/bin/papermill -k racepaper --cwd notebooks --execution-timeout 1800 \
		-p track_name $* -p n_lmpc_laps $(N_LMPC_LAPS) -p seed $(SEED) -p profile $(DATA_PROFILE) \
		$< $(BUILD)/notebooks/00_offline_lmpc_$*.ipynb

campaigns: $(CAMPAIGN_FILES) ## race the Monte Carlo campaigns (PROFILE=full: 100 per cell; SCHEDULER=dask address)

# One recipe per <track>/<campaign>, each writing only its own CSV, cache folder and executed
# copy: -j2 safe.  $* is "<track>/<campaign>".
run_track = $(patsubst %/,%,$(dir $(1)))
run_name = $(notdir $(1))
$(CAMPAIGN_DIR)/%.csv: notebooks/04_campaign.ipynb $(STAMP) $(PACKAGE_SOURCES) $(DATA_FILES)
	@if [ -z "$(PER_CELL_$(call kind,$(call run_name,$*))_$(PROFILE))" ]; then echo "unknown PROFILE=$(PROFILE) (use full or smoke)"; exit 2; fi
	@mkdir -p $(BUILD)/$(PROFILE)/notebooks $(CAMPAIGN_DIR)/$(call run_track,$*)
	$(VENV)/bin/papermill -k racepaper --cwd notebooks --execution-timeout 7200 \
		-p campaign $(call run_name,$*) -p track_name $(call run_track,$*) \
		-p per_cell $(PER_CELL_$(call kind,$(call run_name,$*))_$(PROFILE)) \
		-p seed $(SEED_$(call kind,$(call run_name,$*))) -p profile $(PROFILE) \
		-p out_dir ../$(CAMPAIGN_DIR)/$(call run_track,$*) \
		-p cache_dir ../$(CACHE_DIR)/$(call run_track,$*) -p scheduler "$(SCHEDULER)" \
		$< $(BUILD)/$(PROFILE)/notebooks/04_campaign_$(subst /,_,$*).ipynb

tables: $(TABLE_STAMP) ## write Tables I-III, solve times, ablation (csv, md, tex) from the campaigns

$(TABLE_STAMP): notebooks/05_tables.ipynb $(CAMPAIGN_FILES)
	@mkdir -p $(BUILD)/$(PROFILE)/notebooks $(TABLE_DIR)
	$(VENV)/bin/papermill -k racepaper --cwd notebooks --execution-timeout 1800 \
		-p campaign_dir ../$(CAMPAIGN_DIR) -p table_dir ../$(TABLE_DIR) -p profile $(PROFILE) \
		$< $(BUILD)/$(PROFILE)/notebooks/05_tables.ipynb

smoke-tables: ## the smoke profile's campaigns and tables (what CI checks), into build/smoke/
	$(MAKE) --no-print-directory tables PROFILE=smoke DATA_PROFILE=$(DATA_PROFILE)

figures: $(EXECUTED_NOTEBOOKS) $(TABLE_STAMP) ## regenerate every figure with papermill (PROFILE=full|smoke): data -> campaigns -> tables -> figures

# One recipe per notebook, each writing only its own executed copy (and its own figures): -j2 safe.
# A failed run is kept as build/notebooks/X.failed.ipynb for inspection, never as the target.
$(BUILD)/notebooks/%.ipynb: notebooks/%.ipynb $(STAMP) $(PACKAGE_SOURCES) $(PROFILE_FILE) $(DATA_FILES)
	@mkdir -p $(BUILD)/notebooks figures
	$(VENV)/bin/papermill -k racepaper --cwd notebooks --execution-timeout 1800 \
		-p profile $(PROFILE) $< $@ \
		|| { status=$$?; [ -f $@ ] && mv -f $@ $(basename $@).failed.ipynb; exit $$status; }

# The campaign figures read the profile's campaigns.
$(BUILD)/notebooks/06_campaign_figures.ipynb: notebooks/06_campaign_figures.ipynb $(STAMP) $(CAMPAIGN_FILES) $(PROFILE_FILE)
	@mkdir -p $(BUILD)/notebooks figures
	$(VENV)/bin/papermill -k racepaper --cwd notebooks --execution-timeout 1800 \
		-p profile $(PROFILE) -p campaign_dir ../$(CAMPAIGN_DIR) $< $@ \
		|| { status=$$?; [ -f $@ ] && mv -f $@ $(basename $@).failed.ipynb; exit $$status; }

$(PROFILE_FILE): FORCE
	@mkdir -p $(@D)
	@if [ "$$(cat $@ 2>/dev/null)" != "$(PROFILE)" ]; then echo "$(PROFILE)" > $@; fi

$(DATA_PROFILE_FILE): FORCE
	@mkdir -p $(@D)
	@if [ "$$(cat $@ 2>/dev/null)" != "$(DATA_PROFILE)" ]; then echo "$(DATA_PROFILE)" > $@; fi

FORCE:

strip: ## strip outputs from committed notebooks
	@nbs="$(wildcard notebooks/*.ipynb)"; \
	if [ -z "$$nbs" ]; then echo "no notebooks in notebooks/"; else $(PYTHON) tools/strip_notebooks.py $$nbs; fi

clean: ## remove build outputs, keep .venv
	rm -rf $(BUILD) .pytest_cache src/*.egg-info
	find figures -mindepth 1 ! -name .gitkeep -delete 2>/dev/null || true
	find . -path ./$(VENV) -prune -o -type d \( -name __pycache__ -o -name .ipynb_checkpoints \) -prune -print0 \
		| xargs -0 -r rm -rf

distclean: clean ## also remove .venv
	rm -rf $(VENV)
