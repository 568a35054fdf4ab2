# The core on an emulated Cortex-M7 (issue 14): its C tests, a bit-identity
# check against the host, a benchmark and examples/onboard-m7, all built with
# make cross's flags and run under qemu-system-arm -M mps2-an500 with
# semihosting (newlib + librdimon).  docs/ONBOARD.md.
M7_DIR    := $(BUILD)/m7
M7_ARCH   := -mcpu=cortex-m7 -mfpu=fpv5-d16 -mfloat-abi=hard -mthumb
# The core: make cross's flags (-Os, strict -Werror set) and the stated FP
# contract (no contraction; -std=c99 implies it already, said explicitly).
M7_CORE_FLAGS ?= $(CROSS_FLAGS) -ffp-contract=off -g
# Tests, runtime, programs: warnings on, -O1 like the host's tests.
M7_CFLAGS := -std=c11 -O1 -g $(M7_ARCH) -ffunction-sections -fdata-sections -Wall -Wextra -Wformat=2 \
             -Itests/m7/include -Itests/m7 -Ilib -Itests
M7_LDFLAGS := $(M7_ARCH) --specs=rdimon.specs -nostartfiles -T tests/m7/mps2-an500.ld -Wl,--gc-sections
M7_RT     := $(M7_DIR)/rt/m7_board.o $(M7_DIR)/rt/cmocka_m7.o
M7_QEMU_TIMEOUT ?= 600

$(M7_DIR)/core/%.o: lib/%.c $(CORE_HDRS)
	@mkdir -p $(@D)
	$(CROSS_CC) $(M7_CORE_FLAGS) -c $< -o $@
$(M7_DIR)/core-O2/%.o: lib/%.c $(CORE_HDRS)
	@mkdir -p $(@D)
	$(CROSS_CC) $(subst -Os,-O2,$(M7_CORE_FLAGS)) -c $< -o $@
$(M7_DIR)/libaidnav-m7.a: $(patsubst lib/%.c,$(M7_DIR)/core/%.o,$(CORE_SRCS))
	rm -f $@; arm-none-eabi-ar rcs $@ $^
$(M7_DIR)/libaidnav-m7-O2.a: $(patsubst lib/%.c,$(M7_DIR)/core-O2/%.o,$(CORE_SRCS))
	rm -f $@; arm-none-eabi-ar rcs $@ $^
$(M7_DIR)/rt/%.o: tests/m7/%.c tests/m7/m7_board.h tests/m7/include/cmocka.h
	@mkdir -p $(@D)
	$(CROSS_CC) $(M7_CFLAGS) -c $< -o $@
$(M7_DIR)/obj/%.o: tests/%.c tests/testmission.h tests/m7/include/cmocka.h
	@mkdir -p $(@D)
	$(CROSS_CC) $(M7_CFLAGS) -DMAXREC=16001 -c $< -o $@
$(M7_DIR)/lkf_generic.o: lib/lkf.c $(CORE_HDRS)
	@mkdir -p $(@D)
	$(CROSS_CC) $(M7_CORE_FLAGS) -DLKF_FAST_N=0 -c $< -o $@.tmp.o
	arm-none-eabi-objcopy $$(arm-none-eabi-nm --defined-only -g $@.tmp.o | awk '{printf " --redefine-sym %s=gen_%s", $$3, $$3}') $@.tmp.o $@
	@rm -f $@.tmp.o $(M7_DIR)/lkf_generic.su

# The three C test programs of the core, unchanged, against the cmocka shim.
$(M7_DIR)/test_lkf.elf $(M7_DIR)/test_nav.elf: $(M7_DIR)/%.elf: $(M7_DIR)/obj/%.o $(M7_RT) $(M7_DIR)/libaidnav-m7.a tests/m7/mps2-an500.ld
	$(CROSS_CC) $(M7_LDFLAGS) -Wl,-Map=$@.map $< $(M7_RT) $(M7_DIR)/libaidnav-m7.a -lm -o $@
$(M7_DIR)/test_lkf_fastn.elf: $(M7_DIR)/obj/test_lkf_fastn.o $(M7_DIR)/lkf_generic.o $(M7_RT) $(M7_DIR)/libaidnav-m7.a tests/m7/mps2-an500.ld
	$(CROSS_CC) $(M7_LDFLAGS) -Wl,-Map=$@.map $< $(M7_DIR)/lkf_generic.o $(M7_RT) $(M7_DIR)/libaidnav-m7.a -lm -o $@
# Harness self-checks: each must end the way its name says.
M7_SELF := 1:busfault:fault 2:udf:fault 3:overflow:overflow 4:hang:hang 5:assert:fail
M7_SELF_busfault := 1
M7_SELF_udf := 2
M7_SELF_overflow := 3
M7_SELF_hang := 4
M7_SELF_assert := 5
$(M7_DIR)/self-%.elf: tests/m7/selfcheck.c $(M7_RT) tests/m7/mps2-an500.ld
	@mkdir -p $(@D)
	$(CROSS_CC) $(M7_CFLAGS) -DM7_SELFCHECK=$(M7_SELF_$*) $< $(M7_LDFLAGS) $(M7_RT) -o $@

M7_TESTS := test_lkf test_nav test_lkf_fastn
M7_SPECS := $(foreach t,$(M7_TESTS),$(t):$(M7_DIR)/$(t).elf:tests:$(M7_QEMU_TIMEOUT)) \
            $(foreach s,$(M7_SELF),self-$(word 2,$(subst :, ,$(s))):$(M7_DIR)/self-$(word 2,$(subst :, ,$(s))).elf:$(word 3,$(subst :, ,$(s))):$(if $(filter hang,$(word 3,$(subst :, ,$(s)))),5,30))
M7_ELFS := $(foreach s,$(M7_SPECS),$(word 2,$(subst :, ,$(s))))

.PHONY: test-m7 m7-build
m7-build: $(M7_ELFS)
test-m7: deps m7-build
	@rm -rf $(M7_DIR)/results; mkdir -p $(M7_DIR)/results
	@bash tests/run_suite.sh test-m7 bash -c 'tests/m7/run_m7.sh $(M7_DIR)/results $(M7_SPECS); tests/m7/tally.sh $(M7_DIR)/results'
TEST_SUITES += test-m7
HELP_LINES += "make~test-m7~~~~~~~~~the~core's~C~tests,~bit-identity~and~examples/onboard-m7~on~QEMU~Cortex-M7~(mps2-an500)"
