# aidnav-smooth: post-mission smoothing of recorded LCM logs (issue 3).
# src/common/lcmlog.[ch] (streaming resynchronising log reader), src/common/smooth_*.c, src/smooth/smooth_export.c,
# src/smooth/aidnav_smooth.c; tests in tests/python/test_smooth.py and
# tests/c/test_lcmlog.c; fixtures in fixtures/mission-small/.

SMOOTH_DIR     := $(BUILD)/smooth
# Headers and static liblcm of the pinned lcm wheel (for lcm_eventlog_write_event).
# Recursive variables, looked up when a recipe first needs them: on a fresh
# clone .venv does not exist when make reads this file (`make deps` creates it
# in the same run), so an immediate `:=` would give -I/include.  The lookup is
# cached once it has found the wheel (a shell `ls`, not $(wildcard): make's
# directory cache can be older than the venv it just created).
LCM_WHEEL       = $(if $(_lcm_wheel),,$(eval _lcm_wheel := $(firstword $(shell ls -d $(CURDIR)/$(VENV)/lib/python3*/site-packages 2>/dev/null))))$(_lcm_wheel)
LCM_WHEEL_INC   = $(LCM_WHEEL)/include
LCM_WHEEL_LIB   = $(LCM_WHEEL)/lib/liblcm.a
LCM_WHEEL_LDLIBS = $(LCM_WHEEL_LIB) -l:libglib-2.0.so.0 -lpthread

SMOOTH_CFLAGS   = $(TOOL_CFLAGS) -D_GNU_SOURCE -Isrc/common -Isrc/smooth -I$(LCMGEN_C) -I$(LCM_WHEEL_INC)
# lcm-gen's C output warns under strict flags: its own relaxed flags.
LCMGEN_CFLAGS   = -std=gnu11 -O2 -g $(PREFIX_MAP) -w -I$(LCMGEN_C) -I$(LCM_WHEEL_INC)

