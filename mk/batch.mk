# aidnav-batch (issue 16): missions reprocessed as Dask tasks, and the Dask
# engine aidnav-montecarlo shares (python/aidnav/batch/; docs/BATCH.md).
# Tests in tests/python/test_batch.py; the benchmark in tests/python/bench_batch.py.
PY_TOOLS += batch

BATCH_BINS := $(BUILD)/bin/aidnav-batch $(BUILD)/bin/aidnav-sim $(BUILD)/bin/aidnav-smooth \
              $(BUILD)/bin/aidnav-montecarlo $(BUILD)/bin/aidnav-report

TEST_SUITES += test-batch
.PHONY: test-batch
test-batch: $(LCMGEN_STAMP) $(BATCH_BINS)
	@mkdir -p $(RESULTS)
	PYTHONPATH="$(PYTHONPATH_TOOLS):$(CURDIR)/tests/python" AIDNAV_BIN="$(CURDIR)/$(BUILD)/bin" \
	    $(PY) -m pytest -q -p no:cacheprovider --junitxml=$(RESULTS)/test-batch.xml tests/python/test_batch.py
HELP_LINES += "make~test-batch~~~~~~aidnav-batch~on~a~2-worker~LocalCluster~and~a~separate~dask~scheduler/worker"

# Monte Carlo seeds of `paper` on 1 and 2 local workers, and the same runs
# by hand (aidnav-sim + aidnav-smooth): speed-up and overhead per task.
# (BENCH_BATCH_DURATION=S: shorter missions than paper's 1600 s)
BENCH_BATCH_SEEDS ?= 100
BENCH_BATCH_DURATION ?=
BENCHES += bench-batch
.PHONY: bench-batch
bench-batch: $(LCMGEN_STAMP) $(BATCH_BINS)
	@mkdir -p $(BUILD)/bench
	PYTHONPATH="$(PYTHONPATH_TOOLS)" AIDNAV_BIN="$(CURDIR)/$(BUILD)/bin" \
	    $(PY) tests/python/bench_batch.py --seeds $(BENCH_BATCH_SEEDS) \
	    $(if $(BENCH_BATCH_DURATION),--duration $(BENCH_BATCH_DURATION)) --bin $(CURDIR)/$(BUILD)/bin \
	    --out $(BUILD)/bench/batch.json
HELP_LINES += "make~bench-batch~~~~~Monte~Carlo~seeds~on~1~and~2~Dask~workers~vs~the~tools~by~hand~(build/bench/batch.json)"
