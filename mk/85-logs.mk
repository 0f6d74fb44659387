# Run logs and the Foxglove live view: their tests run in test-host; this is their benchmark.
## bench-logs  what recording costs a control cycle (MCAP log, + live view with a client) against the guidance step -> build/bench/logs.json (.txt: as printed)
.PHONY: bench-logs
bench-logs: setup
	@mkdir -p $(BUILD)/bench
	set -o pipefail; $(PY) tools/bench/log_bench.py --out $(BUILD)/bench/logs.json | tee $(BUILD)/bench/logs.txt
