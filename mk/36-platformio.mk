# 36-platformio.mk: the firmware built and unit-tested the PlatformIO way (platformio.ini), and
# flashing with it. Where ../shared/vendor is there (no PlatformIO registry), pio is the one
# tools/platformio-setup.sh lays out in .tools/platformio; elsewhere the user's own pio.
## test-platformio  pio run -e uno -e uno_tb6612 (build id and section sizes equal make firmware's) and pio test -e native (every Unity suite)
## flash            flash the UNO: pio run -t upload (PORT=/dev/ttyACM0; PIO_ENV=uno_tb6612 for the TB6612FNG)
TEST_SUITES += test-platformio
.PHONY: test-platformio flash pio-setup

PIO_OFFLINE := $(if $(wildcard ../shared/vendor/platformio),yes,)
PIO ?= $(if $(PIO_OFFLINE),.tools/platformio/bin/pio,pio)
PIO_ENV ?= uno
PIO_LOG := $(BUILD)/platformio
# every RUN_TEST of the suites pio test finds must have run and passed
PIO_TEST_CASES = $(shell cat $(wildcard tests/firmware/test_*/*.c tests/protocol/c/test_*/*.c) | grep -c '^ *RUN_TEST\>')
# platformio.ini keeps warnings warnings (a user's avr-gcc may be newer); here any in our sources fails
pio_no_warnings = ! grep -E '^(firmware|tests)/[^ ]+:[0-9]+:[0-9]+: warning:' $(1) || { echo "FAIL: warnings in $(1)" >&2; exit 1; }
# one pio at a time in this work tree (.pio/ is shared by its builds)
PIO_LOCK := flock .pio/.curlnav.lock

pio-setup:
ifeq ($(PIO_OFFLINE),yes)
	@bash tools/platformio-setup.sh
else
	@command -v $(PIO) >/dev/null || { echo "pio not found: install PlatformIO Core (pip install platformio) or set PIO=/path/to/pio" >&2; exit 1; }
endif
	@mkdir -p .pio $(PIO_LOG)

test-platformio: pio-setup $(FW_ELF) $(BUILD)/firmware-tb6612/curlnav.elf
	@set -e; echo "pio run -e uno -e uno_tb6612 (log in $(PIO_LOG)/run.log)"; \
	 $(PIO_LOCK) $(PIO) run -e uno -e uno_tb6612 > $(PIO_LOG)/run.log 2>&1 || { cat $(PIO_LOG)/run.log; exit 1; }; \
	 grep -E '^(RAM|Flash):|^uno' $(PIO_LOG)/run.log; \
	 for env in uno:$(FW_ELF) uno_tb6612:$(BUILD)/firmware-tb6612/curlnav.elf; do \
	   id=$$(sed -n "s/^FW_BUILD_ID=\([^ ]*\) ($${env%%:*})$$/\1/p" $(PIO_LOG)/run.log | tail -1); \
	   [ "$$id" = "$(FW_BUILD_ID)" ] || { echo "FAIL: pio $${env%%:*} has build id '$$id', make firmware $(FW_BUILD_ID)" >&2; exit 1; }; \
	   bash tools/firmware-size.sh --compare $${env#*:} .pio/build/$${env%%:*}/firmware.elf "the PlatformIO build $${env%%:*}"; \
	 done; echo "build id $(FW_BUILD_ID) in both"; \
	 $(call pio_no_warnings,$(PIO_LOG)/run.log)
	@set -e; echo "pio test -e native (log in $(PIO_LOG)/test.log)"; \
	 $(PIO_LOCK) $(PIO) test -e native > $(PIO_LOG)/test.log 2>&1 || { cat $(PIO_LOG)/test.log; exit 1; }; \
	 sed -n '/^=* SUMMARY =*$$/,$$p' $(PIO_LOG)/test.log; \
	 ran=$$(sed -n 's/^=* \([0-9]*\) test cases: \([0-9]*\) succeeded in .*/\1 \2/p' $(PIO_LOG)/test.log); \
	 [ "$$ran" = "$(PIO_TEST_CASES) $(PIO_TEST_CASES)" ] || { echo "FAIL: pio test ran '$$ran' (cases, succeeded), the suites register $(PIO_TEST_CASES)" >&2; exit 1; }; \
	 $(call pio_no_warnings,$(PIO_LOG)/test.log)

flash: pio-setup
	@test -n "$(PORT)" || { echo "flash: no PORT: make flash PORT=/dev/ttyACM0 (PIO_ENV=uno_tb6612 for the TB6612FNG)" >&2; exit 2; }
	@test -e "$(PORT)" || { echo "flash: PORT=$(PORT): no such device" >&2; exit 2; }
	@case "$(PIO_ENV)" in uno|uno_tb6612) ;; *) echo "flash: PIO_ENV=$(PIO_ENV): not an environment of platformio.ini (uno, uno_tb6612)" >&2; exit 2 ;; esac
	$(PIO_LOCK) $(PIO) run -e $(PIO_ENV) -t upload --upload-port $(PORT)