SMOOTH_LCMGEN_OBJS := $(patsubst %,$(SMOOTH_DIR)/lcmgen/aidnav_%.o,attitude_t depth_t dvl_t heading_t nav_t position_fix_t)
SMOOTH_OBJS := $(patsubst %,$(SMOOTH_DIR)/%.o,lcmlog smooth_config smooth_decode utime_judge smooth_merge smooth_export smooth_encode smooth_pipe aidnav_smooth smooth_crosscov)
# --picks: aidnav-verify's own picks reader (mk/smooth_xcov.mk)
SMOOTH_OBJS += $(BUILD)/verify/verify_io.o
SMOOTH_HDRS := src/common/lcmlog.h src/common/smooth.h src/smooth/smooth_export.h src/smooth/smooth_encode.h src/smooth/smooth_pipe.h src/common/smooth_decode.h src/common/utime_judge.h $(wildcard lib/*.h)

$(SMOOTH_DIR)/lcmgen/%.o: $(LCMGEN_STAMP)
	@mkdir -p $(@D)
	$(CC) $(LCMGEN_CFLAGS) -c $(LCMGEN_C)/$*.c -o $@

# src/common/ (shared with navd) and src/smooth/ compile alike.
$(SMOOTH_DIR)/%.o: src/common/%.c $(SMOOTH_HDRS) $(LCMGEN_STAMP)
	@mkdir -p $(@D)
	$(CC) $(SMOOTH_CFLAGS) -c $< -o $@

$(SMOOTH_DIR)/%.o: src/smooth/%.c $(SMOOTH_HDRS) $(LCMGEN_STAMP)
	@mkdir -p $(@D)
	$(CC) $(SMOOTH_CFLAGS) -c $< -o $@

$(BUILD)/bin/aidnav-smooth: $(SMOOTH_OBJS) $(SMOOTH_LCMGEN_OBJS) $(BUILD)/libaidnav.a
	@mkdir -p $(@D)
	$(CC) -o $@ $(SMOOTH_OBJS) $(SMOOTH_LCMGEN_OBJS) $(BUILD)/libaidnav.a $(LCM_WHEEL_LDLIBS) -linih -lm

BINS += $(BUILD)/bin/aidnav-smooth

# Test helper: the reader + lcm-gen decoding, one line per event.
$(BUILD)/tests/aidnav-lcmdump: tests/c/lcmdump.c $(SMOOTH_DIR)/lcmlog.o $(SMOOTH_DIR)/smooth_decode.o $(SMOOTH_LCMGEN_OBJS)
	@mkdir -p $(@D)
	$(CC) $(SMOOTH_CFLAGS) $^ -o $@

# The same without the reader's fast path (lcmlog.c, LCMLOG_NO_FAST_PATH): the
# reference the tests compare the fast path with (issue 17).
$(BUILD)/tests/aidnav-lcmdump-ref: tests/c/lcmdump.c src/common/lcmlog.c src/common/lcmlog.h $(SMOOTH_DIR)/smooth_decode.o $(SMOOTH_LCMGEN_OBJS)
	@mkdir -p $(@D)
	$(CC) $(SMOOTH_CFLAGS) -DLCMLOG_NO_FAST_PATH tests/c/lcmdump.c src/common/lcmlog.c $(SMOOTH_DIR)/smooth_decode.o $(SMOOTH_LCMGEN_OBJS) -o $@

# C unit test of the reader (cmocka), with the sanitizers.
$(BUILD)/tests/test_lcmlog: tests/c/test_lcmlog.c src/common/lcmlog.c src/common/lcmlog.h
	@mkdir -p $(@D)
	$(CC) $(TEST_CFLAGS) $(SAN_FLAGS) -D_GNU_SOURCE -Isrc/common tests/c/test_lcmlog.c src/common/lcmlog.c -o $@ -lcmocka

# C unit test of aidnav-smooth's writer thread (smooth_pipe.c's smooth_wr_*)
# with the core store's caller I/O, with the sanitizers.
$(BUILD)/tests/test_smooth_pipe: tests/c/test_smooth_pipe.c src/smooth/smooth_pipe.c $(SMOOTH_HDRS) $(BUILD)/libaidnav-san.a
	@mkdir -p $(@D)
	$(CC) $(TEST_CFLAGS) $(SAN_FLAGS) -D_GNU_SOURCE -Isrc/common -Isrc/smooth tests/c/test_smooth_pipe.c src/smooth/smooth_pipe.c $(BUILD)/libaidnav-san.a -o $@ -lcmocka -lpthread -lm

.PHONY: test-smooth-pipe
test-smooth-pipe: $(BUILD)/tests/test_smooth_pipe
	@tests/run_suite.sh test-smooth-pipe $(BUILD)/tests/test_smooth_pipe

.PHONY: test-lcmlog test-utime-judge test-smooth bench-smooth
test-lcmlog: $(BUILD)/tests/test_lcmlog
	@tests/run_suite.sh test-lcmlog $(BUILD)/tests/test_lcmlog

# C unit test of the time-stamp judge shared by the merge and navd (cmocka),
# with the sanitizers (UBSan: the saturated utime arithmetic).
$(BUILD)/tests/test_utime_judge: tests/c/test_utime_judge.c src/common/utime_judge.c src/common/utime_judge.h
	@mkdir -p $(@D)
	$(CC) $(TEST_CFLAGS) $(SAN_FLAGS) -Isrc/common tests/c/test_utime_judge.c src/common/utime_judge.c -o $@ -lcmocka

test-utime-judge: $(BUILD)/tests/test_utime_judge
	@tests/run_suite.sh test-utime-judge $(BUILD)/tests/test_utime_judge

# The Python suite uses aidnav-sim for the fixture check and the bench mission,
# aidnav-navd for records to smooth (--records); every other input is written by the tests themselves.
test-smooth: $(BUILD)/bin/aidnav-smooth $(BUILD)/tests/aidnav-lcmdump $(BUILD)/tests/aidnav-lcmdump-ref $(BUILD)/bin/aidnav-sim $(BUILD)/bin/aidnav-navd $(LCMGEN_STAMP)
	@mkdir -p $(RESULTS)
	PYTHONPATH="$(PYTHONPATH_TOOLS):$(CURDIR)/tests/python" \
	AIDNAV_BIN="$(CURDIR)/$(BUILD)/bin" AIDNAV_LCMDUMP="$(CURDIR)/$(BUILD)/tests/aidnav-lcmdump" \
	AIDNAV_LCMDUMP_REF="$(CURDIR)/$(BUILD)/tests/aidnav-lcmdump-ref" \
	AIDNAV_LCM_BIN="$$($(PY) -c 'import lcm; print(lcm.LCM_BIN_DIR)' 2>/dev/null)" \
	$(PY) -m pytest -q tests/python/test_smooth.py tests/python/test_smooth_verdict.py tests/python/test_smooth_harden.py \
	    tests/python/test_exports.py tests/python/test_smooth_threads.py \
	    --junitxml=$(RESULTS)/test-smooth.xml

TEST_SUITES += test-lcmlog test-utime-judge test-smooth test-smooth-pipe

# Benchmark: 1-, 6- and 24-hour simulated missions (aidnav-sim, not
# committed) through aidnav-smooth, with its peers (cat, the liblcm read loop
# of mk/smoothbench.mk) in the same run; build/bench/smooth.json.
bench-smooth: $(BUILD)/bin/aidnav-smooth $(BUILD)/bin/aidnav-sim $(BUILD)/bench/maxrss
	@mkdir -p $(BUILD)/bench
	PYTHONPATH="$(PYTHONPATH_TOOLS)" \
	$(PY) tests/python/bench_smooth.py --bin $(BUILD)/bin --work $(BUILD)/bench/smooth-work \
	    --out $(BUILD)/bench/smooth.json --maxrss $(BUILD)/bench/maxrss --peer $(BUILD)/bench/lcm_read_peer

BENCHES += bench-smooth

# Regenerate the golden CSV of fixtures/mission-small (review the diff!).
.PHONY: smooth-golden
smooth-golden: $(BUILD)/bin/aidnav-smooth
	$(BUILD)/bin/aidnav-smooth fixtures/mission-small/vehicle.lcmlog fixtures/mission-small/vessel.lcmlog \
	    -o $(SMOOTH_DIR)/golden.lcmlog --csv fixtures/mission-small/smoothed.csv --quiet
	@git diff --stat -- fixtures/mission-small/smoothed.csv || true
HELP_LINES += "make~test-smooth~~~~~aidnav-smooth~tests~(round~trip,~corruption,~merge,~exports,~golden)"
HELP_LINES += "make~smooth-golden~~~regenerate~fixtures/mission-small/smoothed.csv~(review~the~diff)"
HELP_LINES += "make~bench-smooth~~~~1/6/24-hour~missions,~aidnav-smooth~vs~liblcm~read~and~cat:~build/bench/smooth.json"
