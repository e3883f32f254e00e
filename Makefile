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
BUILD := build
# The same bytes on every x86-64 machine: OpenBLAS (inside numpy and scipy) picks its kernels
# for the CPU at run time, and its AVX-512 (SkylakeX) kernels round numpy's matrix products
# differently from its AVX2 (Haswell) ones: `make data` gave other LMPC laps (lap times off in
# the second decimal) on an AVX-512 machine than on an AVX2 one, and every table after them.
# Pinned to Haswell, which every x86-64 CPU with AVX2 runs; set it yourself to override.
ifeq ($(shell uname -m),x86_64)
export OPENBLAS_CORETYPE ?= Haswell
endif
# Public variables (`make help` lists them with their defaults; a bad value stops make before
# anything is written).
PROFILE ?= full
DATA_PROFILE ?= $(PROFILE)
SEED ?= 0
SCHEDULER ?=
PYTEST_ARGS ?=
JOBS ?= 2
# Tracks, profiles and campaigns come from the registry (src/racepaper/registry.py, standard
# library only, so it is read before .venv exists): one make word per assignment.
REGISTRY_VARS := $(shell $(PYTHON) src/racepaper/registry.py make)
ifeq ($(REGISTRY_VARS),)
$(error could not read src/racepaper/registry.py with $(PYTHON) (>= 3.11 needed))
endif
$(foreach v,$(REGISTRY_VARS),$(eval $(v)))
ifeq ($(filter $(PROFILE),$(PROFILES)),)
$(error PROFILE=$(PROFILE) is not a profile: use one of $(PROFILES))
endif
ifeq ($(filter $(DATA_PROFILE),$(PROFILES)),)
$(error DATA_PROFILE=$(DATA_PROFILE) is not a profile: use one of $(PROFILES))
endif
ifneq ($(words $(PROFILE) $(DATA_PROFILE)),2)
$(error PROFILE and DATA_PROFILE take one word each)
endif
ifeq ($(shell [[ '$(SEED)' =~ ^[0-9]+$$ ]] && echo ok),)
$(error SEED=$(SEED) is not a non-negative integer)
endif
ifeq ($(shell [[ '$(JOBS)' =~ ^[1-9][0-9]*$$ ]] && echo ok),)
$(error JOBS=$(JOBS) is not a positive integer)
endif
# When this make started (the closing summary marks the stages run since).
RUN_START := $(shell date +%s)
# The pipeline's goals run JOBS stages at a time (-j), unless make was given its own -j: on
# this project's 2-core machine a figure or data notebook (one process) then runs beside the
# campaign whose workers race, instead of leaving a core idle while it runs (measured in
# README, "Wall time").  The campaign runs still go one at a time, each on every core (the
# chain below).  Not for test or bench: the suite's own calls of make, and the bench's
# timings, must not share the machine or a job server.
PIPELINE_GOALS := data campaigns tables smoke-tables figures
ifeq ($(MAKELEVEL),0)
ifneq ($(MAKECMDGOALS),)
ifeq ($(filter-out $(PIPELINE_GOALS),$(MAKECMDGOALS)),)
MAKEFLAGS += -j$(JOBS)
endif
endif
endif

# Written last by the venv recipe: its presence means .venv is complete.
STAMP := $(VENV)/.installed
# The project's Jupyter kernel (its app-level warnings silenced: see the recipe).
KERNEL := $(VENV)/share/jupyter/kernels/racepaper/kernel.json
# The setuptools pin from environment.txt, installed before the editable install needs it.
SETUPTOOLS_PIN := $(shell grep -E '^setuptools==' environment.txt 2>/dev/null)
# A make word list as a YAML list, for papermill's -y: "a b" -> [a, b]
comma := ,
empty :=
space := $(empty) $(empty)
yaml_list = [$(subst $(space),$(comma)$(space),$(strip $(1)))]
# papermill quiet (no cell counter, no INFO lines): the stages' own bars and a line per stage
# say what runs; a failing cell still prints its traceback.
PAPERMILL := $(VENV)/bin/papermill -k racepaper --cwd notebooks --no-progress-bar --log-level WARNING

