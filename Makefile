# Set-up and everyday commands. Every target creates .venv (Python >= 3.12, pinned dependencies) first.
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export JAX_PLATFORMS ?= cpu
# make test runs the test files on this many processes (pytest-xdist; each file stays on one, so
# its module fixtures are built once); TEST_WORKERS=0 runs them in this process.
TEST_WORKERS ?= 2

.PHONY: help demo test test-slow notebooks lab lint format bench mutants clean

help:
	@echo "make demo       a small Experiment A (2 occupants, 3 seeds) into runs/exp_a/"
	@echo "make test       run the test suite (creates .venv on first use)"
	@echo "make test-slow  run the long checks marked 'slow'"
	@echo "make notebooks  execute the teaching notebooks into notebooks/executed/ (outputs, figures)"
	@echo "make lab        JupyterLab on the notebooks (installs the 'notebooks' extra first)"
	@echo "make lint       ruff check and format check"
	@echo "make bench      print simulation throughput"
	@echo "make mutants    mutation testing (mutmut) of the POSHS, SHS, filter, novelty, metrics: hours"

# pip --no-compile: Python compiles a module's bytecode when it is first imported. Compiling every
# installed file up front made the install take 59 s on a fresh clone (pip's cache warm), 27 s without.
$(STAMP): pyproject.toml constraints.txt scripts/find-python.sh
	@if [ ! -x $(PY) ]; then \
	  interpreter=$$(scripts/find-python.sh) || exit 1; \
	  echo "creating $(VENV) with $$interpreter"; \
	  "$$interpreter" -m venv $(VENV) || exit 1; \
	fi
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet --no-compile -c constraints.txt -e '.[test]'
	@touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/bayes-home reproduce exp-a --occupant-counts 2 --seeds 3 --out runs

test: $(STAMP)
	$(PY) -m pytest -n $(TEST_WORKERS) --dist loadfile

test-slow: $(STAMP)
	$(PY) -m pytest -m slow

notebooks: $(STAMP)
	$(PY) notebooks/execute.py

LAB_STAMP := $(VENV)/.lab-installed

$(LAB_STAMP): $(STAMP)
	$(PY) -m pip install --quiet --no-compile -c constraints.txt -e '.[test,notebooks]'
	@touch $(LAB_STAMP)

lab: $(LAB_STAMP)
	$(VENV)/bin/jupyter lab notebooks/

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: $(STAMP)
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

bench: $(STAMP)
	$(VENV)/bin/bayes-home bench

# make mutants: mutmut over the modules listed in pyproject.toml's [tool.mutmut], in a copy of the
# working tree (.cache/mutation/, its mutants/ folder kept between runs: mutmut resumes and retests
# only changed functions), at low priority. The surviving mutants go to .cache/mutation/survivors.txt.
# In the copy, jitted functions are wrapped after their body instead of decorated: mutmut 3 does not
# mutate decorated functions (scripts/prepare_mutation_copy.py). MUTATE=inference/filter.py (a
# space-separated list) mutates only those of the listed modules.
MUTATION_DIR := .cache/mutation
MUTATION_STAMP := $(VENV)/.mutation-installed
MUTATION_WORKERS ?= 1
MUTATE ?=

$(MUTATION_STAMP): $(STAMP)
	$(PY) -m pip install --quiet -c constraints.txt -e '.[test,mutation]'
	@touch $(MUTATION_STAMP)

mutants: $(MUTATION_STAMP)
	mkdir -p $(MUTATION_DIR)
	git ls-files -co --exclude-standard | grep -v '^runs/' | tar -cf - -T - | tar -xf - -C $(MUTATION_DIR)
	$(PY) scripts/prepare_mutation_copy.py $(MUTATION_DIR) $(MUTATE)
	cd $(MUTATION_DIR) && nice -n 19 $(abspath $(VENV))/bin/mutmut run --max-children $(MUTATION_WORKERS); \
	  $(abspath $(VENV))/bin/mutmut results > survivors.txt; cat survivors.txt

clean:
	rm -rf $(VENV) .cache .pytest_cache
