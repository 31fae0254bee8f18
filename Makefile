# deltalib: build the book, run the tests.
#   make book   build the HTML book into _build/html (notebooks executed)
#   make test   unit tests + notebooks + book from scratch + browser test
#   make lab    JupyterLab on notebooks/
#   make bench  benchmarks: speed of the models and the design (the case study with its
#               pruning on and off), the per-point kernels against the machine's
#               measured scalar and SIMD throughput (a roofline), the interval
#               methods, the tolerance estimators, and the book's explorers (when
#               the book is built)
#   make stress hundreds of random Ctrl-C / SIGTERM to the long commands, beside CPU hogs
#   make mutate mutation testing (mutmut) of the models, the design and the config; not
#               part of make test (slow); make mutate MODULES=deltalib/config.py for one
#   make clean  remove build outputs (make distclean also removes .venv)

SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := book

PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(CURDIR)/$(VENV)/bin
VENV_STAMP := $(VENV)/.deltalib-requirements.stamp
NODE_DIR := environment
NODE_STAMP := $(NODE_DIR)/node_modules/.deltalib-npm.stamp
VENDOR := book/_static/vendor
VENDOR_STAMP := $(VENDOR)/.deltalib-vendor.stamp
BUILD := _build
HTML := $(BUILD)/html
CHROMIUM := /usr/bin/chromium
# Sphinx warnings are errors, nitpicky references, report all of them.
BOOK_FLAGS := -W -n --keep-going
NB_TIMEOUT := 1200

export PATH := $(BIN):$(PATH)
export PYTHONDONTWRITEBYTECODE := 1
export PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD := 1

.PHONY: git-filter venv npm vendor book book-ci test unit notebooks browser chromium lab bench stress mutate clean distclean

## Python environment: re-created only when the requirements or pyproject change.
venv: $(VENV_STAMP) git-filter
$(VENV_STAMP): environment/requirements.txt pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install -r environment/requirements.txt
	$(BIN)/python -m pip install --no-deps -e .
	@touch $@

## Notebooks are committed without outputs: nbstripout as this clone's git filter
## (.gitattributes names it; cell ids kept). Nothing to do outside a git work tree.
git-filter: $(VENV_STAMP)
	@if git rev-parse --is-inside-work-tree >/dev/null 2>&1 && \
	   [ "$$(git config --get filter.nbstripout.clean)" != '"$(BIN)/python" -m nbstripout --keep-id' ]; then \
	  git config filter.nbstripout.clean '"$(BIN)/python" -m nbstripout --keep-id' && \
	  git config filter.nbstripout.smudge cat && \
	  git config diff.ipynb.textconv '"$(BIN)/python" -m nbstripout --keep-id -t' && \
	  echo "git filter: notebooks are stripped of their outputs when staged (nbstripout)"; fi

## Browser-side assets from npm (MathJax 3 and mathjax-full, plotly.js's sources and esbuild,
## Font Awesome).
npm: $(NODE_STAMP)
$(NODE_STAMP): $(NODE_DIR)/package.json $(NODE_DIR)/package-lock.json
	cd $(NODE_DIR) && npm ci --no-audit --no-fund --ignore-scripts
	@touch $@

## Vendored static folder served with the book (never committed): only what the pages load.
##  - MathJax: only its CHTML woff-v2 fonts (book/_ext typesets the math in node with
##    mathjax-full when the book is built: the pages load no MathJax script);
##  - plotly.js: two bundles of only the trace types the book draws, built from plotly.js's
##    sources (book/_ext/plotly_2d.js, plotly_3d.js; deltalib/book/figures.py picks one per page);
##  - Font Awesome's webfont CSS for the theme's icons (book/_ext swaps it in for the theme's
##    1.5 MB fontawesome.js).
MATHJAX := $(NODE_DIR)/node_modules/mathjax-full/es5
ESBUILD_FLAGS := --bundle --minify --format=iife --global-name=Plotly --target=es2016 \
	--define:global=window --define:define.amd=false --loader:.css=empty \
	--alias:regl=@plotly/regl --alias:stream=stream-browserify --log-level=warning