# Each profile has its own folders.  The full profile on the full data writes data/, tables/
# and figures/; any other combination writes under build/<profile>[/data-smoke]/ only, so a
# smoke run never touches the full profile's files.  Machine-specific timings (solve times,
# Table I's measured rate) always go to build/: the committed tables hold only what the seeds
# decide, so a run that changes no result leaves `git status` clean.
DATA_DIR_full := data
DATA_DIR_smoke := $(BUILD)/data-smoke
DATA_DIR := $(DATA_DIR_$(DATA_PROFILE))
OUT := $(BUILD)/$(PROFILE)$(if $(filter smoke,$(DATA_PROFILE)),/data-smoke)
ifeq ($(PROFILE)$(DATA_PROFILE),fullfull)
TABLE_DIR := tables
FIG_DIR := figures
else
TABLE_DIR := $(OUT)/tables
FIG_DIR := $(OUT)/figures
endif
TIMING_DIR := $(OUT)/timings
NB_DIR := $(OUT)/notebooks
DATA_NB_DIR := $(BUILD)/data-$(DATA_PROFILE)-notebooks

# Stage 1, `make data`: offline LMPC laps per track (the registry's TRACKS, N_LMPC_LAPS_<profile>),
# written by notebooks/00_offline_lmpc.ipynb.
N_LMPC_LAPS := $(N_LMPC_LAPS_$(DATA_PROFILE))
DATA_FILES := $(TRACKS:%=$(DATA_DIR)/%/laps.csv)
# The suite races on the full data whatever DATA_PROFILE says.
FULL_DATA_FILES := $(TRACKS:%=$(DATA_DIR_full)/%/laps.csv)
# The sources each stage's results depend on (racepaper.sources: the import closure of the
# racing code, of the offline data), so an edit of a figure or a table reruns neither races
# nor data; every source for the figure notebooks.
PACKAGE_SOURCES := $(shell find src -name '*.py' 2>/dev/null)
RACING_SOURCES := $(shell $(PYTHON) src/racepaper/sources.py racing 2>/dev/null || find src -name '*.py')
DATA_SOURCES := $(shell $(PYTHON) src/racepaper/sources.py data 2>/dev/null || find src -name '*.py')

# Stage 2, `make campaigns`: the Monte Carlo campaigns of Tables II, III and the ablations, one
# papermill run of notebooks/04_campaign.ipynb per <track>/<campaign> of the registry's
# CAMPAIGN_RUNS, PER_CELL_<campaign>_<profile> cases per cell, seed SEED_<campaign> (per-case
# rows; cached per case, resumable).  Tables II and III run on the registry's TABLE_TRACKS (the
# paper's track, m_shape as it was when the paper was written, and l_shape); the ablations on
# the paper's.
CAMPAIGN_DIR := $(OUT)/campaigns
CACHE_DIR := $(OUT)/cache
CAMPAIGN_FILES := $(CAMPAIGN_RUNS:%=$(CAMPAIGN_DIR)/%.csv)
# Stage 3, `make tables`: the deterministic tables into $(TABLE_DIR), the timings into
# $(TIMING_DIR).
TABLE_STAMP := $(TABLE_DIR)/table3.csv

# Notebooks executed by `make figures`; each writes its figures into $(FIG_DIR).
FIGURE_NOTEBOOKS := notebooks/01_tracks_and_tracking.ipynb notebooks/02_lmpc.ipynb \
                    notebooks/03_overtaking.ipynb notebooks/06_campaign_figures.ipynb
EXECUTED_NOTEBOOKS := $(patsubst notebooks/%.ipynb,$(NB_DIR)/%.ipynb,$(FIGURE_NOTEBOOKS))
SUMMARY := $(OUT)/summary.txt

.PHONY: help venv dask-venv test bench data campaigns tables smoke-tables figures lab strip clean distclean

