# (01-: included before the fragments that use its variables in prerequisites.)
# LCM message types: lcm-gen (from the pinned lcm wheel in .venv) writes C
# (--c-no-pubsub: links with libc only) and Python under build/lcmgen/.
LCM_TYPES   := $(wildcard lcmtypes/*.lcm)
LCMGEN_DIR  := $(BUILD)/lcmgen
LCMGEN_C    := $(LCMGEN_DIR)/c
LCMGEN_PY   := $(LCMGEN_DIR)/python
LCM_GEN     := $(VENV)/bin/lcm-gen
LCMGEN_STAMP := $(LCMGEN_DIR)/.stamp

$(LCMGEN_STAMP): $(LCM_TYPES) $(VENV)/.stamp
	@rm -rf $(LCMGEN_DIR); mkdir -p $(LCMGEN_C) $(LCMGEN_PY)
	$(LCM_GEN) -c --c-no-pubsub --c-cpath $(LCMGEN_C) --c-hpath $(LCMGEN_C) \
	    --cinclude "" $(LCM_TYPES)
	$(LCM_GEN) -p --python-no-init --ppath $(LCMGEN_PY) $(LCM_TYPES)
	@touch $@

lcmgen: $(LCMGEN_STAMP)
.PHONY: lcmgen
HELP_LINES += "make~lcmgen~~~~~~~~~~generate~C~and~Python~code~for~lcmtypes/*.lcm~under~build/lcmgen"
