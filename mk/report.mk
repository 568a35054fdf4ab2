# aidnav-report (the paper's Figs 4-7, error plots, summary.json/.md),
# aidnav-montecarlo (consistency over seeds) and `make demo` (issue 4, parts 2-4).
# python/aidnav/report/cli.py, python/aidnav/report/montecarlo.py, python/aidnav/report/navlog.py;
# tests in tests/python/test_report.py.
PY_TOOLS += report montecarlo

REPORT_BINS := $(BUILD)/bin/aidnav-report $(BUILD)/bin/aidnav-montecarlo \
               $(BUILD)/bin/aidnav-sim $(BUILD)/bin/aidnav-smooth

TEST_SUITES += test-report
.PHONY: test-report
test-report: $(LCMGEN_STAMP) $(REPORT_BINS)
	@mkdir -p $(RESULTS)
	PYTHONPATH="$(PYTHONPATH_TOOLS)" AIDNAV_BIN="$(CURDIR)/$(BUILD)/bin" \
	    $(PY) -m pytest -q -p no:cacheprovider --junitxml=$(RESULTS)/test-report.xml tests/python/test_report.py
HELP_LINES += "make~test-report~~~~~aidnav-report~and~aidnav-montecarlo~tests~and~the~acceptance~figures"

# The demo: the paper's run (seed 1), smoothed, reported; prints the summary
# table and the figures' paths.  Everything under build/demo/.
DEMO_DIR  := $(BUILD)/demo
DEMO_SEED ?= 1
demo: deps all
	@mkdir -p $(DEMO_DIR)
	@echo "== simulating the paper's run (aidnav-sim --scenario paper --seed $(DEMO_SEED))"
	$(BUILD)/bin/aidnav-sim --scenario paper --seed $(DEMO_SEED) -o $(DEMO_DIR)/mission.lcmlog \
	    --vessel-log $(DEMO_DIR)/vessel.lcmlog --quiet
	@echo "== smoothing (aidnav-smooth)"
	$(BUILD)/bin/aidnav-smooth $(DEMO_DIR)/mission.lcmlog $(DEMO_DIR)/vessel.lcmlog \
	    -o $(DEMO_DIR)/nav.lcmlog --csv $(DEMO_DIR)/smoothed.csv --quiet
	@echo "== reporting (aidnav-report)"
	$(BUILD)/bin/aidnav-report $(DEMO_DIR)/mission.lcmlog $(DEMO_DIR)/vessel.lcmlog $(DEMO_DIR)/nav.lcmlog \
	    --out $(DEMO_DIR)/report --title "paper run, seed $(DEMO_SEED)" --quiet
	@echo
	@cat $(DEMO_DIR)/report/summary.md | sed -e '/^!\[/d'
	@echo
	@echo "figures:"
	@for f in $(DEMO_DIR)/report/*.png; do echo "  $(CURDIR)/$$f"; done
	@echo "summary: $(CURDIR)/$(DEMO_DIR)/report/summary.json"

# Monte Carlo of the paper run (not part of make test; the suite runs a smaller one).
.PHONY: montecarlo
montecarlo: $(REPORT_BINS)
	$(BUILD)/bin/aidnav-montecarlo --scenario paper --runs 100 --out $(BUILD)/montecarlo/paper
HELP_LINES += "make~montecarlo~~~~~~100~seeds~of~the~paper~run:~consistency~table~and~plot~(build/montecarlo/paper)"

# Refresh the README's figure from the demo (docs/img/demo-heading.png; review the diff).
.PHONY: demo-figure
demo-figure: demo
	@mkdir -p docs/img
	cp $(DEMO_DIR)/report/fig6_heading.png docs/img/demo-heading.png
HELP_LINES += "make~demo-figure~~~~~copy~the~demo's~heading~figure~to~docs/img/demo-heading.png~(README)"