help: ## show this help (default goal)
	@echo "Usage: make <target> [VARIABLE=value ...]"
	@echo
	@printf '  %-14s %s\n' target description ------ -----------
	@grep -hE '^[a-zA-Z_-]+:.*## ' $(MAKEFILE_LIST) \
		| awk 'BEGIN {FS = ":.*## "} {printf "  %-14s %s\n", $$1, $$2}'
	@echo
	@printf '  %-14s %-10s %s\n' variable default meaning -------- ------- -------
	@printf '  %-14s %-10s %s\n' PROFILE full "full: the paper's experiment (100 cases per cell); smoke: a few (CI)" \
		DATA_PROFILE '$$(PROFILE)' "LMPC data: full (15 LMPC laps, data/) or smoke (4, build/data-smoke/)" \
		SEED 0 "seed of the offline LMPC laps (the campaigns keep 2022 / 2023)" \
		SCHEDULER '(none)' "Dask scheduler address for the campaigns (installs the dask extra)" \
		PYTEST_ARGS '(none)' "extra pytest flags for make test, e.g. \"-m 'not slow'\"" \
		JOBS 2 "stages of data, campaigns, tables, figures run at once (make -jN overrides)" \
		PYTHON python3 "the interpreter that creates .venv" \
		LAB_ARGS '(none)' "extra jupyter lab flags for make lab, e.g. --no-browser --port=8890"
	@echo
	@echo "  outputs of PROFILE=$(PROFILE) DATA_PROFILE=$(DATA_PROFILE): data $(DATA_DIR)/, tables $(TABLE_DIR)/, figures $(FIG_DIR)/, the rest $(OUT)/"

venv: $(STAMP) $(KERNEL) ## create/refresh .venv (from environment.txt, editable install, Jupyter kernel)

$(STAMP): environment.txt pyproject.toml
	@if [ ! -x $(PY) ]; then echo "creating $(VENV) with $(PYTHON)"; $(PYTHON) -m venv $(VENV); fi
	$(PY) -m pip install --upgrade pip $(SETUPTOOLS_PIN)
	$(PY) -m pip install -r environment.txt
	$(PY) -m pip install --no-deps --no-build-isolation -e .
	touch $@

# The kernel papermill runs: the venv's python, its app-level log at ERROR (it otherwise warns
# once per notebook that the local kernel talks over TCP without encryption).
$(KERNEL): $(STAMP)
	$(PY) -m ipykernel install --sys-prefix --name racepaper --display-name "racepaper (.venv)"
	$(PY) -c "import json, sys; p = sys.argv[1]; k = json.load(open(p)); \
		a = '--IPKernelApp.log_level=ERROR'; k['argv'] += [] if a in k['argv'] else [a]; \
		json.dump(k, open(p, 'w'), indent=1)" $@

# The Dask extra (campaigns on a cluster, its dashboard): installed only when asked for.
DASK_STAMP := $(VENV)/.dask-installed
$(DASK_STAMP): $(STAMP) environment-dask.txt
	$(PY) -m pip install -r environment-dask.txt
	touch $@
dask-venv: $(DASK_STAMP) ## install the optional Dask extra (dask, distributed, bokeh) into .venv
CAMPAIGN_DEPS := $(STAMP) $(if $(SCHEDULER)$(RACEPAPER_DASK_SCHEDULER),$(DASK_STAMP))

# The overtaking tests race on the stored l_shape laps, the LMPC tests check every track's
# stored laps against its limit, and the suite checks the smoke tables (every cell, rates in
# [0, 1], zero collisions, same seed -> same bytes): all are made first.
test: $(STAMP) $(FULL_DATA_FILES) smoke-tables | $(KERNEL) ## run the test suite (extra pytest flags: PYTEST_ARGS=...)
	$(VENV)/bin/pytest -q $(PYTEST_ARGS)

bench: $(STAMP) $(DATA_DIR_full)/l_shape/laps.csv ## print benchmark medians (+ the safety set) into build/<profile>/bench.json; full: the README's bench block too
	@mkdir -p $(BUILD)/$(PROFILE)
	$(PY) -m racepaper.bench --profile $(PROFILE) --out $(BUILD)/$(PROFILE)/bench.json
	$(if $(filter full,$(PROFILE)),$(PY) -m racepaper.readme_results README.md --bench $(BUILD)/full/bench.json)

