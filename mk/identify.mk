# aidnav-identify: sensor error models from data (python/aidnav/identify/).
PY_TOOLS += identify
TEST_SUITES += test-identify

test-identify: $(LCMGEN_STAMP) $(BUILD)/bin/aidnav-identify $(BUILD)/bin/aidnav-sim $(BUILD)/bin/aidnav-smooth
	@mkdir -p $(RESULTS)
	PYTHONPATH="$(PYTHONPATH_TOOLS):$(CURDIR)/tests/python" AIDNAV_BIN="$(CURDIR)/$(BUILD)/bin" \
	    $(PY) -m pytest -q tests/python/test_identify.py tests/python/test_identify_mission.py --junitxml=$(RESULTS)/test-identify.xml

.PHONY: test-identify
HELP_LINES += "make~test-identify~~~aidnav-identify:~Allan~fit~on~a~static~simulated~record~(tests/python/test_identify.py)"

# The acceptance run of aidnav-identify mission (issue 15), outside `make test`:
# IDENTIFY_MC_SEEDS seeds of a 4 h survey, on Dask (LocalCluster; --scheduler via
# DASK_SCHEDULER_ADDRESS); build/bench/identify-mission.json and .md.
IDENTIFY_MC_SEEDS ?= 20
IDENTIFY_MC_ARGS ?=
.PHONY: identify-montecarlo
identify-montecarlo: $(LCMGEN_STAMP) $(BUILD)/bin/aidnav-identify $(BUILD)/bin/aidnav-sim $(BUILD)/bin/aidnav-smooth
	@mkdir -p $(BUILD)/bench
	PYTHONPATH="$(PYTHONPATH_TOOLS)" AIDNAV_BIN="$(CURDIR)/$(BUILD)/bin" \
	    $(PY) -m aidnav.identify.acceptance --seeds $(IDENTIFY_MC_SEEDS) \
	    --json $(BUILD)/bench/identify-mission.json --table $(BUILD)/bench/identify-mission.md $(IDENTIFY_MC_ARGS)
HELP_LINES += "make~identify-montecarlo~aidnav-identify~mission~acceptance:~20~seeds~of~4~h~survey~on~Dask~(build/bench/identify-mission.json)"
