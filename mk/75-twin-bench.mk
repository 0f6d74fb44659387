# 75-twin-bench.mk: the digital twin on BARN's worlds against the plain simulator on the same
# worlds (how much of the navigation benchmark survives the real stack). A benchmark: not part
# of make test.
## bench-twin  the lockstep twin on all 150 BARN worlds vs the simulator (same planner) -> build/bench/twin-barn.md, .json (TWIN_BARN_ARGS="--every 3" for a quicker look)
.PHONY: bench-twin
TWIN_BARN_WORLDS ?= ../shared/worlds/barn
TWIN_BARN_ARGS ?=
bench-twin: setup vuno firmware
	@mkdir -p $(BUILD)/bench
	$(PY) tools/bench/twin_barn.py --worlds-dir $(TWIN_BARN_WORLDS) --out $(BUILD)/bench --jobs 2 $(TWIN_BARN_ARGS)