data: $(DATA_FILES) ## offline LMPC laps + minimum-lap-time limit per track into data/ (DATA_PROFILE=smoke: build/data-smoke/)

# One papermill run per track; each writes only $(DATA_DIR)/<track>/ (and its executed copy):
# -j2 safe.
$(DATA_DIR)/%/laps.csv: notebooks/00_offline_lmpc.ipynb $(STAMP) $(DATA_SOURCES) | $(KERNEL)
	@mkdir -p $(DATA_NB_DIR) $(@D)
	@echo "data      $*: $(N_LMPC_LAPS) LMPC laps -> $(@D)/"
	@$(PAPERMILL) --execution-timeout 1800 \
		-p track_name $* -p n_lmpc_laps $(N_LMPC_LAPS) -p seed $(SEED) -p profile $(DATA_PROFILE) \
		-p data_dir ../$(DATA_DIR) $< $(DATA_NB_DIR)/00_offline_lmpc_$*.ipynb

campaigns: $(CAMPAIGN_FILES) ## race the Monte Carlo campaigns (PROFILE=full: 100 per cell; SCHEDULER=dask address)

# One recipe per <track>/<campaign>, each writing only its own CSV, cache folder and executed
# copy: -j2 safe.  $* is "<track>/<campaign>".
run_track = $(patsubst %/,%,$(dir $(1)))
run_name = $(notdir $(1))
# The notebook's parameters of every campaign run on track $(1): where it reads and writes.
campaign_io = -p track_name $(1) -p profile $(PROFILE) -p data_dir ../$(DATA_DIR) \
	-p out_dir ../$(CAMPAIGN_DIR)/$(1) -p cache_dir ../$(CACHE_DIR)/$(1) -p scheduler "$(SCHEDULER)"
$(CAMPAIGN_DIR)/%.csv: notebooks/04_campaign.ipynb $(CAMPAIGN_DEPS) $(RACING_SOURCES) $(DATA_FILES) | $(KERNEL)
	@mkdir -p $(NB_DIR) $(CAMPAIGN_DIR)/$(call run_track,$*)
	@echo "campaign  $*: $(PER_CELL_$(call run_name,$*)_$(PROFILE)) per cell -> $@"
	@$(PAPERMILL) --execution-timeout 7200 \
		-p campaign $(call run_name,$*) -p per_cell $(PER_CELL_$(call run_name,$*)_$(PROFILE)) \
		-p seed $(SEED_$(call run_name,$*)) $(call campaign_io,$(call run_track,$*)) \
		$< $(NB_DIR)/04_campaign_$(subst /,_,$*).ipynb

# The registry's groups (CAMPAIGN_GROUPS, <track>/<group>; GROUP_<group> its campaigns): one
# papermill run races the group's campaigns in one pool of workers, each written to its own
# CSV, step table and run record (a grouped target: one recipe makes them all).  Its cache folder
# is $(CACHE_DIR)/<track>/<group>, its executed copy 04_campaign_<track>_<group>.ipynb (the
# members' copies of runs of their own, from before they were grouped, are removed: the closing
# summary lists every executed copy).
define CAMPAIGN_GROUP_RULE
$(patsubst %,$(CAMPAIGN_DIR)/$(call run_track,$(1))/%.csv,$(GROUP_$(call run_name,$(1)))) &: notebooks/04_campaign.ipynb $(CAMPAIGN_DEPS) $(RACING_SOURCES) $(DATA_FILES) | $(KERNEL)
	@mkdir -p $(NB_DIR) $(CAMPAIGN_DIR)/$(call run_track,$(1))
	@rm -f $(patsubst %,$(NB_DIR)/04_campaign_$(call run_track,$(1))_%.ipynb,$(GROUP_$(call run_name,$(1))))
	@echo "campaigns $(1): $(words $(GROUP_$(call run_name,$(1)))) campaigns in one run -> $(CAMPAIGN_DIR)/$(call run_track,$(1))/"
	@$(PAPERMILL) --execution-timeout 7200 \
		-p campaign $(call run_name,$(1)) -y "campaigns: $(call yaml_list,$(GROUP_$(call run_name,$(1))))" \
		$(call campaign_io,$(call run_track,$(1))) $$< $(NB_DIR)/04_campaign_$(subst /,_,$(1)).ipynb
