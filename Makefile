# aidnav — top-level build. `make help` lists the targets.
#
# Layers: lib/ (C99 core, strict flags, no heap, no I/O) -> tools/ -> tests/.
# Every module adds itself through a fragment in mk/*.mk, which appends to
# TEST_SUITES (targets that run one test suite and leave its counts in
# build/test-results/), BINS (programs under build/bin), BENCHES and HELP_LINES.

SHELL      := /bin/bash
BUILD      := build
VENV       := .venv
PY         := $(CURDIR)/$(VENV)/bin/python
RESULTS    := $(BUILD)/test-results
CC         ?= cc
CXX        ?= c++
AR         ?= ar

# The core is compiled with stricter flags than anything else (STYLE.md).
CORE_WARN  := -std=c99 -pedantic -Wall -Wextra -Wconversion -Wshadow \
              -Wdouble-promotion -Wstrict-prototypes -Wmissing-prototypes \
              -Wcast-qual -Wundef -Wpointer-arith -Werror
# On x86-64 hosts with AVX2 + FMA the core's padded 8-wide row loops
# vectorise (x86-64-v3, which valgrind also runs), scheduled for the build
# host (-mtune: no other instructions, bit-identical results; about 3 %
# faster here); elsewhere the baseline.  The benchmark peers get the same.
CORE_ARCH ?= $(shell grep -qw avx2 /proc/cpuinfo 2>/dev/null && grep -qw fma /proc/cpuinfo 2>/dev/null && \
               $(CC) -march=x86-64-v3 -mtune=native -E -x c /dev/null >/dev/null 2>&1 && echo -march=x86-64-v3 -mtune=native)
# The hot loops are written as explicit row vectors (lib/lkf.c); GCC's loop
# vectoriser only adds peeling to the short runtime-bound loops, so it is off.
# Debug information names sources relative to the checkout (no path into the
# checkout in what make install installs: tests/python/test_install.py).
PREFIX_MAP := -ffile-prefix-map=$(CURDIR)=.
# FP contract (docs/MODEL.md): fast lets GCC fuse a*b+c into an FMA where the
# target has one (x86-64-v3 here); `make CORE_FP=off` keeps every product
# rounded, as the Cortex-M7 build does (mk/fpcontract.mk).  GCC's SLP
# vectorizer stays on: its one wrong-code case in the core (12.2 folds a
# vector float round trip away) is guarded in lib/aidnav.c step_commit and
# tested on every variant by tests/test_carry.c (issue 14).
CORE_FP ?= fast
CORE_CFLAGS ?= -O3 $(CORE_ARCH) -ffp-contract=$(CORE_FP) -fno-tree-loop-vectorize -g $(PREFIX_MAP) $(CORE_WARN)
# Tests, tools and generated code: warnings on, not -pedantic.
TEST_CFLAGS ?= -std=c11 -O1 -g -Wall -Wextra -Ilib
TOOL_CFLAGS ?= -std=c11 -O2 -g $(PREFIX_MAP) -Wall -Wextra -Ilib
SAN_FLAGS  := -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined

TEST_SUITES :=
BINS        :=
BENCHES     :=
HELP_LINES  :=

.PHONY: all deps test bench demo help clean
all: $(BUILD)/libaidnav.a

include $(sort $(wildcard mk/*.mk))

all: $(BINS)

help:
	@echo "aidnav make targets:"
	@echo "  make deps            install what is missing (Debian packages, pinned .venv)"
	@echo "  make                 build build/libaidnav.a and the tools under build/bin"
	@echo "  make test            every C, C++ and Python test; ends with 'N passed, N failed'"
	@echo "  make bench           benchmarks; tables on stdout, JSON under build/bench/"
	@echo "  make demo            simulate the paper's run, smooth it, report"
	@echo "  make clean           remove build/"
	@for l in $(HELP_LINES); do echo "  $$l" | tr '~' ' '; done

# `make deps`: Debian packages (only the missing ones) and the project .venv.
deps: $(BUILD)/.deps-apt $(VENV)/.stamp $(VENV)/.checkout-pth
$(BUILD)/.deps-apt: scripts/deps-apt.sh
	@mkdir -p $(BUILD)
	bash scripts/deps-apt.sh
	@touch $@
$(VENV)/.stamp: requirements.txt
	test -x $(VENV)/bin/python || python3 -m venv $(VENV)
	$(VENV)/bin/pip install --disable-pip-version-check -q -r requirements.txt
	@touch $@
# The checkout's package is importable in the project .venv as `aidnav` (its
# sources, the lcm-gen types and the binding's extension under build/), as an
# editable install would make it, without installing anything: a .pth file.
# A .venv that is a symbolic link belongs to another checkout (a git worktree
# sharing it): its .pth is that checkout's and is left alone (the tests set
# PYTHONPATH to their own tree).
$(VENV)/.checkout-pth: $(VENV)/.stamp Makefile
	@if [ -L "$(VENV)" ]; then \
	  echo "make deps: $(VENV) is a link to another checkout's venv: its aidnav-checkout.pth is left as it is"; \
	else \
	  site=$$($(VENV)/bin/python -c 'import sysconfig; print(sysconfig.get_path("purelib"))') && \
	  printf '%s\n' "$(CURDIR)/python" "$(CURDIR)/$(BUILD)/lcmgen/python" "$(CURDIR)/$(BUILD)/pyext" > "$$site/aidnav-checkout.pth" && \
	  touch $@; \
	fi

# Each suite leaves build/test-results/<name>.txt ("passed N failed M") or a
# JUnit XML; a suite that crashed before writing counts as one failure.
test: deps
	@rm -rf $(RESULTS); mkdir -p $(RESULTS)
	@for s in $(TEST_SUITES); do \
	  $(MAKE) --no-print-directory $$s || echo "suite $$s: exited non-zero" >> $(RESULTS)/_crashed.log; \
	done
	@$(PY) tests/summarize.py $(RESULTS)

bench: deps $(BENCHES)

clean:
	rm -rf $(BUILD)

# Launchers for the Python tools declared in the fragments (PY_TOOLS).
PY_BINS := $(foreach t,$(PY_TOOLS),$(BUILD)/bin/aidnav-$(t))
all: $(PY_BINS)
