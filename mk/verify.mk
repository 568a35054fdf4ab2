# aidnav-verify: truth-free verification, the paper's Table 3 and swath
# coverage/overlap with libccd (issue 12).  src/verify/*.c; links the
# project's log reader and decoders (src/common: lcmlog, smooth_decode),
# the lcm-gen C types, inih and Debian's libccd (double precision).
# Tests: tests/python/test_verify.py (+ the libccd oracle helper
# tests/c/verify_ccdcheck.c); bench: tests/python/bench_verify.py.

VERIFY_DIR    := $(BUILD)/verify
VERIFY_CFLAGS  = $(TOOL_CFLAGS) -D_GNU_SOURCE -Isrc/common -Isrc/verify -I$(LCMGEN_C) -I$(LCM_WHEEL_INC)
VERIFY_SRCS   := aidnav_verify verify_io verify_geo verify_ccd verify_cover verify_table3 verify_report
VERIFY_OBJS   := $(patsubst %,$(VERIFY_DIR)/%.o,$(VERIFY_SRCS))
VERIFY_COMMON := $(SMOOTH_DIR)/lcmlog.o $(SMOOTH_DIR)/smooth_decode.o \
                 $(patsubst %,$(SMOOTH_DIR)/lcmgen/aidnav_%.o,attitude_t depth_t dvl_t heading_t nav_t position_fix_t)
VERIFY_HDRS   := $(wildcard src/verify/*.h) src/common/lcmlog.h src/common/smooth_decode.h

$(VERIFY_DIR)/%.o: src/verify/%.c $(VERIFY_HDRS) $(LCMGEN_STAMP)
	@mkdir -p $(@D)
	$(CC) $(VERIFY_CFLAGS) -c $< -o $@

$(BUILD)/bin/aidnav-verify: $(VERIFY_OBJS) $(VERIFY_COMMON)
	@mkdir -p $(@D)
	$(CC) -o $@ $^ -linih -lccd -lm

BINS += $(BUILD)/bin/aidnav-verify

# Test helper: libccd's answers (through verify_ccd.c) for polygon pairs on stdin.
$(BUILD)/tests/verify-ccdcheck: tests/c/verify_ccdcheck.c $(VERIFY_DIR)/verify_ccd.o
	@mkdir -p $(@D)
	$(CC) $(VERIFY_CFLAGS) $^ -o $@ -lccd -lm

# The figure (matplotlib): aidnav-verify-figure DIR.
PY_TOOLS += verify-figure
# Table 3 pooled over simulated surveys: aidnav-verify-montecarlo.
PY_TOOLS += verify-montecarlo

.PHONY: test-verify bench-verify
test-verify: $(BUILD)/bin/aidnav-verify $(BUILD)/tests/verify-ccdcheck $(BUILD)/bin/aidnav-sim \
             $(BUILD)/bin/aidnav-smooth $(BUILD)/bin/aidnav-verify-figure $(BUILD)/bin/aidnav-verify-montecarlo \
             $(LCMGEN_STAMP)
	@mkdir -p $(RESULTS)
	PYTHONPATH="$(PYTHONPATH_TOOLS):$(CURDIR)/tests/python" AIDNAV_BIN="$(CURDIR)/$(BUILD)/bin" \
	AIDNAV_CCDCHECK="$(CURDIR)/$(BUILD)/tests/verify-ccdcheck" \
	    $(PY) -m pytest -q tests/python/test_verify.py --junitxml=$(RESULTS)/test-verify.xml
TEST_SUITES += test-verify

# Coverage/overlap of a 1-hour and a 24-hour survey (86 400 one-second
# segments): build/bench/verify.json.
bench-verify: $(BUILD)/bin/aidnav-verify $(BUILD)/bin/aidnav-sim $(BUILD)/bin/aidnav-smooth
	@mkdir -p $(BUILD)/bench
	PYTHONPATH="$(PYTHONPATH_TOOLS)" $(PY) tests/python/bench_verify.py --bin $(BUILD)/bin \
	    --work $(BUILD)/bench/verify-work --out $(BUILD)/bench/verify.json
BENCHES += bench-verify
# Table 3 over seeds 1-20 of the 4-h survey (issue 12's 20-seed acceptance; test-verify runs it too).
.PHONY: verify-montecarlo
verify-montecarlo: $(BUILD)/bin/aidnav-verify $(BUILD)/bin/aidnav-sim $(BUILD)/bin/aidnav-smooth \
                   $(BUILD)/bin/aidnav-verify-montecarlo
	$(BUILD)/bin/aidnav-verify-montecarlo --runs 20 --out $(BUILD)/montecarlo/verify
HELP_LINES += "make~verify-montecarlo~Table~3~over~20~simulated~surveys~(build/montecarlo/verify)"
HELP_LINES += "make~test-verify~~~~~aidnav-verify~tests~(libccd~vs~shapely,~association,~bad~input,~survey)"
HELP_LINES += "make~bench-verify~~~~coverage/overlap~1~h~vs~24~h:~build/bench/verify.json"