endef
$(foreach g,$(CAMPAIGN_GROUPS),$(eval $(call CAMPAIGN_GROUP_RULE,$(g))))

# A campaign with a reference (CAMPAIGN_REFERENCES, <track>/<campaign>,<track>/<reference>:
# the ablations and Table III) runs after it: a case its reference's race shows it would
# race the same, bit for bit, takes that row (from the reference's cache) instead of racing.
$(foreach r,$(CAMPAIGN_REFERENCES),$(eval $(CAMPAIGN_DIR)/$(word 1,$(subst $(comma), ,$(r))).csv: \
	$(CAMPAIGN_DIR)/$(word 2,$(subst $(comma), ,$(r))).csv))

# One campaign run at a time, whatever -j says: each already races on every core, and shows
# its progress on one terminal line.  The runs (a campaign of its own, or a group) are chained
# in the registry's order by order-only prerequisites, so under -j2 what runs beside a campaign
# is a one-process stage (a figure notebook, the tables).  Only for the goals that need every
# campaign: `make <one campaign's csv>` still runs that campaign alone.
run_group = $(firstword $(foreach g,$(CAMPAIGN_GROUPS),$(if $(filter $(call run_name,$(1)),$(GROUP_$(call run_name,$(g)))),$(if $(filter $(call run_track,$(1)),$(call run_track,$(g))),$(g)))))
uniq = $(if $(1),$(firstword $(1)) $(call uniq,$(filter-out $(firstword $(1)),$(1))))
CAMPAIGN_UNITS := $(call uniq,$(foreach r,$(CAMPAIGN_RUNS),$(or $(call run_group,$(r)),$(r))))
unit_files = $(if $(filter $(1),$(CAMPAIGN_GROUPS)),$(patsubst %,$(CAMPAIGN_DIR)/$(call run_track,$(1))/%.csv,$(GROUP_$(call run_name,$(1)))),$(CAMPAIGN_DIR)/$(1).csv)
# chain = each unit of the list $(1) after the one before it
chain = $(if $(word 2,$(1)),$(eval $(call unit_files,$(word 2,$(1))): | $(firstword \
	$(call unit_files,$(firstword $(1)))))$(call chain,$(wordlist 2,$(words $(1)),$(1))))
ifneq ($(filter $(filter-out data,$(PIPELINE_GOALS)),$(MAKECMDGOALS)),)
$(call chain,$(CAMPAIGN_UNITS))
endif

tables: $(TABLE_STAMP) ## write Tables I-III, solve times, ablation (csv, md, tex) from the campaigns

$(TABLE_STAMP): notebooks/05_tables.ipynb $(STAMP) $(PACKAGE_SOURCES) $(CAMPAIGN_FILES) | $(KERNEL)
	@mkdir -p $(NB_DIR) $(TABLE_DIR) $(TIMING_DIR)
	@echo "tables    -> $(TABLE_DIR)/, timings -> $(TIMING_DIR)/"
	@$(PAPERMILL) --execution-timeout 1800 \
		-p campaign_dir ../$(CAMPAIGN_DIR) -p table_dir ../$(TABLE_DIR) \
		-p timing_dir ../$(TIMING_DIR) -p profile $(PROFILE) -y "tracks: $(call yaml_list,$(TABLE_TRACKS))" \
		$< $(NB_DIR)/05_tables.ipynb
ifeq ($(TABLE_DIR),tables)
	@$(PY) -m racepaper.readme_results README.md $(TABLE_DIR) --laps $(DATA_DIR)
endif

# The venv and the full data first: under make -j the recursive make must find them built, not
# build them a second time beside this make's own jobs.
smoke-tables: $(STAMP) $(FULL_DATA_FILES) | $(KERNEL) ## the smoke profile's campaigns and tables on the full data (what CI checks), into build/smoke/
	$(MAKE) --no-print-directory tables PROFILE=smoke DATA_PROFILE=full

