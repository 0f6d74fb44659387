# 75-twin-bench.mk: the digital twin on BARN's worlds against the plain simulator on the same
# worlds (how much of the navigation benchmark survives the real stack). A benchmark: not part
# of make test.
## bench-twin  the lockstep twin on all 150 BARN worlds vs the simulator (same planner) -> build/bench/twin-barn.md, .json (TWIN_BARN_ARGS="--every 10" for a quicker look)
.PHONY: bench-twin
TWIN_BARN_WORLDS ?= ../shared/worlds/barn
# the twin as a robot: a robot of its own size, track and LIDAR mount (240-degree URG, off-centre,
# turned; the simulator baseline "sim, the twin's robot" has the same), its clocks at a seeded
# uptime (both the program's defaults) and, in every run, the IMU reader late by 300 ms 4 s in
# and the whole host frozen for 300 ms 6 s in. It prints whether the target (twin within 0.02
# of that baseline's success, no collision) is met.
TWIN_BARN_FAULTS ?= --pause imu@4:0.3 --pause host@6:0.3
TWIN_BARN_ARGS ?=
bench-twin: setup vuno firmware
	@mkdir -p $(BUILD)/bench
	$(PY) tools/bench/twin_barn.py --worlds-dir $(TWIN_BARN_WORLDS) --out $(BUILD)/bench --jobs 2 $(TWIN_BARN_FAULTS) $(TWIN_BARN_ARGS)
