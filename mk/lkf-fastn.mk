# lkf's unrolled path for n == LKF_FAST_N against its generic runtime-n path
# (lib/lkf.h, "Speed"): lib/lkf.c compiled a second time with LKF_FAST_N=0
# and the core flags, its global symbols renamed gen_*, linked with the
# library into tests/test_lkf_fastn.c.
$(BUILD)/tests/lkf_generic.o: lib/lkf.c $(CORE_HDRS)
	@mkdir -p $(@D)
	$(CC) $(CORE_CFLAGS) -DLKF_FAST_N=0 -c $< -o $@.tmp.o
	objcopy $$(nm --defined-only -g $@.tmp.o | awk '{printf " --redefine-sym %s=gen_%s", $$3, $$3}') $@.tmp.o $@
	@rm -f $@.tmp.o
$(BUILD)/tests/test_lkf_fastn: tests/test_lkf_fastn.c $(BUILD)/tests/lkf_generic.o $(BUILD)/libaidnav.a
	@mkdir -p $(@D)
	$(CC) $(TEST_CFLAGS) $< $(BUILD)/tests/lkf_generic.o $(BUILD)/libaidnav.a -lcmocka -lm -o $@

.PHONY: test-lkf-fastn
test-lkf-fastn: $(BUILD)/tests/test_lkf_fastn
	@tests/run_suite.sh test-lkf-fastn $(BUILD)/tests/test_lkf_fastn
TEST_SUITES += test-lkf-fastn
HELP_LINES += "make~test-lkf-fastn~~lkf:~unrolled~n=7~path~==~generic~path~(bit~for~bit)~and~==~textbook~RTS"