figures: $(SUMMARY) ## regenerate every figure with papermill (PROFILE=full|smoke): data -> campaigns -> tables -> figures

# The closing summary: every stage with its wall time (those run by this make marked), the
# campaigns' cases raced and read from the cache, where everything was written.
$(SUMMARY): $(TABLE_STAMP) $(EXECUTED_NOTEBOOKS) src/racepaper/run_summary.py
	@$(PY) -m racepaper.run_summary --since $(RUN_START) --out $@ \
		--notebooks $(DATA_NB_DIR) $(NB_DIR) --campaigns $(CAMPAIGN_DIR) \
		--written $(DATA_DIR) $(TABLE_DIR) $(TIMING_DIR) $(FIG_DIR)

# The figure notebooks that read the LMPC data get its folder; 02 draws every track's laps.
nb_data = $(if $(filter 02_% 03_%,$(1)),-p data_dir ../$(DATA_DIR)) $(if $(filter 02_%,$(1)),-y "tracks: $(call yaml_list,$(TRACKS))")

# One recipe per notebook, each writing only its own executed copy (and its own figures): -j2 safe.
# A failed run is kept as <notebooks>/X.failed.ipynb for inspection, never as the target.
$(NB_DIR)/%.ipynb: notebooks/%.ipynb $(STAMP) $(PACKAGE_SOURCES) | $(KERNEL)
	@mkdir -p $(NB_DIR) $(FIG_DIR)
	@echo "figures   $*.ipynb -> $(FIG_DIR)/"
	@$(PAPERMILL) --execution-timeout 1800 \
		-p profile $(PROFILE) $(call nb_data,$*) -p fig_dir ../$(FIG_DIR) $< $@ \
		|| { status=$$?; [ -f $@ ] && mv -f $@ $(basename $@).failed.ipynb; exit $$status; }

# The figure notebooks that read the LMPC data wait for it (01 draws the tracks and races its
# own tracking lap: under -j it runs beside the data notebooks).
$(filter $(NB_DIR)/02_% $(NB_DIR)/03_%,$(EXECUTED_NOTEBOOKS)): $(DATA_FILES)

# The campaign figures read the profile's campaigns (and no LMPC data).
$(NB_DIR)/06_campaign_figures.ipynb: notebooks/06_campaign_figures.ipynb $(STAMP) $(PACKAGE_SOURCES) $(CAMPAIGN_FILES) | $(KERNEL)
	@mkdir -p $(NB_DIR) $(FIG_DIR)
	@echo "figures   06_campaign_figures.ipynb -> $(FIG_DIR)/"
	@$(PAPERMILL) --execution-timeout 1800 \
		-p profile $(PROFILE) -p campaign_dir ../$(CAMPAIGN_DIR) -p fig_dir ../$(FIG_DIR) \
		-y "tracks: $(call yaml_list,$(TABLE_TRACKS))" $< $@ \
		|| { status=$$?; [ -f $@ ] && mv -f $@ $(basename $@).failed.ipynb; exit $$status; }

LAB_ARGS ?=
lab: $(STAMP) $(KERNEL) ## open JupyterLab on the project's kernel (headless: make lab LAB_ARGS=--no-browser)
	$(VENV)/bin/jupyter lab --notebook-dir=. $(LAB_ARGS)

strip: $(STAMP) ## strip outputs and execution counts from the committed notebooks (nbconvert --clear-output)
	@nbs="$(wildcard notebooks/*.ipynb)"; \
	if [ -z "$$nbs" ]; then echo "no notebooks in notebooks/"; \
	else $(VENV)/bin/jupyter nbconvert --clear-output --inplace --log-level=WARN $$nbs; fi

clean: ## remove build outputs, keep .venv
	rm -rf $(BUILD) .pytest_cache src/*.egg-info
	find figures -mindepth 1 ! -name .gitkeep -delete 2>/dev/null || true
	find . -path ./$(VENV) -prune -o -type d \( -name __pycache__ -o -name .ipynb_checkpoints \) -prune -print0 \
		| xargs -0 -r rm -rf

distclean: clean ## also remove .venv
	rm -rf $(VENV)
