# aidnav-sim: the mission simulator (tools/aidnav_sim.py + tools/aidnav_simcore.py).
PY_TOOLS += sim
TEST_SUITES += test-sim

test-sim: $(LCMGEN_STAMP) $(BUILD)/bin/aidnav-sim
	@mkdir -p $(RESULTS)
	PYTHONPATH="$(CURDIR)/$(LCMGEN_PY):$(CURDIR)/tools" AIDNAV_BIN="$(CURDIR)/$(BUILD)/bin" \
	    $(PY) -m pytest -q tests/python/test_sim.py --junitxml=$(RESULTS)/test-sim.xml

.PHONY: test-sim
HELP_LINES += "make~test-sim~~~~~~~~the~simulator's~tests~(pytest,~tests/python/test_sim.py)"
