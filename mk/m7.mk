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
# seconds of QEMU CPU time per program (a hang is detected after this)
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
$(M7_DIR)/obj/%.o: tests/%.c tests/testmission.h tests/m7/include/cmocka.h $(CORE_HDRS)
	@mkdir -p $(@D)
	$(CROSS_CC) $(M7_CFLAGS) -DMAXREC=16001 -c $< -o $@
$(M7_DIR)/lkf_generic.o: lib/lkf.c $(CORE_HDRS)
	@mkdir -p $(@D)
	$(CROSS_CC) $(M7_CORE_FLAGS) -DLKF_FAST_N=0 -c $< -o $@.tmp.o
	arm-none-eabi-objcopy $$(arm-none-eabi-nm --defined-only -g $@.tmp.o | awk '{printf " --redefine-sym %s=gen_%s", $$3, $$3}') $@.tmp.o $@
	@rm -f $@.tmp.o $@.tmp.su

# The three C test programs of the core, unchanged, against the cmocka shim.
$(M7_DIR)/test_lkf.elf $(M7_DIR)/test_nav.elf $(M7_DIR)/test_carry.elf: $(M7_DIR)/%.elf: $(M7_DIR)/obj/%.o $(M7_RT) $(M7_DIR)/libaidnav-m7.a tests/m7/mps2-an500.ld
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

# Bit-identity (docs/ONBOARD.md): the same program (tests/m7/ident.c) on the
# M7 and on the host, the host's core built with its own CORE_CFLAGS but the
# stated FP contract (-ffp-contract=off instead of fast), on samples the host
# writes (tests/m7/ident_gen.c); tests/m7/ident_compare.py compares.
M7_IDENT := $(M7_DIR)/ident
M7_HOST_CORE_CFLAGS := $(filter-out -ffp-contract=%,$(CORE_CFLAGS)) -ffp-contract=off
M7_IDENT_SRCS := $(filter-out lib/aidnav_store_file.c,$(CORE_SRCS))
$(M7_DIR)/host-core/%.o: lib/%.c $(CORE_HDRS)
	@mkdir -p $(@D)
	$(CC) $(M7_HOST_CORE_CFLAGS) -c $< -o $@
$(M7_DIR)/ident_gen: tests/m7/ident_gen.c tests/m7/ident_samples.h tests/testmission.h $(CORE_HDRS)
	@mkdir -p $(@D)
	$(CC) $(TEST_CFLAGS) -Itests -Itests/m7 $< -lm -o $@
$(M7_DIR)/ident-host: tests/m7/ident.c tests/m7/ident_samples.h $(patsubst lib/%.c,$(M7_DIR)/host-core/%.o,$(M7_IDENT_SRCS))
	$(CC) $(TEST_CFLAGS) -Itests/m7 $< $(patsubst lib/%.c,$(M7_DIR)/host-core/%.o,$(M7_IDENT_SRCS)) -lm -o $@
$(M7_DIR)/obj/ident.o: tests/m7/ident.c tests/m7/ident_samples.h $(CORE_HDRS)
	@mkdir -p $(@D)
	$(CROSS_CC) $(M7_CFLAGS) -DIDENT_DIR='"$(M7_IDENT)"' -DIDENT_TAG='"m7"' -c $< -o $@
$(M7_DIR)/ident.elf: $(M7_DIR)/obj/ident.o $(M7_RT) $(M7_DIR)/libaidnav-m7.a tests/m7/mps2-an500.ld
	$(CROSS_CC) $(M7_LDFLAGS) $< $(M7_RT) $(M7_DIR)/libaidnav-m7.a -lm -o $@
$(M7_IDENT)/.samples: $(M7_DIR)/ident_gen
	@mkdir -p $(@D)
	$< $(@D) && touch $@
$(M7_IDENT)/.host: $(M7_DIR)/ident-host $(M7_IDENT)/.samples
	$< $(@D) host && touch $@
