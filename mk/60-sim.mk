# The simulator room. `make demo` runs the digital twin of the paper's sparse scenario (the
# runtime, its drivers and the firmware in the virtual UNO) and shows where the picture is.
## demo        the whole robot's twin in the paper's Figure 4 scenario (out/demo/trajectory.png)
.PHONY: demo
demo: setup vuno firmware
	$(VENV)/bin/curlnav twin paper-sparse --force --out out/demo
	@echo "demo picture: $(CURDIR)/out/demo/trajectory.png (numbers in out/demo/result.json, log out/demo/run.mcap)"

## demo-sim    the same scenario in the plain simulator (guidance fed the obstacles directly)
.PHONY: demo-sim
demo-sim: setup
	$(VENV)/bin/curlnav sim paper-sparse --force --out out/demo-sim
	@echo "picture: $(CURDIR)/out/demo-sim/trajectory.png"

## bench-sim   time the simulated LIDAR, collision check and steps -> build/bench/sim.json
.PHONY: bench-sim
bench-sim: setup
	@mkdir -p $(BUILD)/bench
	$(PY) tools/bench/sim_bench.py --out $(BUILD)/bench/sim.json
