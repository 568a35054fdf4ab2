# aidnav-sim: the mission simulator (python/aidnav/sim/cli.py + python/aidnav/sim/core.py).
PY_TOOLS += sim
TEST_SUITES += test-sim

test-sim: $(LCMGEN_STAMP) $(BUILD)/bin/aidnav-sim
	@mkdir -p $(RESULTS)
	PYTHONPATH="$(PYTHONPATH_TOOLS)" AIDNAV_BIN="$(CURDIR)/$(BUILD)/bin" \
	    $(PY) -m pytest -q tests/python/test_sim.py --junitxml=$(RESULTS)/test-sim.xml

.PHONY: test-sim
HELP_LINES += "make~test-sim~~~~~~~~the~simulator's~tests~(pytest,~tests/python/test_sim.py)"

# Benchmark: 1-hour and 24-hour surveys. Prints a line per run and leaves
# build/bench/sim.json (peak-RSS ratio 24 h / 1 h first, then per run wall
# time, peak RSS, events, bytes, events/s, the logs' sha256).
BENCHES += bench-sim
bench-sim: $(LCMGEN_STAMP) $(BUILD)/bin/aidnav-sim $(BUILD)/bench/maxrss
	@mkdir -p $(BUILD)/bench
	@$(PY) tests/python/bench_sim.py $(BUILD)/bin/aidnav-sim $(BUILD)/bench $(BUILD)/bench/maxrss
.PHONY: bench-sim
HELP_LINES += "make~bench-sim~~~~~~~1-h~and~24-h~simulated~surveys:~RSS~ratio,~rate~(build/bench/sim.json)"
