# lcm-spy with aidnav's message types (issue 13): lcm-gen --java writes the
# Java classes of lcmtypes/*.lcm under build/java/src, javac compiles them
# against the lcm.jar that the pinned lcm wheel ships (its share/java/), and
# `make lcm-spy` starts the wheel's lcm-spy with the jar on CLASSPATH, so it
# names and decodes every aidnav channel.  lcm-spy needs a display (X11) and
# listens on LCM_DEFAULT_URL (or LCM_SPY_ARGS="--lcm-url=URL").  Needs a JDK
# (javac, jar; scripts/deps-apt.sh).  The jar is checked against the Python
# types' fingerprints in tests/python/test_canserial_lcmspy.py.
#
# Recursive (=) on purpose: the wheel's folder exists only after `make deps`
# has made the venv, so it is looked up when the rule runs, not when make
# reads this file.
LCM_JAVA_DIR  := $(BUILD)/java
LCM_TYPES_JAR := $(LCM_JAVA_DIR)/aidnav-lcmtypes.jar
LCM_JAR        = $(firstword $(wildcard $(VENV)/lib/python3*/site-packages/share/java/lcm.jar))
LCM_SPY        = $(VENV)/bin/lcm-spy
JAVAC         ?= javac
JAR           ?= jar

$(LCM_TYPES_JAR): $(LCM_TYPES) $(VENV)/.stamp
	@test -n "$(LCM_JAR)" || { echo "lcm-spy: no lcm.jar in the lcm wheel under $(VENV)" >&2; exit 1; }
	@rm -rf $(LCM_JAVA_DIR); mkdir -p $(LCM_JAVA_DIR)/src $(LCM_JAVA_DIR)/classes
	$(LCM_GEN) --java --jpath $(LCM_JAVA_DIR)/src $(LCM_TYPES)
	$(JAVAC) -nowarn -encoding UTF-8 -cp $(LCM_JAR) -d $(LCM_JAVA_DIR)/classes \
	    $$(find $(LCM_JAVA_DIR)/src -name '*.java' | sort)
	$(JAR) cf $@ -C $(LCM_JAVA_DIR)/classes .

lcm-java: $(LCM_TYPES_JAR)
lcm-spy: $(LCM_TYPES_JAR)
	CLASSPATH="$(abspath $(LCM_TYPES_JAR))$${CLASSPATH:+:$$CLASSPATH}" $(LCM_SPY) $(LCM_SPY_ARGS)
.PHONY: lcm-java lcm-spy
HELP_LINES += "make~lcm-java~~~~~~~~Java~classes~of~lcmtypes/*.lcm~(build/java/aidnav-lcmtypes.jar)" \
              "make~lcm-spy~~~~~~~~~start~lcm-spy~with~them~(needs~a~display;~LCM_SPY_ARGS=...)"
