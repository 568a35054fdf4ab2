# aidnav-smooth's speed (issue 17; read after mk/smooth.mk, whose variables
# it uses).
# The shared sources are in src/common/.
SPEED_COMMON := src/common
#
# The peer of aidnav-smooth in bench-smooth: a plain liblcm read loop with
# the lcm-gen C decoders (tests/bench/lcm_read_peer.c), built like a user's
# program would be (-O2, the static liblcm of the pinned wheel).
$(BUILD)/bench/lcm_read_peer: tests/bench/lcm_read_peer.c $(SMOOTH_LCMGEN_OBJS) $(LCMGEN_STAMP)
	@mkdir -p $(@D)
	$(CC) $(TOOL_CFLAGS) -I$(LCMGEN_C) -I$(LCM_WHEEL_INC) $< $(SMOOTH_LCMGEN_OBJS) \
	    $(LCM_WHEEL_LDLIBS) -o $@

bench-smooth: $(BUILD)/bench/lcm_read_peer

# The direct decoder of the input messages against the lcm-gen decoders
# (cmocka, with the sanitizers).
$(BUILD)/tests/test_smooth_decode: tests/c/test_smooth_decode.c $(SPEED_COMMON)/smooth_decode.c \
    $(SPEED_COMMON)/smooth_decode.h $(LCMGEN_STAMP)
	@mkdir -p $(@D)
	$(CC) $(TEST_CFLAGS) $(SAN_FLAGS) -I$(SPEED_COMMON) -I$(LCMGEN_C) -I$(LCM_WHEEL_INC) tests/c/test_smooth_decode.c \
	    $(SPEED_COMMON)/smooth_decode.c $(patsubst %,$(LCMGEN_C)/aidnav_%.c,attitude_t depth_t dvl_t heading_t position_fix_t) \
	    -o $@ -lcmocka

.PHONY: test-smooth-decode
test-smooth-decode: $(BUILD)/tests/test_smooth_decode
	@tests/run_suite.sh test-smooth-decode $(BUILD)/tests/test_smooth_decode

TEST_SUITES += test-smooth-decode
HELP_LINES += "make~test-smooth-decode~the~direct~input~decoder~against~lcm-gen's"

# The merge's reorder buffer (in-order run + heap) against a sort (cmocka,
# with the sanitizers).
SPEED_ORDER_SRCS := $(patsubst %,$(SPEED_COMMON)/%.c,smooth_merge smooth_decode lcmlog utime_judge)
$(BUILD)/tests/test_smooth_order: tests/c/test_smooth_order.c $(SPEED_ORDER_SRCS) $(SMOOTH_HDRS) $(LCMGEN_STAMP)
	@mkdir -p $(@D)
	$(CC) $(TEST_CFLAGS) $(SAN_FLAGS) -D_GNU_SOURCE -I$(SPEED_COMMON) -I$(LCMGEN_C) -I$(LCM_WHEEL_INC) \
	    tests/c/test_smooth_order.c $(SPEED_ORDER_SRCS) $(patsubst %,$(LCMGEN_C)/aidnav_%.c,attitude_t depth_t dvl_t heading_t position_fix_t) \
	    -o $@ -lcmocka -lm

.PHONY: test-smooth-order
test-smooth-order: $(BUILD)/tests/test_smooth_order
	@tests/run_suite.sh test-smooth-order $(BUILD)/tests/test_smooth_order

TEST_SUITES += test-smooth-order
HELP_LINES += "make~test-smooth-order~the~merge's~reorder~buffer~against~a~sort"

# The direct encoder of the output message (aidnav.nav_t) against lcm-gen's
# (cmocka, with the sanitizers).
$(BUILD)/tests/test_smooth_encode: tests/c/test_smooth_encode.c src/smooth/smooth_encode.c \
    src/smooth/smooth_encode.h $(LCMGEN_STAMP)
	@mkdir -p $(@D)
	$(CC) $(TEST_CFLAGS) $(SAN_FLAGS) -Isrc/smooth -I$(LCMGEN_C) -I$(LCM_WHEEL_INC) tests/c/test_smooth_encode.c \
	    src/smooth/smooth_encode.c $(LCMGEN_C)/aidnav_nav_t.c -o $@ -lcmocka -lm

.PHONY: test-smooth-encode
test-smooth-encode: $(BUILD)/tests/test_smooth_encode
	@tests/run_suite.sh test-smooth-encode $(BUILD)/tests/test_smooth_encode

TEST_SUITES += test-smooth-encode
HELP_LINES += "make~test-smooth-encode~the~direct~nav_t~encoder~against~lcm-gen's"
