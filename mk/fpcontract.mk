# The core's floating-point contract (issue 14; docs/MODEL.md "Floating-point
# contract") and the core's C tests on each of its other build variants.
#
# CORE_FP (Makefile; default fast) is the core's -ffp-contract.  `make
# CORE_FP=off ...` builds build/libaidnav.a, the .so and everything linked with
# them without FMA contraction: the form whose results equal the Cortex-M7's
# (make cross compiles -std=c99, where GCC's default is off).  The core's
# objects depend on a stamp of CORE_CFLAGS, so changing CORE_FP, CORE_ARCH or
# CORE_CFLAGS rebuilds them instead of linking stale ones.
#
# test-core-variants: the core's C tests (tests/test_carry.c among them: the
# float rounding residue is carried, issue 14) against the variants of the
# core that test-core (build/libaidnav.a, which the tools and the benchmarks
# link) and test-core-san (the ASan/UBSan objects) do not run:
#   fpoff  the core flags with -ffp-contract=off (build/libaidnav-fpoff.a)
#   pic    the objects of the installed libaidnav.so (mk/install.mk)
# The Cortex-M7 build runs them under QEMU (make test-m7).
CORE_FLAGS_STAMP := $(BUILD)/.core-cflags
.PHONY: core-flags-check
core-flags-check:
	@mkdir -p $(BUILD); printf '%s\n' '$(CORE_CFLAGS)' | cmp -s - $(CORE_FLAGS_STAMP) 2>/dev/null || \
	  printf '%s\n' '$(CORE_CFLAGS)' > $(CORE_FLAGS_STAMP)
$(CORE_FLAGS_STAMP): core-flags-check
CORE_PIC_OBJS := $(patsubst lib/%.c,$(BUILD)/core-pic/%.o,$(CORE_SRCS))
$(CORE_OBJS) $(CORE_PIC_OBJS) $(BUILD)/tests/lkf_generic.o: $(CORE_FLAGS_STAMP)

CORE_FPOFF_CFLAGS = $(filter-out -ffp-contract=%,$(CORE_CFLAGS)) -ffp-contract=off
CORE_FPOFF_OBJS := $(patsubst lib/%.c,$(BUILD)/core-fpoff/%.o,$(CORE_SRCS))
$(BUILD)/core-fpoff/%.o: lib/%.c $(CORE_HDRS) $(CORE_FLAGS_STAMP)
	@mkdir -p $(@D)
	$(CC) $(CORE_FPOFF_CFLAGS) -c $< -o $@
$(BUILD)/libaidnav-fpoff.a: $(CORE_FPOFF_OBJS)
	rm -f $@; $(AR) rcs $@ $^

$(BUILD)/tests-fpoff/%: tests/%.c tests/testmission.h $(BUILD)/libaidnav-fpoff.a
	@mkdir -p $(@D)
	$(CC) $(TEST_CFLAGS) -Itests $< $(BUILD)/libaidnav-fpoff.a -lcmocka -lm -o $@
$(BUILD)/tests-pic/%: tests/%.c tests/testmission.h $(CORE_PIC_OBJS)
	@mkdir -p $(@D)
	$(CC) $(TEST_CFLAGS) -Itests $< $(CORE_PIC_OBJS) -lcmocka -lm -o $@

CORE_VARIANT_TESTS := $(foreach v,fpoff pic,$(addprefix $(BUILD)/tests-$(v)/,$(CORE_TESTS)))
.PHONY: test-core-variants
test-core-variants: $(CORE_VARIANT_TESTS)
	@for t in $(CORE_VARIANT_TESTS); do echo "== $$t"; $$t || echo "$$t: FAILED, exit status $$?"; done 2>&1 \
	  | tee $(BUILD)/test-core-variants.log; \
	  bash tests/run_suite.sh test-core-variants cat $(BUILD)/test-core-variants.log >/dev/null; \
	  ! grep -q "FAILED" $(BUILD)/test-core-variants.log
TEST_SUITES += test-core-variants
HELP_LINES += "make~test-core-variants~the~core's~C~tests~on~its~-ffp-contract=off~and~.so~(PIC)~builds"
HELP_LINES += "make~CORE_FP=off~~~~~the~core~without~FMA~contraction~(the~Cortex-M7's~contract,~docs/MODEL.md)"
