# The peers of aidnav-smooth in bench-smooth (issue 17; read after
# mk/smooth.mk, whose variables it uses): a plain liblcm read loop with the
# lcm-gen C decoders (tests/bench/lcm_read_peer.c), built like a user's
# program would be (-O2, the static liblcm of the pinned wheel).
$(BUILD)/bench/lcm_read_peer: tests/bench/lcm_read_peer.c $(SMOOTH_LCMGEN_OBJS) $(LCMGEN_STAMP)
	@mkdir -p $(@D)
	$(CC) $(TOOL_CFLAGS) -I$(LCMGEN_C) -I$(LCM_WHEEL_INC) $< $(SMOOTH_LCMGEN_OBJS) \
	    $(LCM_WHEEL_LDLIBS) -o $@

bench-smooth: $(BUILD)/bench/lcm_read_peer
