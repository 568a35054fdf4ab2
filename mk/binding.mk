# The Python binding of the core (issue 15): the cffi extension aidnav._core
# (src/binding/build_ffi.py: lib/ compiled with $(CORE_CFLAGS) + -fPIC
# -fno-semantic-interposition, src/common/smooth_config.c, src/binding/binding.c)
# built into build/pyext/aidnav/, a portion of the package `aidnav` found by
# pkgutil.extend_path (PYTHONPATH_TOOLS and the .venv's .pth name build/pyext).
# The Python side is python/aidnav/binding.py.

PYEXT_DIR    := $(BUILD)/pyext
PYEXT_STAMP  := $(PYEXT_DIR)/.stamp
BINDING_SRCS := src/binding/binding.c src/binding/binding.h src/binding/build_ffi.py \
                $(wildcard lib/*.c lib/*.h) src/common/smooth_config.c src/common/smooth.h \
                src/common/lcmlog.h src/common/smooth_decode.h src/common/utime_judge.h

$(PYEXT_STAMP): $(BINDING_SRCS) $(VENV)/.stamp
	@rm -rf $(PYEXT_DIR); mkdir -p $(PYEXT_DIR)
	AIDNAV_CORE_CFLAGS='$(CORE_CFLAGS)' $(PY) src/binding/build_ffi.py $(PYEXT_DIR)
	@touch $@

all: $(PYEXT_STAMP)
pyext: $(PYEXT_STAMP)
.PHONY: pyext

# Tests: the binding against aidnav-smooth (bit for bit), the batch against
# the per-sample path, the log-likelihood against numpy, errors, P0
# asymmetry, and the header examples compiled and run (against libaidnav.a).
TEST_SUITES += test-binding
test-binding: $(PYEXT_STAMP) $(BUILD)/bin/aidnav-smooth $(BUILD)/libaidnav.a $(LCMGEN_STAMP)
	@mkdir -p $(RESULTS)
	PYTHONPATH="$(PYTHONPATH_TOOLS):$(CURDIR)/tests/python" AIDNAV_BIN="$(CURDIR)/$(BUILD)/bin" \
	AIDNAV_LIBAIDNAV="$(CURDIR)/$(BUILD)/libaidnav.a" CC="$(CC)" \
	    $(PY) -m pytest -q tests/python/test_binding.py --junitxml=$(RESULTS)/test-binding.xml
.PHONY: test-binding
HELP_LINES += "make~test-binding~~~~the~Python~binding:~bit-identical~to~aidnav-smooth,~batch,~log-likelihood,~header~examples"

# Benchmark: 1e6 epochs of the core benchmark's problem through run_batch
# against bench_core's rate; build/bench/binding.json (the ratio first).
BENCHES += bench-binding
bench-binding: $(PYEXT_STAMP) $(BENCH_DIR)/bench_core
	@mkdir -p $(BUILD)/bench
	PYTHONPATH="$(PYTHONPATH_TOOLS)" $(PY) tests/python/bench_binding.py \
	    --bench-core $(BENCH_DIR)/bench_core --work $(BUILD)/bench/binding-work --out $(BUILD)/bench/binding.json
.PHONY: bench-binding
HELP_LINES += "make~bench-binding~~~1e6~epochs~through~aidnav.run_batch~vs~bench_core:~build/bench/binding.json"
