# The C99 core: build/libaidnav.a (strict flags, no heap, no I/O but the file
# backend's own translation unit), the no-heap check and the Cortex-M build.
CORE_SRCS := lib/lkf.c lib/nav7.c lib/aidnav.c lib/aidnav_store_mem.c lib/aidnav_store_file.c
CORE_HDRS := $(wildcard lib/*.h)
CORE_OBJS := $(patsubst lib/%.c,$(BUILD)/core/%.o,$(CORE_SRCS))
# The embedded build leaves out the file backend (stdio).
CROSS_SRCS := lib/lkf.c lib/nav7.c lib/aidnav.c lib/aidnav_store_mem.c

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
	@bash tools/cross-report.sh $(BUILD)/cross

HELP_LINES += "make~check-nomalloc~~fail~if~build/libaidnav.a~references~malloc/calloc/realloc/free"
HELP_LINES += "make~cross~~~~~~~~~~~Cortex-M7~build~of~the~core:~text/data/bss,~worst~stack~frame"
