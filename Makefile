# Two entry points: `make demo` and `make test`. Both create .venv and install the project on
# first use, so they work on a fresh machine with only python3 >= 3.11.
#
# `make demo` installs the project with only what the demo needs (casadi, numpy, scipy for the
# warm start's loop search, matplotlib and pillow for the figures and the GIF: about 620 MB) and
# writes into out/demo/, which git ignores: a demo run leaves `git status` empty. The demo's
# committed copy in results/demo/ (the README's animation and figures) holds timings, so it is
# rewritten only on purpose, by `make results-demo`. `make test` adds the test extra: the test
# tools and every optional extra the suite exercises.
PYTHON   ?= python3
VENV     ?= .venv
PY       := $(VENV)/bin/python
REORIENT := $(VENV)/bin/reorient
DEMO_OUT ?= out/demo
export MPLBACKEND := Agg

.PHONY: install demo results-demo test bench docs clean

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "python >= 3.11 is required")'
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e .
	touch $@

$(VENV)/.installed-test: $(VENV)/.installed
	$(PY) -m pip install --quiet -e '.[test]'
	touch $@

install: $(VENV)/.installed

demo: $(VENV)/.installed
	$(REORIENT) solve planar3-flip --export ros --export npz --out $(DEMO_OUT)
	$(REORIENT) animate $(DEMO_OUT) --out $(DEMO_OUT)/animation.gif
	$(REORIENT) view $(DEMO_OUT) --out $(DEMO_OUT)/view.html

results-demo:
	$(MAKE) demo DEMO_OUT=results/demo

test: $(VENV)/.installed-test
	$(PY) -m pytest -n 2 -q

bench: $(VENV)/.installed
	$(REORIENT) bench

# The documentation site, into site/ (mkdocs.yml); strict: a broken link, anchor or API reference fails.
DOCS_STAMP := $(VENV)/.installed-docs

$(DOCS_STAMP): pyproject.toml
	$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "python >= 3.11 is required")'
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet -e '.[docs]'
	touch $(DOCS_STAMP)

docs: $(DOCS_STAMP)
	$(VENV)/bin/mkdocs build --strict

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
