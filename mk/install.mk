# make install / uninstall (issue 13): the core as the field installs a C
# library (as libccd, inih and liblcm do): headers under include/aidnav/,
# libaidnav.a and a soname'd libaidnav.so, aidnav.pc for pkg-config, and the
# C tools.  PREFIX (default /usr/local) and DESTDIR as usual; the installed
# tree holds no path into the checkout (tests/python/test_install.py checks).
#
#   make install PREFIX=/opt/aidnav DESTDIR=/tmp/stage
#   cc app.c $(pkg-config --cflags --libs aidnav)
#
# The library is built with the core's flags (CORE_CFLAGS: on an x86-64-v3
# build host the installed library needs AVX2 + FMA; `make CORE_ARCH=` for a
# baseline build).
#
# The Python package (pyproject.toml: aidnav-sim, aidnav-report, ...) goes
# into a venv of its own, PY_VENV = PREFIX/lib/aidnav/venv, made with the
# system python3 and pinned by requirements.txt (as constraints), its console
# scripts linked into PREFIX/bin; with a virtualenv active (VIRTUAL_ENV) it is
# pip-installed into that one instead and nothing is linked.  The wheel is
# built once under build/wheel by `pip wheel` (build isolation: setuptools and
# the lcm wheel whose lcm-gen writes the LCM types, setup.py).  With DESTDIR
# the venv is made in the staging tree and its scripts' #! lines and
# pyvenv.cfg are rewritten to the final PREFIX (no .pyc: they would name the
# staging path).

PREFIX      ?= /usr/local
DESTDIR     ?=
AIDNAV_VERSION := 0.2.0
AIDNAV_SOVERSION := 0
INCLUDEDIR  = $(PREFIX)/include
LIBDIR      = $(PREFIX)/lib
BINDIR      = $(PREFIX)/bin
PKGCONFIGDIR = $(LIBDIR)/pkgconfig

CORE_PUBLIC_HDRS := lib/aidnav.h lib/lkf.h lib/nav7.h lib/aidnav_store_mem.h lib/aidnav_store_file.h
SO_NAME  := libaidnav.so.$(AIDNAV_SOVERSION)
SO_FILE  := libaidnav.so.$(AIDNAV_VERSION)
PIC_OBJS := $(patsubst lib/%.c,$(BUILD)/core-pic/%.o,$(CORE_SRCS))
INSTALL_TOOLS := aidnav-smooth aidnav-navd aidnav-verify
PYTHON3     ?= python3
ifdef VIRTUAL_ENV
PY_VENV     ?= $(VIRTUAL_ENV)
PY_VENV_OWN := no
else
PY_VENV     ?= $(PREFIX)/lib/aidnav/venv
PY_VENV_OWN := yes
endif
PY_SCRIPTS  := $(shell sed -n 's/^\(aidnav-[a-z0-9-]*\)[[:space:]]*=[[:space:]]*"[A-Za-z0-9_.]*:run"/\1/p' pyproject.toml)
# The wheel carries the binding's extension (aidnav._core, src/binding/):
# its name has this Python's platform tag, so the rule's target is a stamp.
PY_WHEEL    := $(BUILD)/wheel/.built
PY_PKG_SRCS := $(shell find python -name '*.py' -o -name '*.dbc') $(LCM_TYPES) pyproject.toml setup.py README.md \
               $(BINDING_SRCS)

$(PY_WHEEL): $(PY_PKG_SRCS) $(VENV)/.stamp
	@rm -rf $(BUILD)/wheel $(BUILD)/pybuild; mkdir -p $(BUILD)/wheel   # pybuild: setuptools reuses its objects whatever the flags
	$(PY) -m pip wheel --disable-pip-version-check -q --no-deps -w $(BUILD)/wheel .
	@ls $(BUILD)/wheel/aidnav-$(AIDNAV_VERSION)-*.whl >/dev/null 2>&1 || { echo "pip wheel did not make $(BUILD)/wheel/aidnav-$(AIDNAV_VERSION)-*.whl (version in pyproject.toml = AIDNAV_VERSION?)" >&2; exit 1; }
	@touch $@
wheel: $(PY_WHEEL)
.PHONY: wheel
# requirements.txt as pip constraints (which take no extras).
$(BUILD)/wheel/constraints.txt: requirements.txt $(PY_WHEEL)
	sed 's/\[[^]]*\]//' requirements.txt > $@

$(BUILD)/core-pic/%.o: lib/%.c $(CORE_HDRS)
	@mkdir -p $(@D)
	$(CC) $(CORE_CFLAGS) -fPIC -c $< -o $@

$(BUILD)/$(SO_FILE): $(PIC_OBJS)
	$(CC) -shared -Wl,-soname,$(SO_NAME) -Wl,--no-undefined -o $@ $^ -lm

# aidnav.pc names PREFIX, so it is written by the install itself (a file
# under build/ would keep the PREFIX of the first install).
define AIDNAV_PC
prefix=$(PREFIX)
exec_prefix=$${prefix}
libdir=$${exec_prefix}/lib
includedir=$${prefix}/include

Name: aidnav
Description: aided-navigation filter and RTS smoother for underwater vehicles (C99 core)
Version: $(AIDNAV_VERSION)
Cflags: -I$${includedir}
Libs: -L$${libdir} -laidnav
Libs.private: -lm
endef
export AIDNAV_PC

