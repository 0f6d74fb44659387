# 40-vuno.mk: the virtual UNO (simavr harness), its test firmware, the firmware-in-the-loop tests
# and the firmware measurements.
## vuno             build the virtual UNO harness (build/vuno/vuno) and its test firmware
## test-hil         firmware-in-the-loop tests: the real firmware in the virtual UNO
## bench-firmware   measure the firmware in the emulator; prints and saves build/bench/firmware.json
TEST_SUITES += test-hil
.PHONY: vuno test-hil bench-firmware

VUNO_DIR := build/vuno
VUNO_BIN := $(VUNO_DIR)/vuno
VUNO_TESTFW := $(VUNO_DIR)/testfw.elf
VUNO_SRC := tools/vuno/vuno.c tools/vuno/plant.c
VUNO_HDR := tools/vuno/plant.h
VUNO_CFLAGS := -std=gnu11 -O2 -g -Wall -Wextra -Werror $(shell pkg-config --cflags simavr 2>/dev/null || echo -I/usr/include/simavr)
VUNO_LIBS := -lsimavr -lelf -lutil -lm

vuno: $(VUNO_BIN) $(VUNO_TESTFW)

$(VUNO_BIN): $(VUNO_SRC) $(VUNO_HDR) mk/40-vuno.mk
	@mkdir -p $(VUNO_DIR)
	gcc $(VUNO_CFLAGS) -o $@ $(VUNO_SRC) $(VUNO_LIBS)

$(VUNO_TESTFW): tools/vuno/testfw/testfw.c mk/40-vuno.mk
	@mkdir -p $(VUNO_DIR)
	avr-gcc -mmcu=atmega328p -DF_CPU=16000000UL -Os -Wall -Wextra -Werror -o $@ $<

test-hil: setup vuno firmware firmware-tb6612 firmware-baud
	$(PY) -m pytest -q -m "not twin" tests/hil

## test-twin        the digital twin paced to real time (the lockstep twin's tests are in make test)
.PHONY: test-twin
test-twin: setup vuno firmware
	$(PY) -m pytest -q -m twin tests/hil

bench-firmware: setup vuno firmware firmware-baud
	@mkdir -p build/bench
	set -o pipefail; $(PY) tools/bench/vuno_bench.py --out build/bench/firmware.json \
	    $(foreach b,$(FW_BAUDS),--baud-firmware $(b)=$(BUILD)/firmware-baud$(b)/curlnav.elf) \
	    | tee build/bench/firmware.txt
