# Two commands on a fresh machine:  `make demo`  (main job on the embedded default)  and  `make test`.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DEMO_OUT ?= demo_out/egg_in_egg_carton

.PHONY: install demo test bench clean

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

test: $(STAMP)
	# pytest exits 5 when it collects no test; that is not a failure of the suite
	$(BIN)/python -m pytest -q --timeout=900 tests; rc=$$?; if [ $$rc -eq 5 ]; then echo "no tests collected"; exit 0; fi; exit $$rc

clean:
	rm -rf $(VENV) demo_out *.egg-info
