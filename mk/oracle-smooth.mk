# aidnav-smooth-oracle: aidnav-smooth's reader, merge and configuration
# (the objects mk/smooth.mk builds, linked, not copied) driving the C++/Eigen
# oracle of tests/oracle/ instead of the C core; the second core of
# aidnav-montecarlo.  Source tests/oracle/aidnav_smooth_oracle.cpp; test
# tests/python/test_smooth_oracle.py (C core vs oracle per epoch, and
# aidnav-montecarlo --core both).
#
# (fragments are read in name order: this one before mk/oracle.mk and
# mk/smooth.mk, so their paths are spelled out in prerequisites and their
# variables are only used in recipes or recursive variables)

OSMOOTH_DIR  := $(BUILD)/oracle-smooth
OSMOOTH_FROM := $(BUILD)/smooth
OSMOOTH_LINK := $(patsubst %,$(OSMOOTH_FROM)/%.o,lcmlog smooth_config smooth_decode utime_judge smooth_merge) \
    $(patsubst %,$(OSMOOTH_FROM)/lcmgen/aidnav_%.o,attitude_t depth_t dvl_t heading_t nav_t position_fix_t)
OSMOOTH_OBJS := $(OSMOOTH_DIR)/aidnav_smooth_oracle.o $(OSMOOTH_DIR)/nav7_oracle.o
OSMOOTH_HDRS := tests/oracle/nav7_oracle.hpp lib/aidnav.h lib/nav7.h lib/lkf.h src/common/smooth.h \
    src/common/lcmlog.h src/common/smooth_decode.h src/common/utime_judge.h
# A tool build: optimised, no EIGEN_RUNTIME_NO_MALLOC guard, no asserts.
OSMOOTH_CXXFLAGS = -std=c++17 -O2 -DNDEBUG -g -Wall -Wextra -Ilib -Isrc/common -Isrc/smooth -I$(LCMGEN_C) \
    -isystem $(LCM_WHEEL_INC) -isystem /usr/include/eigen3

$(OSMOOTH_DIR)/%.o: tests/oracle/%.cpp $(OSMOOTH_HDRS) $(LCMGEN_STAMP)
	@mkdir -p $(@D)
	$(CXX) $(OSMOOTH_CXXFLAGS) -c $< -o $@

# libaidnav.a only for smooth_config.o (aidnav_config_default/_check): the
# filter and smoother that run are the oracle's.
$(BUILD)/bin/aidnav-smooth-oracle: $(OSMOOTH_OBJS) $(OSMOOTH_LINK) $(BUILD)/libaidnav.a
	@mkdir -p $(@D)
	$(CXX) -o $@ $(OSMOOTH_OBJS) $(OSMOOTH_LINK) $(BUILD)/libaidnav.a $(LCM_WHEEL_LDLIBS) -linih -lm

BINS += $(BUILD)/bin/aidnav-smooth-oracle

.PHONY: test-smooth-oracle
test-smooth-oracle: $(BUILD)/bin/aidnav-smooth-oracle $(BUILD)/bin/aidnav-smooth $(BUILD)/bin/aidnav-sim \
    $(BUILD)/bin/aidnav-montecarlo $(LCMGEN_STAMP)
	@mkdir -p $(RESULTS)
	PYTHONPATH="$(PYTHONPATH_TOOLS):$(CURDIR)/tests/python" \
	AIDNAV_BIN="$(CURDIR)/$(BUILD)/bin" \
	$(PY) -m pytest -q -p no:cacheprovider tests/python/test_smooth_oracle.py \
	    --junitxml=$(RESULTS)/test-smooth-oracle.xml

TEST_SUITES += test-smooth-oracle

# aidnav-montecarlo's default core choice (auto) runs the oracle when it
# exists: make it exist for the report suite's Monte Carlo.
test-report: $(BUILD)/bin/aidnav-smooth-oracle

HELP_LINES += "make~test-smooth-oracle~C~core~vs~Eigen~oracle~through~the~LCM~tools~(aidnav-smooth-oracle),~montecarlo~--core~both"
