# aidnav-identify: sensor error models from data (python/aidnav/identify/).
PY_TOOLS += identify
TEST_SUITES += test-identify

test-identify: $(LCMGEN_STAMP) $(BUILD)/bin/aidnav-identify $(BUILD)/bin/aidnav-sim $(BUILD)/bin/aidnav-smooth
	@mkdir -p $(RESULTS)
	PYTHONPATH="$(PYTHONPATH_TOOLS):$(CURDIR)/tests/python" AIDNAV_BIN="$(CURDIR)/$(BUILD)/bin" \
	    $(PY) -m pytest -q tests/python/test_identify.py --junitxml=$(RESULTS)/test-identify.xml

.PHONY: test-identify
HELP_LINES += "make~test-identify~~~aidnav-identify:~Allan~fit~on~a~static~simulated~record~(tests/python/test_identify.py)"
