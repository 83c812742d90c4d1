# Two entry points: `make demo` and `make test`. Both create .venv when missing.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test lint install clean datasets models

$(PY):
	$(PYTHON) -m venv $(VENV)

# torch is pinned and installed first so that the project's torch range is already
# satisfied and pip never pulls a multi-GB CUDA build on a CPU machine.
$(STAMP): $(PY) pyproject.toml setup.py sca_gym/boundary/_native.c sca_gym/boundary/_native_kernel.h sca_gym/boundary/_native_rows.h sca_gym/boundary/_native_batch.h sca_gym/boundary/_native_certify.h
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
# stopped): per submodel a 300k training set and the held-out test sets, then the
# 1 cm and 3 cm networks, the packed test sets and the metrics in the model cards.
SUBMODELS := 1 2 3 4 5 6 7 8 9 10
# 3 cm networks only where a 3 cm boundary exists (see models/icub_v2_5/nn-3cm/set.json)
SUBMODELS_3CM := 1 2 3 5 6 8
CLI := $(VENV)/bin/sca-gym
MODELS := models/icub_v2_5

datasets: $(STAMP)
	for k in $(SUBMODELS); do s=$$(printf %02d $$k); \
	  $(CLI) dataset --submodel $$k --size 300000 --seed 0 --out data/train/sm$$s --quiet && \
	  $(CLI) dataset --submodel $$k --size 20000 --uniform --quantize 8 --seed 2000 \
	    --out data/test/sm$$s-uniform --quiet && \
	  $(CLI) dataset --submodel $$k --size 50000 --quantize 8 --seed 1000 \
	    --out data/test/sm$$s-balanced --quiet || exit 1; done

models: datasets
	mkdir -p $(MODELS)/testsets
	for k in $(SUBMODELS); do s=$$(printf %02d $$k); \
	  $(CLI) train --submodel $$k --data data/train/sm$$s --margin 0.01 \
	    --out $(MODELS)/nn-1cm --quiet || exit 1; \
	  for kind in balanced uniform; do \
	    $(CLI) pack data/test/sm$$s-$$kind $(MODELS)/testsets/sm$$s-$$kind.npz && \
	    $(CLI) evaluate --model-dir $(MODELS)/nn-1cm --submodel $$k \
	      --data $(MODELS)/testsets/sm$$s-$$kind.npz --record $$kind || exit 1; done; done
	for k in $(SUBMODELS_3CM); do s=$$(printf %02d $$k); \
	  $(CLI) train --submodel $$k --data data/train/sm$$s --margin 0.03 \
	    --out $(MODELS)/nn-3cm --quiet || exit 1; \
	  for kind in balanced uniform; do \
	    $(CLI) evaluate --model-dir $(MODELS)/nn-3cm --submodel $$k \
	      --data $(MODELS)/testsets/sm$$s-$$kind.npz --record $$kind && \
	    $(CLI) evaluate --model-dir $(MODELS)/nn-3cm --submodel $$k --margin 0.01 \
	      --data $(MODELS)/testsets/sm$$s-$$kind.npz --record $${kind}_truth_1cm \
	      || exit 1; done; done

lint: $(STAMP)
	$(VENV)/bin/ruff check .

clean:
	rm -rf $(VENV) build *.egg-info
