# aidnav-sim: the mission simulator (python/aidnav/sim/cli.py + python/aidnav/sim/core.py).
PY_TOOLS += sim
TEST_SUITES += test-sim

test-sim: $(LCMGEN_STAMP) $(BUILD)/bin/aidnav-sim
	@mkdir -p $(RESULTS)
	PYTHONPATH="$(PYTHONPATH_TOOLS)" AIDNAV_BIN="$(CURDIR)/$(BUILD)/bin" \
	    $(PY) -m pytest -q tests/python/test_sim.py --junitxml=$(RESULTS)/test-sim.xml

.PHONY: test-sim
HELP_LINES += "make~test-sim~~~~~~~~the~simulator's~tests~(pytest,~tests/python/test_sim.py)"

# Benchmark: a 24-hour survey (the issue's target: under a minute). Prints one
# line and leaves build/bench/sim.json (wall time, peak RSS, events, bytes).
BENCHES += bench-sim
bench-sim: $(LCMGEN_STAMP) $(BUILD)/bin/aidnav-sim
	@mkdir -p $(BUILD)/bench
	@$(PY) tests/python/bench_sim.py $(BUILD)/bin/aidnav-sim $(BUILD)/bench
.PHONY: bench-sim
HELP_LINES += "make~bench-sim~~~~~~~time~a~24-hour~simulated~survey~(build/bench/sim.json)"
