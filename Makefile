# Two commands on a fresh machine:  `make demo`  (main job on the embedded default)  and  `make test`.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DEMO_OUT ?= demo_out/egg_in_egg_carton

.PHONY: install demo lint test clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	# torch first and pinned: an unpinned torch pulls a multi-GB CUDA build
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	mkdir -p $(dir $(DEMO_OUT))
	$(BIN)/datagen build --task "egg in egg carton" --out $(DEMO_OUT) --overwrite
	$(BIN)/datagen preview $(DEMO_OUT) --out $(DEMO_OUT)/preview.png
	@echo "shards: $(DEMO_OUT)   preview: $(DEMO_OUT)/preview.png"

lint: $(STAMP)
	$(BIN)/ruff check .

# Every pytest exit status but 0 fails here, "no tests collected" (5) included: only .ci/run may accept 5.
test: lint
	$(BIN)/python -m pytest -q --timeout=900 tests

clean:
	rm -rf $(VENV) demo_out *.egg-info
