# aidnav-navd: the onboard real-time navigator and its hardware-in-the-loop
# replay test (issue 5).  src/navd/aidnav_navd.c (LCM binding), src/navd/navd_core.c
# (ring, fixed lag, extrapolation, records, checkpoint), src/navd/navd.h; the
# decoding and configuration objects of aidnav-smooth are linked, not copied.
# Tests: tests/python/test_navd.py; docs/NAVD.md.

NAVD_DIR := $(BUILD)/navd
NAVD_CFLAGS = $(SMOOTH_CFLAGS) -Isrc/navd
# (fragments are read in name order: mk/smooth.mk comes later, so its paths
# are spelled out here for the prerequisites)
NAVD_SMOOTH := $(BUILD)/smooth
NAVD_HDRS := src/navd/navd.h src/common/navd_records.h src/common/lcmlog.h src/common/smooth.h \
    src/common/smooth_decode.h src/common/utime_judge.h $(wildcard lib/*.h)
NAVD_OBJS := $(NAVD_DIR)/navd_core.o $(NAVD_DIR)/aidnav_navd.o
NAVD_LINK := $(patsubst %,$(NAVD_SMOOTH)/%.o,smooth_config smooth_decode utime_judge smooth_merge lcmlog) \
    $(patsubst %,$(NAVD_SMOOTH)/lcmgen/aidnav_%.o,attitude_t depth_t dvl_t heading_t nav_t \
    position_fix_t navd_status_t)

$(NAVD_DIR)/%.o: src/navd/%.c $(NAVD_HDRS) $(LCMGEN_STAMP)
	@mkdir -p $(@D)
	$(CC) $(NAVD_CFLAGS) -c $< -o $@

$(BUILD)/bin/aidnav-navd: $(NAVD_OBJS) $(NAVD_LINK) $(BUILD)/libaidnav.a
	@mkdir -p $(@D)
	$(CC) -o $@ $(NAVD_OBJS) $(NAVD_LINK) $(BUILD)/libaidnav.a $(LCM_WHEEL_LDLIBS) -linih -lm

BINS += $(BUILD)/bin/aidnav-navd

NAVD_ENV = PYTHONPATH="$(PYTHONPATH_TOOLS):$(CURDIR)/tests/python" \
	AIDNAV_BIN="$(CURDIR)/$(BUILD)/bin" \
	AIDNAV_LCM_BIN="$$($(PY) -c 'import lcm, os; print(os.path.realpath(lcm.LCM_BIN_DIR))' 2>/dev/null)"

.PHONY: test-navd bench-navd
test-navd: $(BUILD)/bin/aidnav-navd $(BUILD)/bin/aidnav-smooth $(LCMGEN_STAMP)
	@mkdir -p $(RESULTS)
	$(NAVD_ENV) $(PY) -m pytest -q tests/python/test_navd.py --junitxml=$(RESULTS)/test-navd.xml

TEST_SUITES += test-navd

# aidnav-navd at 10x real time on the fixture mission inside a private
# network namespace: CPU per input message and the latency from a sensor
# message to the NAV_FILTERED reflecting it; build/bench/navd.json.
bench-navd: $(BUILD)/bin/aidnav-navd $(LCMGEN_STAMP)
	@mkdir -p $(BUILD)/bench
	$(NAVD_ENV) $(PY) tests/python/bench_navd.py --work $(BUILD)/bench/navd-work \
	    --out $(BUILD)/bench/navd.json

BENCHES += bench-navd
HELP_LINES += "make~test-navd~~~~~~~aidnav-navd~tests~(HIL~replay~in~a~private~netns,~memq,~records,~restart)"
HELP_LINES += "make~bench-navd~~~~~~aidnav-navd~at~10x:~build/bench/navd.json"
