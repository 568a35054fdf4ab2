# The independent C++/Eigen oracle of the filter and RTS (tests/oracle/) and
# its benchmark peer (tests/bench/bench_eigen.cpp).  Eigen is header-only
# (Debian libeigen3-dev); it is never linked into the core.
EIGEN_INC     := -isystem /usr/include/eigen3
ORACLE_HDRS   := tests/oracle/nav7_oracle.hpp tests/oracle/mission_sim.hpp lib/aidnav.h lib/nav7.h lib/lkf.h lib/aidnav_store_mem.h
# Test build: assertions on (no NDEBUG) so that EIGEN_RUNTIME_NO_MALLOC's
# guard is live; -O2 because the mission is ~12 500 steps run three times.
ORACLE_CXXFLAGS := -std=c++17 -O2 -g -Wall -Wextra -Ilib $(EIGEN_INC) -DEIGEN_RUNTIME_NO_MALLOC
# Benchmark build: no guard, no asserts.
BENCH_EIGEN_CXXFLAGS := -std=c++17 -O2 -DNDEBUG $(CORE_ARCH) -Wall -Wextra -Ilib $(EIGEN_INC)

$(BUILD)/tests/test_oracle: tests/oracle/test_oracle.cpp tests/oracle/nav7_oracle.cpp $(ORACLE_HDRS) $(BUILD)/libaidnav.a
	@mkdir -p $(@D)
	$(CXX) $(ORACLE_CXXFLAGS) tests/oracle/test_oracle.cpp tests/oracle/nav7_oracle.cpp $(BUILD)/libaidnav.a -lm -o $@

.PHONY: test-oracle bench-eigen-build
test-oracle: $(BUILD)/tests/test_oracle
	@tests/run_suite.sh test-oracle $(BUILD)/tests/test_oracle

$(BUILD)/bench/bench_eigen: tests/bench/bench_eigen.cpp tests/oracle/nav7_oracle.cpp tests/oracle/nav7_oracle.hpp lib/aidnav.h
	@mkdir -p $(@D)
	$(CXX) $(BENCH_EIGEN_CXXFLAGS) tests/bench/bench_eigen.cpp tests/oracle/nav7_oracle.cpp -lm -o $@

bench-eigen-build: $(BUILD)/bench/bench_eigen

TEST_SUITES += test-oracle
HELP_LINES += "make~test-oracle~~~~~~Eigen~oracle:~closed~forms,~Van~Loan,~RTS,~C~core~vs~oracle~on~a~12~500-step~mission"
HELP_LINES += "make~bench-eigen-build~build/bench/bench_eigen~(oracle~filter+RTS,~epochs/s~as~JSON)"
