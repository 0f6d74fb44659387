# The sensing room: drivers, fake devices, perception and estimation. Their tests are in
# tests/host (run by test-host); these targets print the measured numbers.
## lidar-replay     the real URG log through fake URG, driver and perception -> out/perception/lidar-replay.png
## camera-eval      soft-obstacle detector on synthetic images of sim worlds -> out/perception/camera.png
## estimation-eval  EKF accuracy in simulation against ground truth -> out/estimation/metrics.json
## bench-sensing    scan decoding, hits, driver throughput, EKF step -> build/bench/sensing.json
.PHONY: lidar-replay camera-eval estimation-eval bench-sensing
lidar-replay: setup
	$(VENV)/bin/curlnav lidar-replay --force --out out/perception/lidar-replay.png
camera-eval: setup
	$(VENV)/bin/curlnav camera-eval --force --out out/perception/camera.png
estimation-eval: setup
	$(VENV)/bin/curlnav estimation-eval --force --out out/estimation
bench-sensing: setup
	@mkdir -p $(BUILD)/bench
	$(PY) tools/bench/sensing_bench.py --out $(BUILD)/bench/sensing.json
