# Fuzzing in the tree (issue 11): C targets built with clang + libFuzzer
# (scripts/deps-apt.sh installs clang and libclang-rt-dev), Python targets with
# atheris (pinned in requirements.txt).  Harnesses and their invariants:
# tests/fuzz/*.c, tests/fuzz/*.py; seed corpora are made from fixtures/ at
# build time (tests/fuzz/make_seeds.py -> build/fuzz/corpus/<target>/);
# tests/fuzz/regress/<target>/ holds every crashing input found, and the
# suite test-fuzz-replay of `make test` replays regress + seeds once under
# ASan+UBSan, built with $(CC) and a plain main (no libFuzzer needed).
#
#   make fuzz                      every target FUZZ_SECONDS (600) seconds, one
#                                  after the other, niced; build/fuzz.json
#   make fuzz FUZZ_SECONDS=60 FUZZ_TARGETS="lcmlog navd"
#   make fuzz FUZZ_KEEP_GOING=1    libFuzzer -fork=1 -ignore_crashes=1: go on
#                                  past crashes (every one saved)
# New corpus entries go to build/fuzz/work/<target>/, crashes to
# build/fuzz/artifacts/<target>/, logs to build/fuzz/logs/.

FUZZ_DIR      := $(BUILD)/fuzz
FUZZ_CC       ?= clang
FUZZ_SECONDS  ?= 600
FUZZ_KEEP_GOING ?=
FUZZ_C_TARGETS  := lcmlog merge config navd
FUZZ_PY_TARGETS := serial can
FUZZ_TARGETS  ?= $(FUZZ_C_TARGETS) $(FUZZ_PY_TARGETS)
FUZZ_SEEDS_STAMP := $(FUZZ_DIR)/.seeds
FUZZ_INC      = -D_GNU_SOURCE -Ilib -Isrc/common -Isrc/navd -Itests/fuzz -I$(LCMGEN_C) -I$(LCM_WHEEL_INC) \
                -DFUZZ_SEEDS='"$(CURDIR)/$(FUZZ_DIR)/seeds"'
FUZZ_CFLAGS   = -std=gnu11 -O1 -g -fno-omit-frame-pointer \
                -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined $(FUZZ_INC)
