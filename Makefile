# Every target creates .venv and installs the package into it when needed, so each one works as
# the first command on a fresh clone.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
GENCAM := $(VENV)/bin/gencam
STAMP := $(VENV)/.installed

.PHONY: demo test fuzz bench bench-peers sample-data expected clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test,dask]'
	touch $(STAMP)

demo: $(STAMP)
	$(PY) scripts/demo.py

test: $(STAMP)
	$(PY) -m pytest -n 2

# The long fuzz run (tests/_fuzz.py): 10,000 seeded malformed inputs against every command;
# prints the counts of tracebacks, hangs, wrong exit codes and multi-line errors (all 0).
fuzz: $(STAMP)
	$(PY) tests/_fuzz.py --cases 10000

bench: $(STAMP)
	$(PY) -m bench.run

bench-peers: $(STAMP)
	$(PY) -m pip install --quiet poselib
	$(PY) -m bench.peers

sample-data: $(STAMP)
	$(PY) -m gencam_cli.sample_data sample_data

# The regression baseline of tests/test_regression.py: regenerate after a deliberate change of
# the estimator or of sample_data/, then review `git diff sample_data/expected`.
expected: $(STAMP)
	$(PY) tests/make_expected.py

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis
