# 45-latency.mk: scan-to-DRIVE latency in the digital twin, per stage, against the transport
# floor of the same ptys and processes. A benchmark: not part of make test.
## bench-latency  the twin paced to the clock: scan last byte -> DRIVE last byte on the wire, per stage (median, p99) vs the floor -> build/bench/latency.txt, .json
.PHONY: bench-latency
LATENCY_ARGS ?=
bench-latency: setup vuno firmware
	@mkdir -p $(BUILD)/bench
	$(PY) tools/bench/twin_latency.py --out $(BUILD)/bench $(LATENCY_ARGS)
