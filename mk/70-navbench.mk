# Navigation benchmark: the planners on BARN's worlds, summary table for the README.
## bench-nav   all 150 BARN worlds (and 48 generated ones) x the paper, curlnav, apf and dwa planners -> build/bench/nav-*.json, nav-summary.md
##             (NAV_PLANNERS=curlnav runs only that one again; the tables still show all four, from their saved reports)
NAV_WORLDS ?= ../shared/worlds/barn
NAV_ALL_PLANNERS := paper curlnav apf dwa
NAV_PLANNERS ?= $(NAV_ALL_PLANNERS)
# The curlnav planner's step is timed against its version at this revision (same run, same scans).
NAV_STEP_BASELINE ?= 595fa04
.PHONY: bench-nav bench-nav-table
bench-nav: setup
	@mkdir -p $(BUILD)/bench
	$(VENV)/bin/curlnav bench nav --worlds $(NAV_WORLDS) $(foreach p,$(NAV_PLANNERS),--planner $(p)) \
		--force --out $(BUILD)/bench/nav-{planner}.json
	$(VENV)/bin/curlnav bench nav --generate all --count 48 --seed 1 $(foreach p,$(NAV_PLANNERS),--planner $(p)) \
		--force --out $(BUILD)/bench/nav-generated-{planner}.json
	$(VENV)/bin/curlnav bench steptime --worlds $(NAV_WORLDS) --every 10 --baseline $(NAV_STEP_BASELINE) \
		--out $(BUILD)/bench/nav-steptime.json
	@$(MAKE) --no-print-directory bench-nav-table
## bench-nav-table  the summary tables rebuilt from the saved reports of bench-nav (nothing is run again)
bench-nav-table: setup
	$(VENV)/bin/curlnav bench nav-table $(foreach p,$(NAV_ALL_PLANNERS),$(BUILD)/bench/nav-$(p).json) \
		--force --markdown $(BUILD)/bench/nav-summary.md
	$(VENV)/bin/curlnav bench nav-table $(foreach p,$(NAV_ALL_PLANNERS),$(BUILD)/bench/nav-generated-$(p).json) \
		--force --markdown $(BUILD)/bench/nav-generated.md
	@echo "summary tables: $(BUILD)/bench/nav-summary.md (BARN), $(BUILD)/bench/nav-generated.md"

## bench-nav-tuning  sweeps of the guidance and safety settings on every 3rd BARN world -> build/bench/tuning/*.md (docs/tuning.md)
NAV_TUNING_CURLNAV := clearance=0.0,0.15,0.3 t0=0.1,0.3,1.0 h0=0.3,1.0,3.0 cruise_speed=1.0,1.5,2.0 \
	margin=0.03,0.06,0.1 pass_margin=0.0,0.06,0.15 lookahead=0.6,0.8,1.2,1.8
NAV_TUNING_PAPER := clearance=0.0,0.15,0.3 t0=0.05,0.3,1.0 cruise_speed=0.5,1.0,2.0
.PHONY: bench-nav-tuning
bench-nav-tuning: setup
	@mkdir -p $(BUILD)/bench/tuning
	@set -e; for sw in $(NAV_TUNING_CURLNAV); do \
		$(VENV)/bin/curlnav bench nav --worlds $(NAV_WORLDS) --every 3 --planner curlnav --quiet --force \
			--sweep $$sw --markdown $(BUILD)/bench/tuning/curlnav-$${sw%%=*}.md; done
	@set -e; for sw in $(NAV_TUNING_PAPER); do \
		$(VENV)/bin/curlnav bench nav --worlds $(NAV_WORLDS) --every 3 --planner paper --quiet --force \
			--sweep $$sw --markdown $(BUILD)/bench/tuning/paper-$${sw%%=*}.md; done
	@echo "tables: $(BUILD)/bench/tuning/"