vendor: $(VENDOR_STAMP)
$(VENDOR_STAMP): $(NODE_STAMP) $(VENV_STAMP) Makefile book/_ext/plotly_2d.js book/_ext/plotly_3d.js
	rm -rf $(VENDOR)
	mkdir -p $(VENDOR)/mathjax/output/chtml/fonts $(VENDOR)/fontawesome/css
	cp -R $(MATHJAX)/output/chtml/fonts/woff-v2 $(VENDOR)/mathjax/output/chtml/fonts/
	NODE_PATH=$(CURDIR)/$(NODE_DIR)/node_modules $(NODE_DIR)/node_modules/.bin/esbuild \
	  book/_ext/plotly_3d.js $(ESBUILD_FLAGS) --outfile=$(VENDOR)/plotly.min.js
	NODE_PATH=$(CURDIR)/$(NODE_DIR)/node_modules $(NODE_DIR)/node_modules/.bin/esbuild \
	  book/_ext/plotly_2d.js $(ESBUILD_FLAGS) --outfile=$(VENDOR)/plotly-2d.min.js
	cp $(NODE_DIR)/node_modules/@fortawesome/fontawesome-free/css/all.min.css $(VENDOR)/fontawesome/css/
	@touch $@

## The book, its pages read (and so its notebooks executed) in BOOK_JOBS processes
## (book/_ext/build_parallel.py: jupyter-book build with Sphinx's -j). A local build
## reads again only the pages that changed.
book: $(VENV_STAMP) git-filter $(VENDOR_STAMP) chromium
	@start=$$(date +%s); \
	$(BIN)/python book/_ext/build_parallel.py $(BOOK_JOBS) . $(BOOK_FLAGS); \
	echo "book built in $$(( $$(date +%s) - start )) s ($(BOOK_JOBS) processes)"

## The book from scratch (test / CI): every notebook executed inline, as in `make book`.
book-ci: $(VENV_STAMP) $(VENDOR_STAMP) chromium
	rm -rf $(BUILD)
	mkdir -p $(BUILD)
	@# same config; local extension path made absolute (paths in
	@# a --config file are relative to that file's folder)
	sed -e 's/^\(  *execute_notebooks:\).*/\1 inline/' \
	    -e 's|^\(  *deltalib_book:\) *book/_ext *$$|\1 $(CURDIR)/book/_ext|' _config.yml > $(BUILD)/_config.ci.yml
	grep -q 'execute_notebooks: inline' $(BUILD)/_config.ci.yml
	grep -q 'deltalib_book: /' $(BUILD)/_config.ci.yml
	@start=$$(date +%s); \
	$(BIN)/python book/_ext/build_parallel.py $(BOOK_JOBS) . --all --config $(BUILD)/_config.ci.yml $(BOOK_FLAGS); \
	echo "book built in $$(( $$(date +%s) - start )) s ($(BOOK_JOBS) processes)"

## Debian's Chromium for the browser test (Playwright cannot download its own here).
chromium:
	@if [ -x $(CHROMIUM) ]; then echo "chromium: $$($(CHROMIUM) --version 2>/dev/null || echo present)"; \
	elif [ "$$(id -u)" != "0" ]; then \
	  echo "error: $(CHROMIUM) is missing and this is not root; install it with" >&2; \
	  echo "       sudo apt-get update && sudo apt-get install -y chromium fonts-liberation fonts-dejavu-core" >&2; \
	  exit 1; \
	else \
	  apt-get update; \
	  DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends chromium fonts-liberation fonts-dejavu-core; \
	fi

## The unit tests and the notebooks run in TEST_JOBS processes (pytest-xdist; default: the
## cores). A test file's tests stay in one process (--dist loadfile), so that its module
## fixtures run once; the tests share no port, file or signal (each has its tmp_path, the
## atlas's dashboard takes another port when 8787 is taken). TEST_JOBS=0 runs them in one.
## At most 4 by default: each process holds its own compiled kernels and Level 1 runs.
TEST_JOBS ?= $(shell n=$$(nproc 2>/dev/null || echo 2); [ $$n -gt 4 ] && n=4; echo $$n)
XDIST = $(if $(filter-out 0 1,$(TEST_JOBS)),-n $(TEST_JOBS),)
BOOK_JOBS ?= $(if $(filter-out 0,$(TEST_JOBS)),$(TEST_JOBS),1)

unit: $(VENV_STAMP)
	$(BIN)/python -m pytest tests --ignore=tests/browser -q -rs --durations=15 $(XDIST) $(if $(XDIST),--dist loadfile,)

notebooks: $(VENV_STAMP)
	$(BIN)/python -m pytest --nbmake --nbmake-timeout=$(NB_TIMEOUT) -q --durations=0 $(XDIST) notebooks