FUZZ_REPLAY_CFLAGS = -std=gnu11 -O1 -g -Wall -Wextra $(SAN_FLAGS) $(FUZZ_INC)
FUZZ_LCMGEN_C = $(patsubst %,$(LCMGEN_C)/aidnav_%.c,attitude_t depth_t dvl_t heading_t position_fix_t)
FUZZ_HDRS     := tests/fuzz/fuzz_common.h $(wildcard src/*/*.h) $(wildcard lib/*.h)
# The sources each target links (beside its harness tests/fuzz/fuzz_<t>.c).
FUZZ_SRC_lcmlog := src/common/lcmlog.c
FUZZ_SRC_merge  := src/common/lcmlog.c src/common/smooth_merge.c src/common/smooth_decode.c src/common/utime_judge.c
FUZZ_SRC_config := src/common/smooth_config.c
FUZZ_SRC_navd   := src/common/lcmlog.c src/navd/navd_core.c src/common/smooth_decode.c src/common/smooth_merge.c src/common/utime_judge.c
FUZZ_LCMGEN_merge := yes
FUZZ_LCMGEN_navd  := yes
FUZZ_LIBS_config := -linih
FUZZ_CORE_config := yes
FUZZ_CORE_navd   := yes
FUZZ_MAXLEN_lcmlog := 65536
FUZZ_MAXLEN_merge  := 65536
FUZZ_MAXLEN_navd   := 65536
FUZZ_MAXLEN_config := 4096
FUZZ_MAXLEN_serial := 4096
FUZZ_MAXLEN_can    := 16384

# libFuzzer binaries (clang; the core compiled in, so instrumented too) and
# replay binaries ($(CC), ASan+UBSan, tests/fuzz/replay_main.c), one pair per
# C target.
# The core: C99, without _GNU_SOURCE (lib/ names a static finite()).
FUZZ_CORE_OBJS := $(patsubst lib/%.c,$(FUZZ_DIR)/core/%.o,$(CORE_SRCS))
$(FUZZ_DIR)/core/%.o: lib/%.c $(wildcard lib/*.h)
	@mkdir -p $(@D)
	$(FUZZ_CC) -std=c99 -O1 -g -fno-omit-frame-pointer -fsanitize=fuzzer-no-link,address,undefined \
	    -fno-sanitize-recover=undefined -Ilib -c $< -o $@

define FUZZ_C_RULES
$(FUZZ_DIR)/bin/fuzz-$(1): tests/fuzz/fuzz_$(1).c $(FUZZ_HDRS) $(LCMGEN_STAMP) $(FUZZ_SRC_$(1)) \
        $(if $(FUZZ_CORE_$(1)),$(FUZZ_CORE_OBJS))
	@mkdir -p $$(@D)
	$(FUZZ_CC) $$(FUZZ_CFLAGS) -o $$@ $$< $(FUZZ_SRC_$(1)) \
	    $(if $(FUZZ_LCMGEN_$(1)),$$(FUZZ_LCMGEN_C)) $(if $(FUZZ_CORE_$(1)),$(FUZZ_CORE_OBJS)) \
	    $(FUZZ_LIBS_$(1)) -lm
$(FUZZ_DIR)/replay/replay-$(1): tests/fuzz/fuzz_$(1).c tests/fuzz/replay_main.c $(FUZZ_HDRS) \
        $(LCMGEN_STAMP) $(FUZZ_SRC_$(1)) $(if $(FUZZ_CORE_$(1)),$(BUILD)/libaidnav-san.a)
	@mkdir -p $$(@D)
	$(CC) $$(FUZZ_REPLAY_CFLAGS) -o $$@ $$< tests/fuzz/replay_main.c $(FUZZ_SRC_$(1)) \
	    $(if $(FUZZ_LCMGEN_$(1)),$$(FUZZ_LCMGEN_C)) $(if $(FUZZ_CORE_$(1)),$(BUILD)/libaidnav-san.a) \
	    $(FUZZ_LIBS_$(1)) -lm
endef
$(foreach t,$(FUZZ_C_TARGETS),$(eval $(call FUZZ_C_RULES,$(t))))

# Seed corpora and the reader's seed log, from fixtures/.
$(FUZZ_SEEDS_STAMP): tests/fuzz/make_seeds.py $(wildcard fixtures/*/*) $(BUILD)/bin/aidnav-smooth \
        $(BUILD)/bin/aidnav-lcm2can $(LCMGEN_STAMP)
	@rm -rf $(FUZZ_DIR)/seeds $(FUZZ_DIR)/corpus
	PYTHONPATH="$(PYTHONPATH_TOOLS)" $(PY) tests/fuzz/make_seeds.py --out $(FUZZ_DIR) --bin $(BUILD)/bin
	@touch $@

FUZZ_PY_ENV = PYTHONPATH="$(PYTHONPATH_TOOLS):$(CURDIR)/tests/fuzz" FUZZ_DBC="$(CURDIR)/python/aidnav/can/aidnav_vehicle.dbc"

.PHONY: fuzz fuzz-build test-fuzz-replay
fuzz-build: $(patsubst %,$(FUZZ_DIR)/bin/fuzz-%,$(filter $(FUZZ_C_TARGETS),$(FUZZ_TARGETS))) $(FUZZ_SEEDS_STAMP)

