# The smoothed cross-covariance (issue 12): aidnav-smooth --picks/--cross-cov
# (src/smooth/smooth_crosscov.[ch], linked into aidnav-smooth by mk/smooth.mk
# with aidnav-verify's picks reader src/verify/verify_io.c) and the core's
# hook into the RTS pass (lkf_smooth_hook, aidnav_smooth_hook; C test in
# tests/test_nav.c).  Tests: tests/python/test_crosscov.py, with the oracle
# helper tests/c/xcov_oracle.c (lkf on a random linear-Gaussian system).

# smooth_crosscov.c includes verify.h (the picks' type)
$(SMOOTH_DIR)/smooth_crosscov.o: SMOOTH_CFLAGS += -Isrc/verify
$(SMOOTH_DIR)/smooth_crosscov.o: src/smooth/smooth_crosscov.h src/verify/verify.h
$(SMOOTH_DIR)/aidnav_smooth.o: src/smooth/smooth_crosscov.h

$(BUILD)/tests/xcov-oracle: tests/c/xcov_oracle.c $(BUILD)/libaidnav.a
	@mkdir -p $(@D)
	$(CC) $(TOOL_CFLAGS) -Ilib $< $(BUILD)/libaidnav.a -lm -o $@

.PHONY: test-crosscov
test-crosscov: $(BUILD)/bin/aidnav-smooth $(BUILD)/bin/aidnav-navd $(BUILD)/bin/aidnav-sim $(BUILD)/tests/xcov-oracle $(LCMGEN_STAMP)
	@mkdir -p $(RESULTS)
	PYTHONPATH="$(PYTHONPATH_TOOLS):$(CURDIR)/tests/python" AIDNAV_BIN="$(CURDIR)/$(BUILD)/bin" \
	AIDNAV_XCOV_ORACLE="$(CURDIR)/$(BUILD)/tests/xcov-oracle" \
	    $(PY) -m pytest -q tests/python/test_crosscov.py --junitxml=$(RESULTS)/test-crosscov.xml
TEST_SUITES += test-crosscov
HELP_LINES += "make~test-crosscov~~~smoothed~cross-covariance:~RTS~hook~oracle,~aidnav-smooth~--cross-cov"