# The same on the host with lkf.c's scalar kernels (VL = 1, -DLKF_NO_VECTOR:
# the code the M7 runs): a check of them in seconds, without QEMU.
$(M7_DIR)/host-scalar/%.o: lib/%.c $(CORE_HDRS)
	@mkdir -p $(@D)
	$(CC) $(M7_HOST_CORE_CFLAGS) -DLKF_NO_VECTOR -c $< -o $@
$(M7_DIR)/ident-host-scalar: tests/m7/ident.c tests/m7/ident_samples.h $(patsubst lib/%.c,$(M7_DIR)/host-scalar/%.o,$(M7_IDENT_SRCS))
	$(CC) $(TEST_CFLAGS) -Itests/m7 $< $(patsubst lib/%.c,$(M7_DIR)/host-scalar/%.o,$(M7_IDENT_SRCS)) -lm -o $@
$(M7_IDENT)/.scalar: $(M7_DIR)/ident-host-scalar $(M7_IDENT)/.samples
	$< $(@D) scalar && touch $@
M7_MISSIONS := paper paths

M7_TESTS := test_lkf test_nav test_lkf_fastn test_carry
M7_SPECS := $(foreach t,$(M7_TESTS),$(t):$(M7_DIR)/$(t).elf:tests:$(M7_QEMU_TIMEOUT)) \
            $(foreach s,$(M7_SELF),self-$(word 2,$(subst :, ,$(s))):$(M7_DIR)/self-$(word 2,$(subst :, ,$(s))).elf:$(word 3,$(subst :, ,$(s))):$(if $(filter hang,$(word 3,$(subst :, ,$(s)))),5,30))
M7_SPECS += ident:$(M7_DIR)/ident.elf:run:$(M7_QEMU_TIMEOUT)
M7_ELFS := $(foreach s,$(M7_SPECS),$(word 2,$(subst :, ,$(s))))

.PHONY: test-m7 m7-build
m7-build: $(M7_ELFS) $(M7_IDENT)/.host $(M7_IDENT)/.scalar
test-m7: deps m7-build
	@rm -rf $(M7_DIR)/results $(M7_IDENT)/m7-*; mkdir -p $(M7_DIR)/results
	@bash tests/run_suite.sh test-m7 bash -c 'tests/m7/run_m7.sh $(M7_DIR)/results $(M7_SPECS); \
	  $(PY) tests/m7/ident_compare.py $(M7_IDENT) $(M7_DIR)/results/ident-compare.res $(M7_MISSIONS); \
	  $(PY) tests/m7/ident_compare.py --tag=scalar $(M7_IDENT) $(M7_DIR)/results/ident-scalar.res $(M7_MISSIONS); \
	  tests/m7/tally.sh $(M7_DIR)/results'
TEST_SUITES += test-m7
HELP_LINES += "make~test-m7~~~~~~~~~the~core's~C~tests,~bit-identity~and~examples/onboard-m7~on~QEMU~Cortex-M7~(mps2-an500)"

# make bench-m7: instructions per call (qemu -icount), painted stack per API
# call, text/data/bss, for the -Os (make cross's) and an -O2 build of the core.
$(M7_DIR)/obj/bench_m7.o: tests/m7/bench_m7.c tests/m7/ident_samples.h tests/m7/m7_board.h $(CORE_HDRS)
	@mkdir -p $(@D)
	$(CROSS_CC) $(M7_CFLAGS) -DIDENT_DIR='"$(M7_IDENT)"' -c $< -o $@
$(M7_DIR)/bench_m7.elf: $(M7_DIR)/obj/bench_m7.o $(M7_RT) $(M7_DIR)/libaidnav-m7.a tests/m7/mps2-an500.ld
	$(CROSS_CC) $(M7_LDFLAGS) $< $(M7_RT) $(M7_DIR)/libaidnav-m7.a -lm -o $@