# One target after the other (never two fuzzers at once), niced; every log
# is summarised into build/fuzz.json; exit 1 when any target crashed.
fuzz: fuzz-build $(LCMGEN_STAMP)
	@mkdir -p $(FUZZ_DIR)/logs; rc=0; \
	for t in $(FUZZ_TARGETS); do \
	  mkdir -p $(FUZZ_DIR)/work/$$t $(FUZZ_DIR)/artifacts/$$t; \
	  opts="-max_total_time=$(FUZZ_SECONDS) -print_final_stats=1 -artifact_prefix=$(FUZZ_DIR)/artifacts/$$t/ \
	        -max_len=$(or $(FUZZ_MAXLEN_$$t),4096) -timeout=25 -rss_limit_mb=4096 \
	        $(if $(FUZZ_KEEP_GOING),-fork=1 -ignore_crashes=1)"; \
	  case " $(FUZZ_PY_TARGETS) " in \
	    *" $$t "*) cmd="$(PY) tests/fuzz/fuzz_$$t.py";; \
	    *) cmd="$(FUZZ_DIR)/bin/fuzz-$$t";; esac; \
	  echo "fuzz: $$t for $(FUZZ_SECONDS) s (log $(FUZZ_DIR)/logs/$$t.log)"; \
	  $(FUZZ_PY_ENV) nice -n 19 $$cmd $$opts $(FUZZ_DIR)/work/$$t $(FUZZ_DIR)/corpus/$$t \
	      > $(FUZZ_DIR)/logs/$$t.log 2>&1 || rc=1; \
	  $(PY) tests/fuzz/fuzz_report.py --json $(BUILD)/fuzz.json --target $$t \
	      --log $(FUZZ_DIR)/logs/$$t.log --seconds $(FUZZ_SECONDS) \
	      --artifacts $(FUZZ_DIR)/artifacts/$$t || rc=1; \
	done; exit $$rc

# make test: the regression corpus and the seed corpus, once each, under
# ASan+UBSan; the Python targets in replay mode.
FUZZ_REPLAYS := $(patsubst %,$(FUZZ_DIR)/replay/replay-%,$(FUZZ_C_TARGETS))
test-fuzz-replay: $(FUZZ_REPLAYS) $(FUZZ_SEEDS_STAMP) $(LCMGEN_STAMP)
	@mkdir -p $(RESULTS); rc=0; tot_p=0; tot_f=0; \
	for t in $(FUZZ_C_TARGETS) $(FUZZ_PY_TARGETS); do \
	  case " $(FUZZ_PY_TARGETS) " in \
	    *" $$t "*) cmd="$(PY) tests/fuzz/fuzz_$$t.py --replay";; \
	    *) cmd="$(FUZZ_DIR)/replay/replay-$$t";; esac; \
	  dirs="$(FUZZ_DIR)/corpus/$$t"; [ -d tests/fuzz/regress/$$t ] && dirs="tests/fuzz/regress/$$t $$dirs"; \
	  out=$$($(FUZZ_PY_ENV) $$cmd $$dirs 2>&1); st=$$?; \
	  echo "$$out" | grep -E '^(FAIL|fuzz invariant|passed|.*ERROR: |.*runtime error)' | head -40; \
	  line=$$(echo "$$out" | grep -aoE '^passed [0-9]+ failed [0-9]+' | tail -1); \
	  p=$$(echo "$$line" | awk '{print $$2+0}'); f=$$(echo "$$line" | awk '{print $$4+0}'); \
	  if [ $$st -ne 0 ] && [ "$$f" -eq 0 ]; then f=1; fi; \
	  echo "test-fuzz-replay: $$t: $$p passed, $$f failed"; \
	  tot_p=$$((tot_p + p)); tot_f=$$((tot_f + f)); [ $$st -eq 0 ] || rc=1; \
	done; \
	echo "passed $$tot_p failed $$tot_f" > $(RESULTS)/test-fuzz-replay.txt; \
	echo "passed $$tot_p failed $$tot_f"; exit $$rc

TEST_SUITES += test-fuzz-replay
HELP_LINES += "make~fuzz~~~~~~~~~~~~libFuzzer/atheris~on~every~target,~FUZZ_SECONDS~(600)~each:~build/fuzz.json"
HELP_LINES += "make~fuzz-build~~~~~~the~fuzz~binaries~and~seed~corpora~(build/fuzz/)"
HELP_LINES += "make~test-fuzz-replay~replay~tests/fuzz/regress~and~the~seed~corpora~under~ASan+UBSan"
