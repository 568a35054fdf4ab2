# CAN and serial loggers/replayers (issue 6): python/aidnav/can/ (can2lcm, lcm2can)
# and python/aidnav/serial/ (serial2lcm, fixcombine); the DBC is package data of
# aidnav.can; docs in docs/CAN-SERIAL.md.
PY_TOOLS += can2lcm lcm2can serial2lcm fixcombine

CANSERIAL_TESTS := $(wildcard tests/python/test_canserial*.py)
CANSERIAL_BINS  := $(BUILD)/bin/aidnav-can2lcm $(BUILD)/bin/aidnav-lcm2can \
                   $(BUILD)/bin/aidnav-serial2lcm $(BUILD)/bin/aidnav-fixcombine

TEST_SUITES += test-canserial
.PHONY: test-canserial
# aidnav-sim and aidnav-smooth for the end-to-end raw-dump test (it skips without them)
test-canserial: $(LCMGEN_STAMP) $(CANSERIAL_BINS) $(BUILD)/bin/aidnav-sim $(BUILD)/bin/aidnav-smooth
	@mkdir -p $(RESULTS)
	PYTHONPATH="$(PYTHONPATH_TOOLS)" $(PY) -m pytest -q -p no:cacheprovider \
	    --junitxml=$(RESULTS)/test-canserial.xml $(CANSERIAL_TESTS)
HELP_LINES += "make~test-canserial~~CAN/serial~loggers,~replayers,~parsers~and~fixcombine~tests"