$(M7_DIR)/bench_m7-O2.elf: $(M7_DIR)/obj/bench_m7.o $(M7_RT) $(M7_DIR)/libaidnav-m7-O2.a tests/m7/mps2-an500.ld
	$(CROSS_CC) $(M7_LDFLAGS) $< $(M7_RT) $(M7_DIR)/libaidnav-m7-O2.a -lm -o $@
# the embedded part of the core only (no file backend), like make cross
$(M7_DIR)/libaidnav-m7-cross.a: $(patsubst lib/%.c,$(M7_DIR)/core/%.o,$(CROSS_SRCS))
	rm -f $@; arm-none-eabi-ar rcs $@ $^
$(M7_DIR)/libaidnav-m7-cross-O2.a: $(patsubst lib/%.c,$(M7_DIR)/core-O2/%.o,$(CROSS_SRCS))
	rm -f $@; arm-none-eabi-ar rcs $@ $^

.PHONY: bench-m7
bench-m7: deps $(M7_DIR)/bench_m7.elf $(M7_DIR)/bench_m7-O2.elf $(M7_IDENT)/.samples \
          $(M7_DIR)/libaidnav-m7-cross.a $(M7_DIR)/libaidnav-m7-cross-O2.a
	@mkdir -p $(M7_DIR)/su-Os $(M7_DIR)/su-O2
	@cp $(patsubst lib/%.c,$(M7_DIR)/core/%.su,$(CROSS_SRCS)) $(M7_DIR)/su-Os/
	@cp $(patsubst lib/%.c,$(M7_DIR)/core-O2/%.su,$(CROSS_SRCS)) $(M7_DIR)/su-O2/
	$(PY) tests/m7/bench_m7.py --elf-os $(M7_DIR)/bench_m7.elf --elf-o2 $(M7_DIR)/bench_m7-O2.elf \
	  --lib-os $(M7_DIR)/libaidnav-m7-cross.a --lib-o2 $(M7_DIR)/libaidnav-m7-cross-O2.a \
	  --su-dir $(M7_DIR)/su-Os --su-dir-o2 $(M7_DIR)/su-O2 --out $(BENCH_DIR)/m7.json
BENCHES += bench-m7
HELP_LINES += "make~bench-m7~~~~~~~~Cortex-M7~(QEMU~-icount):~instructions~per~step/record,~painted~stack,~size:~build/bench/m7.json"

# examples/onboard-m7: the integration example, built with the core's strict
# flags by make cross and run under QEMU by test-m7 (it checks itself).
M7_EX_SRCS := examples/onboard-m7/onboard.c examples/onboard-m7/sensors_sim.c
M7_EX_OBJS := $(patsubst examples/onboard-m7/%.c,$(M7_DIR)/onboard-m7/%.o,$(M7_EX_SRCS))
$(M7_DIR)/onboard-m7/%.o: examples/onboard-m7/%.c $(wildcard examples/onboard-m7/*.h) $(CORE_HDRS)
	@mkdir -p $(@D)
	$(CROSS_CC) $(CROSS_FLAGS) -g -Ilib -Iexamples/onboard-m7 -c $< -o $@
$(M7_DIR)/onboard-m7.elf: $(M7_EX_OBJS) $(M7_DIR)/rt/m7_board.o $(M7_DIR)/libaidnav-m7-cross.a tests/m7/mps2-an500.ld
	$(CROSS_CC) $(M7_LDFLAGS) -Wl,-Map=$@.map $(M7_EX_OBJS) $(M7_DIR)/rt/m7_board.o $(M7_DIR)/libaidnav-m7-cross.a -lm -o $@
	arm-none-eabi-size $@
cross: $(M7_DIR)/onboard-m7.elf
M7_SPECS += onboard-m7:$(M7_DIR)/onboard-m7.elf:run:$(M7_QEMU_TIMEOUT)
m7-build: $(M7_DIR)/onboard-m7.elf