.PHONY: install uninstall
install: $(BUILD)/libaidnav.a $(BUILD)/$(SO_FILE) \
         $(addprefix $(BUILD)/bin/,$(INSTALL_TOOLS)) $(PY_WHEEL) $(BUILD)/wheel/constraints.txt
	install -d $(DESTDIR)$(INCLUDEDIR)/aidnav $(DESTDIR)$(LIBDIR) $(DESTDIR)$(PKGCONFIGDIR) \
	    $(DESTDIR)$(BINDIR)
	install -m 644 $(CORE_PUBLIC_HDRS) $(DESTDIR)$(INCLUDEDIR)/aidnav/
	install -m 644 $(BUILD)/libaidnav.a $(DESTDIR)$(LIBDIR)/
	install -m 755 $(BUILD)/$(SO_FILE) $(DESTDIR)$(LIBDIR)/
	ln -sf $(SO_FILE) $(DESTDIR)$(LIBDIR)/$(SO_NAME)
	ln -sf $(SO_NAME) $(DESTDIR)$(LIBDIR)/libaidnav.so
	printf '%s\n' "$$AIDNAV_PC" > $(DESTDIR)$(PKGCONFIGDIR)/aidnav.pc
	install -m 755 $(addprefix $(BUILD)/bin/,$(INSTALL_TOOLS)) $(DESTDIR)$(BINDIR)/
ifeq ($(PY_VENV_OWN),yes)
	rm -rf $(DESTDIR)$(PY_VENV)
	$(PYTHON3) -m venv $(DESTDIR)$(PY_VENV)
	$(DESTDIR)$(PY_VENV)/bin/pip install --disable-pip-version-check -q $(if $(DESTDIR),--no-compile) \
	    -c $(BUILD)/wheel/constraints.txt --find-links $(BUILD)/wheel aidnav==$(AIDNAV_VERSION)
	$(if $(DESTDIR),grep -rlIF '$(DESTDIR)' $(DESTDIR)$(PY_VENV)/bin $(DESTDIR)$(PY_VENV)/pyvenv.cfg \
	    | xargs -r sed -i 's#$(DESTDIR)##g')
	$(if $(DESTDIR),find $(DESTDIR)$(PY_VENV) -name __pycache__ -type d -prune -exec rm -rf {} +)
	for s in $(PY_SCRIPTS); do ln -sfr $(DESTDIR)$(PY_VENV)/bin/$$s $(DESTDIR)$(BINDIR)/$$s; done
else
	$(PY_VENV)/bin/pip install --disable-pip-version-check -q --force-reinstall --no-deps \
	    --find-links $(BUILD)/wheel aidnav==$(AIDNAV_VERSION)
	$(PY_VENV)/bin/pip install --disable-pip-version-check -q -c $(BUILD)/wheel/constraints.txt \
	    --find-links $(BUILD)/wheel aidnav==$(AIDNAV_VERSION)
endif

uninstall:
	rm -f $(addprefix $(DESTDIR)$(INCLUDEDIR)/aidnav/,$(notdir $(CORE_PUBLIC_HDRS)))
	-rmdir $(DESTDIR)$(INCLUDEDIR)/aidnav
	rm -f $(DESTDIR)$(LIBDIR)/libaidnav.a $(DESTDIR)$(LIBDIR)/$(SO_FILE) \
	    $(DESTDIR)$(LIBDIR)/$(SO_NAME) $(DESTDIR)$(LIBDIR)/libaidnav.so \
	    $(DESTDIR)$(PKGCONFIGDIR)/aidnav.pc
	rm -f $(addprefix $(DESTDIR)$(BINDIR)/,$(INSTALL_TOOLS))
ifeq ($(PY_VENV_OWN),yes)
	rm -f $(addprefix $(DESTDIR)$(BINDIR)/,$(PY_SCRIPTS))
	rm -rf $(DESTDIR)$(PY_VENV)
	-rmdir $(DESTDIR)$(PREFIX)/lib/aidnav
else
	$(PY_VENV)/bin/pip uninstall --disable-pip-version-check -q -y aidnav
endif

# The test: install into a temporary DESTDIR, build a program against it
# with pkg-config only, run it (static and shared), run the installed tools.
.PHONY: test-install
test-install: $(addprefix $(BUILD)/bin/,$(INSTALL_TOOLS)) $(LCMGEN_STAMP) $(PY_WHEEL)
	@mkdir -p $(RESULTS)
	PYTHONPATH="$(PYTHONPATH_TOOLS):$(CURDIR)/tests/python" \
	AIDNAV_ROOT="$(CURDIR)" \
	$(PY) -m pytest -q tests/python/test_install.py --junitxml=$(RESULTS)/test-install.xml

TEST_SUITES += test-install
HELP_LINES += "make~install~~~~~~~~~headers,~libaidnav.a/.so,~aidnav.pc,~C~tools,~Python~package~(venv)~into~DESTDIR/PREFIX"
HELP_LINES += "make~wheel~~~~~~~~~~~the~Python~package~as~a~wheel~(build/wheel/)"
HELP_LINES += "make~uninstall~~~~~~~remove~what~make~install~put~there"
HELP_LINES += "make~test-install~~~~install~into~a~temporary~DESTDIR,~build~and~run~against~it~with~pkg-config"
