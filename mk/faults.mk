# The fault scenario set of issue 10: aidnav-sim's fault options (fix step,
# log gap, bad utime, zeroed first clock) and a gap longer than 2^40 us, each
# smoothed by aidnav-smooth and compared with the no-fault run of the same
# seed; tests/python/test_faults.py.  Leaves the figures per fault in
# build/faults/NAME.json, merged into build/faults.json (the reliability
# figures the project reports).  About 2 minutes, most of it the 20-seed NEES.

.PHONY: test-faults
test-faults: $(BUILD)/bin/aidnav-smooth $(BUILD)/bin/aidnav-sim $(LCMGEN_STAMP)
	@mkdir -p $(RESULTS)
	PYTHONPATH="$(PYTHONPATH_TOOLS):$(CURDIR)/tests/python" \
	AIDNAV_BIN="$(CURDIR)/$(BUILD)/bin" AIDNAV_BUILD="$(CURDIR)/$(BUILD)" \
	$(PY) -m pytest -q tests/python/test_faults.py --junitxml=$(RESULTS)/test-faults.xml

TEST_SUITES += test-faults
HELP_LINES += "make~test-faults~~~~~fault~scenarios~(fix~step,~log~gap,~bad~stamps)~through~aidnav-smooth:~build/faults.json"