browser: $(VENV_STAMP) chromium
	$(BIN)/python -m pytest tests/browser -q --durations=15 $(XDIST) $(if $(XDIST),--dist load,)

## numba's on-disk cache filled once (deltalib.backend.compile_kernels): the tests' and
## notebooks' processes then load the kernels instead of each compiling them.
kernels: $(VENV_STAMP)
	@$(BIN)/python -c "from deltalib.precompile import compile_kernels; print(f'kernels compiled or loaded in {compile_kernels():.1f} s')"

## Everything, from scratch: unit tests, notebooks, the book, the browser test.
## It ends with the time of each stage (also when a stage fails: the stages run so far).
test: $(VENV_STAMP) git-filter $(VENDOR_STAMP) chromium
	@start=$$(date +%s); times=""; status=0; \
	for stage in kernels unit notebooks book-ci browser; do \
	  t0=$$(date +%s); \
	  $(MAKE) --no-print-directory $$stage || status=$$?; \
	  times="$$times $$stage $$(( $$(date +%s) - t0 )) s,"; \
	  [ $$status -eq 0 ] || break; \
	done; \
	echo "stage times:$${times%,}"; \
	echo "make test $$([ $$status -eq 0 ] && echo finished || echo FAILED) in $$(( $$(date +%s) - start )) s"; \
	exit $$status

## JupyterLab with widget state saved in the notebooks, so that a reopened chapter shows its
## explorers again without a kernel.
LAB_OVERRIDES := $(VENV)/share/jupyter/lab/settings/overrides.json
lab: $(VENV_STAMP) git-filter
	@mkdir -p $(dir $(LAB_OVERRIDES))
	@test -f $(LAB_OVERRIDES) || echo '{"@jupyter-widgets/jupyterlab-manager:plugin": {"saveState": true}}' > $(LAB_OVERRIDES)
	$(BIN)/jupyter lab --notebook-dir=notebooks $(if $(filter 0,$(shell id -u)),--allow-root,)

bench: $(VENV_STAMP)
	$(BIN)/python benchmarks/run.py
	$(BIN)/python benchmarks/pruning.py
	$(BIN)/python benchmarks/roofline.py
	$(BIN)/python benchmarks/interval.py
	$(BIN)/python benchmarks/tolerance.py --mc-stride 16
	$(BIN)/python benchmarks/atlas.py
	$(BIN)/python benchmarks/calibration.py
	$(BIN)/python benchmarks/dynamics.py
	@if [ -d $(HTML) ]; then $(BIN)/python benchmarks/explorers.py; \
	else echo "benchmarks/explorers.py skipped: it measures the built book (make book first)"; fi

## Interruption under stress (not part of `make test`, which runs the same test with 24
## runs): STRESS_RUNS random SIGINT / SIGTERM to design, level2, tolerance --box (also with
## the 33-parameter options), atlas, calibrate, calibrate --plan and cycle --box, two
## CPU-hungry processes beside them; every run must end 130 / 143 with the one line.
STRESS_RUNS ?= 300
stress: $(VENV_STAMP)
	DELTALIB_STRESS_RUNS=$(STRESS_RUNS) DELTALIB_STRESS_HOGS=2 \
	  $(BIN)/python -m pytest -q -s -p no:cacheprovider tests/test_interrupt_stress.py

## Mutation testing (not part of `make test`): mutmut plants small changes in MODULES and
## runs, for each, the tests of MUTATE_TESTS that call the changed function; a change no
## test notices "survives".  The run works in a copy ($(MUTATE)/work) whose pyproject.toml
## is [tool.mutmut] of ours with only_mutate = MODULES and the tests of those modules.
## The report, $(MUTATE)/report.txt, counts the outcomes and shows every survivor's diff.
MUTMUT_VERSION := 3.10.0
MUTATE := $(BUILD)/mutate
MODULES ?= deltalib/config.py deltalib/design.py deltalib/level1.py deltalib/level2.py \
           deltalib/sizing.py deltalib/runs.py deltalib/kinematics.py deltalib/workspace.py \
           deltalib/stiffness.py deltalib/accuracy.py deltalib/objectives.py
