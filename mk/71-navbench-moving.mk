# Navigation benchmark on moving-obstacle worlds (generated), run by bench-nav.
## bench-nav-moving  24 moving-obstacle worlds (12 open, 12 cluttered) x the planners -> build/bench/nav-dynamic-*.json, nav-dynamic.md (about 1 to 3 minutes)
NAV_MOVING_PLANNERS ?= $(NAV_PLANNERS)
.PHONY: bench-nav-moving
bench-nav-moving: setup
	@mkdir -p $(BUILD)/bench
	$(VENV)/bin/curlnav bench nav --generate dynamic --count 24 --seed 1 \
		$(foreach p,$(NAV_MOVING_PLANNERS),--planner $(p)) --force --out $(BUILD)/bench/nav-dynamic-{planner}.json
	$(VENV)/bin/curlnav bench nav-table $(foreach p,$(NAV_ALL_PLANNERS),$(BUILD)/bench/nav-dynamic-$(p).json) \
		--force --markdown $(BUILD)/bench/nav-dynamic.md
	@echo "summary table: $(BUILD)/bench/nav-dynamic.md (moving obstacles)"
bench-nav: bench-nav-moving
