# The C99 core: build/libaidnav.a (strict flags, no heap, no I/O but the file
# backend's own translation unit), the no-heap check and the Cortex-M build.
CORE_SRCS := lib/lkf.c lib/nav7.c lib/aidnav.c lib/aidnav_trig.c lib/aidnav_store_mem.c lib/aidnav_store_file.c
CORE_HDRS := $(wildcard lib/*.h)
CORE_OBJS := $(patsubst lib/%.c,$(BUILD)/core/%.o,$(CORE_SRCS))
# The embedded build leaves out the file backend (stdio).
CROSS_SRCS := lib/lkf.c lib/nav7.c lib/aidnav.c lib/aidnav_trig.c lib/aidnav_store_mem.c

$(BUILD)/core/%.o: lib/%.c $(CORE_HDRS)
	@mkdir -p $(@D)
	$(CC) $(CORE_CFLAGS) -c $< -o $@

$(BUILD)/libaidnav.a: $(CORE_OBJS)
	rm -f $@; $(AR) rcs $@ $^

# Same sources with AddressSanitizer + UBSan, for the sanitizer test runs.
$(BUILD)/core-san/%.o: lib/%.c $(CORE_HDRS)
	@mkdir -p $(@D)
	$(CC) -std=c99 -O1 -g $(SAN_FLAGS) -c $< -o $@
$(BUILD)/libaidnav-san.a: $(patsubst lib/%.c,$(BUILD)/core-san/%.o,$(CORE_SRCS))
	rm -f $@; $(AR) rcs $@ $^

.PHONY: check-nomalloc cross
check-nomalloc: $(BUILD)/libaidnav.a
	@if nm -u $< | grep -E '\b(malloc|calloc|realloc|free|aligned_alloc|posix_memalign|alloca)\b'; then \
	  echo "check-nomalloc: FAIL: the core archive references the heap"; exit 1; \
	else echo "check-nomalloc: ok, $< references no heap function"; fi

CROSS_CC := arm-none-eabi-gcc
CROSS_FLAGS := -mcpu=cortex-m7 -mfpu=fpv5-d16 -mfloat-abi=hard -mthumb -Os \
               -ffunction-sections -fdata-sections -fstack-usage $(CORE_WARN)
cross: deps
	@rm -rf $(BUILD)/cross; mkdir -p $(BUILD)/cross
	@for s in $(CROSS_SRCS); do \
	  $(CROSS_CC) $(CROSS_FLAGS) -c $$s -o $(BUILD)/cross/$$(basename $${s%.c}).o || exit 1; \
	done
	@arm-none-eabi-ar rcs $(BUILD)/cross/libaidnav-m7.a $(BUILD)/cross/*.o
	@bash scripts/cross-report.sh $(BUILD)/cross

HELP_LINES += "make~check-nomalloc~~fail~if~build/libaidnav.a~references~malloc/calloc/realloc/free"
HELP_LINES += "make~cross~~~~~~~~~~~Cortex-M7~build~of~the~core:~text/data/bss,~worst~stack~frame"

# C unit tests of the core, plain and under ASan + UBSan.
CORE_TESTS := test_lkf test_nav test_carry test_trig
$(BUILD)/tests/%: tests/%.c tests/testmission.h $(BUILD)/libaidnav.a
	@mkdir -p $(@D)
	$(CC) $(TEST_CFLAGS) -Itests $< $(BUILD)/libaidnav.a -lcmocka -lm -o $@
$(BUILD)/tests-san/%: tests/%.c tests/testmission.h $(BUILD)/libaidnav-san.a
	@mkdir -p $(@D)
	$(CC) $(TEST_CFLAGS) $(SAN_FLAGS) -Itests $< $(BUILD)/libaidnav-san.a -lcmocka -lm -o $@

.PHONY: test-core test-core-san
test-core: $(addprefix $(BUILD)/tests/,$(CORE_TESTS)) check-nomalloc
	@rc=0; for t in $(CORE_TESTS); do $(BUILD)/tests/$$t || rc=1; done 2>&1 | tee $(BUILD)/test-core.log; \
	  bash tests/run_suite.sh test-core cat $(BUILD)/test-core.log >/dev/null; \
	  ! grep -q "FAILED" $(BUILD)/test-core.log
test-core-san: $(addprefix $(BUILD)/tests-san/,$(CORE_TESTS))
	@for t in $(CORE_TESTS); do ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 $(BUILD)/tests-san/$$t; done 2>&1 | tee $(BUILD)/test-core-san.log; \
	  bash tests/run_suite.sh test-core-san cat $(BUILD)/test-core-san.log >/dev/null; \
	  ! grep -qE "FAILED|runtime error|ERROR: AddressSanitizer" $(BUILD)/test-core-san.log
TEST_SUITES += test-core test-core-san
HELP_LINES += "make~test-core~~~~~~~C~unit~tests~of~the~core~(test-core-san:~under~ASan+UBSan)"
