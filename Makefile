# Fresh machine: `make demo` or `make test` create .venv and install everything.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
RUNS    := seamgen-runs

.PHONY: install demo test regress browser cells clean

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

# torch first, pinned to the CPU build on this disk, so nothing pulls a CUDA build
$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e '.[dev,tune,cluster]'
	touch $(STAMP)

install: $(STAMP)

DOOR := cells/door_inner
DEMO_STEPS ?= 8192
demo: $(STAMP)
	$(BIN)/seamgen plan --cell $(DOOR)/cell.yaml --planner naive --out $(RUNS)/demo-door-naive
	$(BIN)/seamgen check $(RUNS)/demo-door-naive
	$(BIN)/seamgen plan --cell $(DOOR)/cell.yaml --planner search --out $(RUNS)/demo-door-search
	$(BIN)/seamgen check $(RUNS)/demo-door-search
	$(BIN)/seamgen learn $(DOOR)/body.stl $(DOOR)/seam.csv --cell $(DOOR)/cell.yaml --seed 0 \
		--init-from $(DOOR)/policy --timesteps $(DEMO_STEPS) --out $(RUNS)/demo-door-ppo
	$(BIN)/seamgen check $(RUNS)/demo-door-ppo
	$(BIN)/seamgen export $(RUNS)/demo-door-ppo --format krl
	$(BIN)/seamgen verify $(RUNS)/demo-door-ppo/programs/krl --run $(RUNS)/demo-door-ppo
	$(BIN)/seamgen report $(RUNS)/demo-door-ppo
	@echo
	@echo "demo done:"
	@echo "  PPO run (warm-started from $(DOOR)/policy): $(RUNS)/demo-door-ppo"
	@echo "  classical baselines:                       $(RUNS)/demo-door-naive, $(RUNS)/demo-door-search"
	@echo "  KRL program:  $(RUNS)/demo-door-ppo/programs/krl/  (verify: verify.json)"
	@echo "  report:       file://$(abspath $(RUNS))/demo-door-ppo/report.html  (PPO vs naive vs search)"

test: $(STAMP) browser
	$(BIN)/python -m pytest

# every example cell replayed with its shipped policy against cells/<name>/expected.json
regress: $(STAMP)
	$(BIN)/seamgen regress cells --out $(RUNS)/regress

# headless Chromium + ChromeDriver for the report's browser test (Debian packages; root only)
browser:
	@if command -v chromium >/dev/null && command -v chromedriver >/dev/null; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
		apt-get install -y -q chromium chromium-driver >/dev/null 2>&1 || \
		{ apt-get update -q >/dev/null && apt-get install -y -q chromium chromium-driver >/dev/null; }; \
	else echo "chromium/chromedriver missing: the report's browser test will be skipped"; fi

cells: $(STAMP)
	for c in tools/cells/make_*.py; do $(BIN)/python $$c; done

clean:
	rm -rf $(RUNS) .pytest_cache
