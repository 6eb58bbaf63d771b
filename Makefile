# The README's two commands: `make bench` and `make test` (lint, docs, tests). Both build .venv first.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.locked
OUT ?= runs/quick

.PHONY: venv lock bench test lint docs clean

venv: $(STAMP)

# Exactly the locked versions and files (pip checks every sha256): requirements.lock is
# requirements.txt resolved by pip-compile, torch its CPU build 2.13.0+cpu (a bare `torch`
# requirement could pull a CUDA build). safety-gymnasium and omnisafe go in from their own lock
# with --no-deps: their pins (pygame==2.1.0, mujoco==2.3.3, gymnasium==0.28.1, pandas==2.0.3) do
# not build or do not run on Python 3.11; their real needs are in requirements.txt. The stamp
# holds the locks' sha256: a changed lock rebuilds, and the tests compare `pip freeze` with it.
$(STAMP): requirements.lock requirements-nodeps.lock pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --require-hashes -r requirements.lock
	$(BIN)/pip install -q --require-hashes --no-deps -r requirements-nodeps.lock
	$(BIN)/pip install -q --no-deps -e .
	sha256sum requirements.lock requirements-nodeps.lock > $(STAMP)

# Regenerate both locks from requirements.txt (then `make venv` installs them).
lock:
	test -x $(BIN)/pip-compile || $(MAKE) venv
	$(BIN)/pip-compile --quiet --generate-hashes --allow-unsafe --strip-extras \
		--no-emit-index-url --no-emit-find-links --output-file requirements.lock requirements.txt
	$(BIN)/python -m benchmarks.lockfile

bench: venv
	$(BIN)/learnsees-bench run benchmarks/suites/quick.toml --out $(OUT) --resume
	$(BIN)/learnsees-bench report $(OUT)

test: venv lint docs
	$(BIN)/python -m pytest

# The documentation site (mkdocs.yml) into site/, not committed. --strict: a warning, a broken
# internal link or anchor, or a page missing from the navigation fails the build.
docs: venv
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

lint: venv
	$(BIN)/ruff check .
	$(BIN)/mypy envs learnsees baselines benchmarks

clean:
	rm -rf $(VENV) runs site
