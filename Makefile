# Every target creates .venv and installs the package into it when needed, so each one works as
# the first command on a fresh clone.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
GENCAM := $(VENV)/bin/gencam
STAMP := $(VENV)/.installed
# The tested versions of every package (transitive ones, pip and setuptools included): .venv
# installs exactly these, so a fresh clone tests what CI tested. `make lock` rewrites it.
CONSTRAINTS := constraints.txt
# A second environment with the newest releases: `make test-latest`, and the source of the lock.
LATEST := .venv-latest
EXTRAS := .[test,dask]

.PHONY: demo test fuzz test-latest latest-venv lock bench bench-peers sample-data expected clean

$(STAMP): pyproject.toml $(CONSTRAINTS)
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip -c $(CONSTRAINTS)
	$(PY) -m pip install --quiet -c $(CONSTRAINTS) -e '$(EXTRAS)'
	touch $(STAMP)

demo: $(STAMP)
	$(PY) scripts/demo.py

test: $(STAMP)
	$(PY) -m pytest -n 2

# The long fuzz run (tests/_fuzz.py): 10,000 seeded malformed inputs against every command;
# prints the counts of tracebacks, hangs, wrong exit codes and multi-line errors (all 0).
fuzz: $(STAMP)
	$(PY) tests/_fuzz.py --cases 10000

# The suite against the newest releases of every dependency, in $(LATEST) (not .venv): run it
# before `make lock` to see whether the new versions pass.
test-latest: latest-venv
	$(LATEST)/bin/python -m pytest -n 2

latest-venv:
	test -x $(LATEST)/bin/python || $(PYTHON) -m venv $(LATEST)
	$(LATEST)/bin/python -m pip install --quiet --upgrade pip
	$(LATEST)/bin/python -m pip install --quiet --upgrade --upgrade-strategy eager -e '$(EXTRAS)'

# Regenerate $(CONSTRAINTS) from a fresh environment of the newest releases (then `make test`
# reinstalls .venv from it); commit it with the test result.
lock:
	rm -rf $(LATEST)
	$(MAKE) latest-venv
	{ echo "# Tested versions for make test (pip -c): regenerate with make lock, do not edit."; \
	  echo "# Python $$($(LATEST)/bin/python -c 'import platform; print(platform.python_version())')"; \
	  $(LATEST)/bin/python -m pip freeze --all --exclude-editable; } > $(CONSTRAINTS).new
	mv $(CONSTRAINTS).new $(CONSTRAINTS)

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
	rm -rf $(VENV) $(LATEST) .pytest_cache .hypothesis
