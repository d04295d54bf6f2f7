# Two commands for a newcomer: `make demo` and `make test`. Each creates or updates .venv itself.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
# The default install is CPU-only: pose runs the shipped ONNX file in ONNX Runtime, no torch.
# `make demo GPU=1` (or `make test GPU=1`) adds the gpu extra: ultralytics on torch, for
# --device cuda and TensorRT; torch/torchvision pinned to the builds this project is tested
# with, overridden on a Jetson by `make demo GPU=1 TORCH_SPEC=` to keep NVIDIA's wheels.
GPU ?=
TORCH_SPEC ?= torch==2.14.1 torchvision==0.29.1
comma := ,
EXTRAS := $(if $(GPU),dev$(comma)gpu,dev)
STAMP := $(VENV)/.installed-$(if $(GPU),gpu,cpu)

.PHONY: demo test lint fmt docs clean

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV) || python3 -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	@if [ -n "$(GPU)" ] && [ -n "$(TORCH_SPEC)" ]; then $(BIN)/python -m pip install -q $(TORCH_SPEC); fi
	$(BIN)/python -m pip install -q -e '.[$(EXTRAS)]'
	@# ultralytics pulls the GUI build of OpenCV, which needs libGL; the headless build replaces it.
	@if [ -n "$(GPU)" ]; then \
	  $(BIN)/python -m pip uninstall -q -y opencv-python >/dev/null 2>&1 || true; \
	  $(BIN)/python -m pip install -q --force-reinstall --no-deps "opencv-python-headless>=4.8"; fi
	@# the casualty board's browser test drives Debian's chromium (Playwright, no browser download)
	@command -v chromium >/dev/null || (command -v apt-get >/dev/null && [ "$$(id -u)" = 0 ] && (apt-get update -qq && apt-get install -y -qq chromium) || echo "chromium not installed: the board's browser test will skip")
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/rrmon demo

test: $(STAMP)
	$(BIN)/ruff check src tests benchmarks tools
	$(BIN)/python -m pytest -n 2

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks tools
	$(BIN)/ruff format --check src tests benchmarks tools

fmt: $(STAMP)
	$(BIN)/ruff format src tests benchmarks
	$(BIN)/ruff check --fix src tests benchmarks

docs: $(STAMP)
	$(BIN)/mkdocs build --strict -d site

clean:
	rm -rf $(VENV) demo-output site
