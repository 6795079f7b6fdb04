# molod: every target sets up .venv itself (Python 3.11, pinned in requirements.txt).
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-$(shell sha1sum requirements.txt | cut -c1-12)
BUILD := build

.PHONY: demo test bench-preprocess clean

$(STAMP): requirements.txt
	rm -rf $(VENV)
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt
	touch $@

# make demo                       the embedded synthetic capsid (~1M atoms, offline)
# make demo FILE=x.cif ASSEMBLY=1  any supported structure file
demo: $(STAMP)
	@mkdir -p $(BUILD)
ifdef FILE
	$(PY) -m preprocess build "$(FILE)" -o $(BUILD)/demo.lod $(if $(ASSEMBLY),--assembly $(ASSEMBLY))
else
	$(PY) -m preprocess demo -o $(BUILD)/demo.lod
endif
	@echo "demo: $(BUILD)/demo.lod (python -m preprocess info $(BUILD)/demo.lod)"

test: $(STAMP)
	$(PY) -m pytest -q tests

# Build times, peak memory, open cost and the clustering-method table; CSV + PNG in bench/results.
bench-preprocess: $(STAMP)
	$(PY) bench/bench_preprocess.py --out bench/results

clean:
	rm -rf $(BUILD) .pytest_cache
