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
# baseline build).  The Python tools are not installed yet: they become a
# pip-installable package with the folder layout of issue 13.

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
INSTALL_TOOLS := aidnav-smooth aidnav-navd

$(BUILD)/core-pic/%.o: lib/%.c $(CORE_HDRS)
	@mkdir -p $(@D)
	$(CC) $(CORE_CFLAGS) -fPIC -c $< -o $@

$(BUILD)/$(SO_FILE): $(PIC_OBJS)
	$(CC) -shared -Wl,-soname,$(SO_NAME) -Wl,--no-undefined -o $@ $^ -lm

$(BUILD)/aidnav.pc: mk/install.mk
	@printf '%s\n' 'prefix=$(PREFIX)' 'exec_prefix=$${prefix}' 'libdir=$${exec_prefix}/lib' \
	    'includedir=$${prefix}/include' '' 'Name: aidnav' \
	    'Description: aided-navigation filter and RTS smoother for underwater vehicles (C99 core)' \
	    'Version: $(AIDNAV_VERSION)' 'Cflags: -I$${includedir}' \
	    'Libs: -L$${libdir} -laidnav' 'Libs.private: -lm' > $@

.PHONY: install uninstall
install: $(BUILD)/libaidnav.a $(BUILD)/$(SO_FILE) $(BUILD)/aidnav.pc \
         $(addprefix $(BUILD)/bin/,$(INSTALL_TOOLS))
	install -d $(DESTDIR)$(INCLUDEDIR)/aidnav $(DESTDIR)$(LIBDIR) $(DESTDIR)$(PKGCONFIGDIR) \
	    $(DESTDIR)$(BINDIR)
	install -m 644 $(CORE_PUBLIC_HDRS) $(DESTDIR)$(INCLUDEDIR)/aidnav/
	install -m 644 $(BUILD)/libaidnav.a $(DESTDIR)$(LIBDIR)/
	install -m 755 $(BUILD)/$(SO_FILE) $(DESTDIR)$(LIBDIR)/
	ln -sf $(SO_FILE) $(DESTDIR)$(LIBDIR)/$(SO_NAME)
	ln -sf $(SO_NAME) $(DESTDIR)$(LIBDIR)/libaidnav.so
	install -m 644 $(BUILD)/aidnav.pc $(DESTDIR)$(PKGCONFIGDIR)/
	install -m 755 $(addprefix $(BUILD)/bin/,$(INSTALL_TOOLS)) $(DESTDIR)$(BINDIR)/

uninstall:
	rm -f $(addprefix $(DESTDIR)$(INCLUDEDIR)/aidnav/,$(notdir $(CORE_PUBLIC_HDRS)))
	-rmdir $(DESTDIR)$(INCLUDEDIR)/aidnav
	rm -f $(DESTDIR)$(LIBDIR)/libaidnav.a $(DESTDIR)$(LIBDIR)/$(SO_FILE) \
	    $(DESTDIR)$(LIBDIR)/$(SO_NAME) $(DESTDIR)$(LIBDIR)/libaidnav.so \
	    $(DESTDIR)$(PKGCONFIGDIR)/aidnav.pc
	rm -f $(addprefix $(DESTDIR)$(BINDIR)/,$(INSTALL_TOOLS))

# The test: install into a temporary DESTDIR, build a program against it
# with pkg-config only, run it (static and shared), run the installed tools.
.PHONY: test-install
test-install: $(BUILD)/bin/aidnav-smooth $(BUILD)/bin/aidnav-navd $(LCMGEN_STAMP)
	@mkdir -p $(RESULTS)
	PYTHONPATH="$(PYTHONPATH_TOOLS):$(CURDIR)/tests/python" \
	AIDNAV_ROOT="$(CURDIR)" \
	$(PY) -m pytest -q tests/python/test_install.py --junitxml=$(RESULTS)/test-install.xml

TEST_SUITES += test-install
HELP_LINES += "make~install~~~~~~~~~headers,~libaidnav.a/.so,~aidnav.pc,~C~tools~into~DESTDIR/PREFIX~(default~/usr/local)"
HELP_LINES += "make~uninstall~~~~~~~remove~what~make~install~put~there"
HELP_LINES += "make~test-install~~~~install~into~a~temporary~DESTDIR,~build~and~run~against~it~with~pkg-config"
