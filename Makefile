# Two entry points: `make demo` and `make test`. Both create .venv when missing.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test lint install clean models

$(PY):
	$(PYTHON) -m venv $(VENV)

# torch is pinned and installed first so that the project's torch range is already
# satisfied and pip never pulls a multi-GB CUDA build on a CPU machine.
$(STAMP): $(PY) pyproject.toml setup.py sca_gym/boundary/_native.c sca_gym/boundary/_native_kernel.h sca_gym/boundary/_native_rows.h sca_gym/boundary/_native_batch.h sca_gym/boundary/_native_certify.h sca_gym/boundary/_native_points.h
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e ".[dev,cluster]"
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/sca-gym demo

test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(PY) -m pytest tests

# The shipped models from scratch (hours on 2 cores; every step resumes where it
# stopped): models/icub_v2_5/recipe.json says what is made (dataset sizes, test sets,
# networks per submodel and set); `sca-gym rebuild` runs it and records the metrics.
# recipe-paper.json makes the authors' protocol set (nn-paper, testsets-paper).
MODELS := models/icub_v2_5

models: $(STAMP)
	$(VENV)/bin/sca-gym rebuild --recipe $(MODELS)/recipe.json --out $(MODELS) --quiet
	$(VENV)/bin/sca-gym rebuild --recipe $(MODELS)/recipe-paper.json --out $(MODELS) --quiet

lint: $(STAMP)
	$(VENV)/bin/ruff check .

clean:
	rm -rf $(VENV) build *.egg-info
