# The command line's start-up: `curlnav --help` against `python -c pass`, part of `make bench`.
## bench-cli   time `curlnav --help` against `python -c pass` in the same run -> build/bench/cli.json (.txt: as printed)
.PHONY: bench bench-cli
bench: bench-cli
bench-cli: setup
	@mkdir -p $(BUILD)/bench
	set -o pipefail; $(PY) tools/bench/cli_bench.py --out $(BUILD)/bench/cli.json | tee $(BUILD)/bench/cli.txt