MUTATE_JOBS ?= $(shell nproc 2>/dev/null || echo 2)
# the tests that cover each module
MUTATE_TESTS_deltalib/config.py := tests/test_config.py
MUTATE_TESTS_deltalib/design.py := tests/test_design.py tests/test_objectives.py tests/test_usable.py tests/test_member_failure.py
MUTATE_TESTS_deltalib/level1.py := tests/test_design.py tests/test_objectives.py tests/test_usable.py
MUTATE_TESTS_deltalib/level2.py := tests/test_design.py tests/test_objectives.py tests/test_physics.py
MUTATE_TESTS_deltalib/sizing.py := tests/test_memory.py
MUTATE_TESTS_deltalib/runs.py := tests/test_checkpoint.py tests/test_design.py
MUTATE_TESTS_deltalib/kinematics.py := tests/test_kinematics.py tests/test_error_index.py tests/test_physics.py tests/test_kernels.py
MUTATE_TESTS_deltalib/workspace.py := tests/test_workspace.py tests/test_design.py
MUTATE_TESTS_deltalib/stiffness.py := tests/test_stiffness.py tests/test_grid_indices.py tests/test_kernels.py
MUTATE_TESTS_deltalib/accuracy.py := tests/test_accuracy.py tests/test_error_index.py tests/test_kernels.py
MUTATE_TESTS_deltalib/objectives.py := tests/test_objectives.py tests/test_design.py
MUTATE_TESTS = $(sort $(foreach m,$(MODULES),$(or $(MUTATE_TESTS_$(m)),$(error no tests listed for $(m) in MUTATE_TESTS_$(m)))))

mutate: | $(VENV_STAMP)
	$(BIN)/python -m pip install --quiet mutmut==$(MUTMUT_VERSION)
	rm -rf $(MUTATE)/work
	mkdir -p $(MUTATE)/work
	cp -R deltalib tests examples $(MUTATE)/work/
	find $(MUTATE)/work -name __pycache__ -type d -prune -exec rm -rf {} +
	$(BIN)/python -c 'import json, sys, tomllib; \
	  c = tomllib.load(open("pyproject.toml", "rb"))["tool"]["mutmut"]; \
	  c.update(only_mutate=sys.argv[1].split(), pytest_add_cli_args_test_selection=sys.argv[2].split()); \
	  print("[tool.pytest.ini_options]\ntestpaths = [\"tests\"]\n\n[tool.mutmut]"); \
	  [print(k, "=", json.dumps(v)) for k, v in c.items()]' "$(MODULES)" "$(MUTATE_TESTS)" > $(MUTATE)/work/pyproject.toml
	@start=$$(date +%s); \
	(cd $(MUTATE)/work && $(BIN)/mutmut run --max-children $(MUTATE_JOBS)) > $(MUTATE)/run.log 2>&1 \
	  || { tail -40 $(MUTATE)/run.log; echo "mutmut run failed (log: $(MUTATE)/run.log)" >&2; exit 1; }; \
	echo "$$(( $$(date +%s) - start ))" > $(MUTATE)/seconds
	cd $(MUTATE)/work && $(BIN)/mutmut results --all True > ../results.txt
	@cd $(MUTATE) && { \
	  echo "mutmut $(MUTMUT_VERSION) on $$(date -u '+%Y-%m-%d %H:%M UTC'), $$(cat seconds) s, $(MUTATE_JOBS) workers"; \
	  echo "modules: $(MODULES)"; echo "tests:   $(MUTATE_TESTS)"; echo; \
	  total=$$(grep -c ': ' results.txt || true); killed=$$(grep -c ': killed$$' results.txt || true); \
	  echo "mutants: $$total, killed: $$killed"; \
	  sed -n 's/.*: //p' results.txt | sort | uniq -c | sort -rn; echo; \
	  echo "survivors (and mutants that no test calls), with their diffs:"; \
	  grep -E ': (survived|no tests|suspicious|timeout)$$' results.txt || echo "    none"; echo; \
	  for m in $$(grep -E ': (survived|no tests)$$' results.txt | sed 's/^ *//; s/: .*//'); do \
	    (cd work && $(BIN)/mutmut show "$$m") || true; echo; \
	  done; } > report.txt
	@head -n 20 $(MUTATE)/report.txt; echo "full report: $(MUTATE)/report.txt"

clean:
	rm -rf $(BUILD) $(VENDOR) $(NODE_DIR)/node_modules .pytest_cache .hypothesis .jupyter_cache
	find . -path ./$(VENV) -prune -o -name __pycache__ -type d -prune -exec rm -rf {} +

distclean: clean
	rm -rf $(VENV) *.egg-info
