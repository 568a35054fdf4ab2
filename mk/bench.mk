# The core benchmark (issue 2): tests/bench/*; `make bench-core` writes
# build/bench/core.json.  Peers are compiled with the core's arch flags.
BENCH_DIR := $(BUILD)/bench
BENCH_CFLAGS := -std=c11 -O2 $(CORE_ARCH) -Ilib

$(BENCH_DIR)/bench_kernel: tests/bench/bench_kernel.c $(BUILD)/libaidnav.a
	@mkdir -p $(@D)
	$(CC) $(BENCH_CFLAGS) $< $(BUILD)/libaidnav.a -lm -o $@
$(BENCH_DIR)/bench_core: tests/bench/bench_core.c $(BUILD)/libaidnav.a
	@mkdir -p $(@D)
	$(CC) $(BENCH_CFLAGS) $< $(BUILD)/libaidnav.a -lm -o $@
$(BENCH_DIR)/bench_eigen_kernel: tests/bench/bench_eigen_kernel.cpp $(BUILD)/libaidnav.a
	@mkdir -p $(@D)
	$(CXX) -std=c++17 -O2 -DNDEBUG $(CORE_ARCH) $(EIGEN_INC) -Ilib $< $(BUILD)/libaidnav.a -lm -o $@

.PHONY: bench-core
bench-core: deps $(BENCH_DIR)/bench_kernel $(BENCH_DIR)/bench_core $(BENCH_DIR)/bench_eigen_kernel $(BENCH_DIR)/bench_eigen
	$(PY) tests/bench/run_core_bench.py --bin $(BENCH_DIR) --python $(PY) --out $(BENCH_DIR)/core.json
BENCHES += bench-core
HELP_LINES += "make~bench-core~~~~~~core~vs~Eigen~and~filterpy,~storage,~RSS,~callgrind:~build/bench/core.json"

# A small launcher that reports a command's own peak RSS (see the source).
$(BENCH_DIR)/maxrss: tests/bench/maxrss.c
	@mkdir -p $(@D)
	$(CC) -std=c11 -O2 -Wall -Wextra $< -o $@
