# 30-firmware.mk: the UNO firmware: avr-gcc build with size/float budget, native Unity
# suites, and the offline arduino-cli compile of the same sources.
## firmware              build build/firmware/curlnav.elf and .hex (L298N) and print the size
## firmware-tb6612       the same firmware for the TB6612FNG bridge (build/firmware-tb6612/)
## firmware-baud         the firmware with its UART at 250000, 500000, 1000000 baud (build/firmware-baud<N>/)
## test-firmware-native  native Unity suites of the firmware logic (tests/firmware/test_*/, ASan + UBSan)
## test-firmware-budget  flash <= 12 KB, data+bss <= 1 KB, no floating point linked
## test-firmware-arduino arduino-cli compile of firmware/ (offline), compared with make firmware
## profile-firmware      cycles of one DRIVE (last byte -> PWM) by source file, in simavr
TEST_SUITES += test-firmware-native test-firmware-budget test-firmware-arduino
.PHONY: firmware firmware-tb6612 test-firmware-native test-firmware-budget test-firmware-arduino \
	profile-firmware

FW_DIR := firmware
FW_SRC := $(sort $(wildcard $(FW_DIR)/src/*.c $(FW_DIR)/src/proto/*.c))
FW_HDR := $(sort $(wildcard $(FW_DIR)/src/*.h $(FW_DIR)/src/proto/*.h))
FW_LOGIC_SRC := $(filter-out $(FW_DIR)/src/board_avr.c $(FW_DIR)/src/main.c,$(FW_SRC))
# The build id in HELLO_REPLY: the first 32 bits of a hash of the sources.
FW_BUILD_ID := 0x$(shell cat $(FW_SRC) $(FW_HDR) | sha256sum | cut -c1-8)UL
# The same compile and link flags as arduino-cli's AVR platform (LTO, sections), plus
# warnings as errors, so both builds give the same binary.
AVR_CFLAGS := -mmcu=atmega328p -DF_CPU=16000000UL -DFW_BUILD_ID=$(FW_BUILD_ID) -Os -g \
	-std=gnu11 -Wall -Wextra -Werror -ffunction-sections -fdata-sections -flto -fno-fat-lto-objects
AVR_LDFLAGS := -mmcu=atmega328p -Os -g -flto -fuse-linker-plugin -Wl,--gc-sections

FW_OUT := $(BUILD)/firmware
FW_ELF := $(FW_OUT)/curlnav.elf

firmware: $(FW_ELF)
	@bash tools/firmware-size.sh $(FW_ELF)

firmware-tb6612: $(BUILD)/firmware-tb6612/curlnav.elf
	@bash tools/firmware-size.sh $<

define fw_build
$(1)/curlnav.elf: $(FW_SRC) $(FW_HDR) mk/30-firmware.mk
	@mkdir -p $(1)
	avr-gcc $(AVR_CFLAGS) $(2) -I$(FW_DIR)/src $(AVR_LDFLAGS) -o $$@ $(FW_SRC)
	avr-objcopy -O ihex -R .eeprom $$@ $(1)/curlnav.hex
endef
$(eval $(call fw_build,$(FW_OUT),))
$(eval $(call fw_build,$(BUILD)/firmware-tb6612,-DCURLNAV_DRIVER=CURLNAV_DRIVER_TB6612))

# The UART at the baud rates that are exact at 16 MHz (115200 is +2.1 % off): the host's
# firmware.baudrate must match the build that is flashed.
FW_BAUDS := 250000 500000 1000000
FW_BAUD_ELFS := $(foreach b,$(FW_BAUDS),$(BUILD)/firmware-baud$(b)/curlnav.elf)
$(foreach b,$(FW_BAUDS),$(eval $(call fw_build,$(BUILD)/firmware-baud$(b),-DFW_UART_BAUD=$(b)UL)))
.PHONY: firmware-baud
firmware-baud: $(FW_BAUD_ELFS)
	@for e in $(FW_BAUD_ELFS); do bash tools/firmware-size.sh $$e; done

test-firmware-budget: $(FW_ELF) $(BUILD)/firmware-tb6612/curlnav.elf
	bash tools/firmware-size.sh --check $(FW_ELF)
	bash tools/firmware-size.sh --check $(BUILD)/firmware-tb6612/curlnav.elf

# ---- native tests ------------------------------------------------------------------------
NATIVE_OUT := $(BUILD)/firmware-native
NATIVE_CFLAGS := -std=gnu11 -O1 -g -Wall -Wextra -Werror -fsanitize=address,undefined \
	-fno-sanitize-recover=all -fno-omit-frame-pointer -I$(FW_DIR)/src -Itests/firmware -I$(NATIVE_OUT)
NATIVE_SUPPORT := $(wildcard tests/firmware/*.c tests/firmware/*.h)

$(NATIVE_OUT)/vectors.h: protocol/vectors/messages.json protocol/vectors/streams.json tests/firmware/gen_vectors.py
	@mkdir -p $(NATIVE_OUT)
	python3 tests/firmware/gen_vectors.py protocol/vectors $@

# The logic and the shared test sources of tests/firmware/ (the fake board) are compiled once
# into a library the suites link.
NATIVE_OBJ := $(patsubst %.c,$(NATIVE_OUT)/obj/%.o,$(FW_LOGIC_SRC) $(wildcard tests/firmware/*.c))
$(NATIVE_OUT)/obj/%.o: %.c $(FW_HDR) $(NATIVE_SUPPORT) mk/30-firmware.mk
	@mkdir -p $(dir $@)
	gcc $(NATIVE_CFLAGS) -isystem $(UNITY_SRC) -c -o $@ $<
$(NATIVE_OUT)/libfw.a: $(NATIVE_OBJ)
	ar rcs $@ $^

# One program per suite folder tests/firmware/test_<name>/ (PlatformIO's layout: the same
# suites run under `pio test -e native`), from every C file in that folder.
NATIVE_SUITES := $(sort $(patsubst %/,%,$(dir $(wildcard tests/firmware/test_*/*.c))))
NATIVE_TESTS := $(patsubst tests/firmware/%,$(NATIVE_OUT)/%,$(NATIVE_SUITES))
define native_suite
$(NATIVE_OUT)/$(notdir $(1)): $(wildcard $(1)/*.c $(1)/*.h) $(NATIVE_OUT)/libfw.a $(FW_HDR) $(NATIVE_SUPPORT) \
    $(NATIVE_OUT)/vectors.h $(UNITY_OBJ)
	gcc $(NATIVE_CFLAGS) -I$(1) -isystem $(UNITY_SRC) -o $$@ $(wildcard $(1)/*.c) $(NATIVE_OUT)/libfw.a $(UNITY_OBJ)
endef
$(foreach s,$(NATIVE_SUITES),$(eval $(call native_suite,$(s))))

# The AVR build of the calibration (its MUL assembly) must equal the portable code, which the
# suites above check against exact arithmetic: every u, run in simavr.
CHECK_SRC := tests/firmware/avr/calib_check.c $(FW_DIR)/src/calib.c $(FW_DIR)/src/proto/cnp_frame.c
$(NATIVE_OUT)/calib_check.elf: $(CHECK_SRC) $(FW_HDR)
	@mkdir -p $(NATIVE_OUT)
	avr-gcc -mmcu=atmega328p -DF_CPU=16000000UL -Os -std=gnu11 -Wall -Wextra -Werror -I$(FW_DIR)/src -o $@ $(CHECK_SRC)
$(NATIVE_OUT)/calib_check: $(CHECK_SRC) $(FW_HDR)
	@mkdir -p $(NATIVE_OUT)
	gcc $(NATIVE_CFLAGS) -o $@ $(CHECK_SRC)
$(NATIVE_OUT)/avr_run: tests/firmware/avr/avr_run.c
	@mkdir -p $(NATIVE_OUT)
	gcc -O2 -Wall -Wextra -Werror $(shell pkg-config --cflags simavr 2>/dev/null || echo -I/usr/include/simavr) -o $@ $< -lsimavr -lelf -lutil

test-firmware-native: $(NATIVE_TESTS) $(NATIVE_OUT)/calib_check.elf $(NATIVE_OUT)/calib_check $(NATIVE_OUT)/avr_run
	@set -e; for t in $(NATIVE_TESTS); do echo "-- $$t"; $$t; done
	@echo "-- calibration on the AVR (simavr) against the portable code, every u"
	@set -e; cd $(NATIVE_OUT); ./calib_check > calib_native.txt; \
	 addr() { avr-nm calib_check.elf | awk -v s=$$1 '$$3 == s { print $$1 }'; }; \
	 ./avr_run calib_check.elf $$(addr check_results) $$(addr check_done) $$(wc -l < calib_native.txt) \
	   | grep '^set' > calib_avr.txt; \
	 diff calib_native.txt calib_avr.txt && echo "AVR calibration equals the portable code ($$(wc -l < calib_native.txt) branches x 32768 u)"

# ---- arduino-cli -------------------------------------------------------------------------
ARDUINO_CLI := .tools/arduino/bin/arduino-cli
ARDUINO_OUT := $(BUILD)/firmware-arduino

# Each run compiles into its own folder: several test runs may share this work tree.
test-firmware-arduino: $(FW_ELF)
	@bash tools/arduino-cli-setup.sh
	@set -e; out=$(ARDUINO_OUT)/run-$$$$; rm -rf $$out; mkdir -p $$out; \
	 echo "arduino-cli compile --fqbn arduino:avr:uno $(FW_DIR) (log in $$out/compile.log)"; \
	 $(ARDUINO_CLI) --config-file .tools/arduino/arduino-cli.yaml compile --fqbn arduino:avr:uno \
		--build-path $(CURDIR)/$$out/build --output-dir $(CURDIR)/$$out \
		--build-property "compiler.c.extra_flags=-DFW_BUILD_ID=$(FW_BUILD_ID) -Wall -Wextra -Werror" \
		$(FW_DIR) > $$out/compile.log 2>&1 || { cat $$out/compile.log; exit 1; }; \
	 grep -E '^(Sketch uses|Global variables)' $$out/compile.log; \
	 bash tools/firmware-size.sh --compare $(FW_ELF) $$out/firmware.ino.elf; \
	 rm -rf $(ARDUINO_OUT)/last && mv $$out $(ARDUINO_OUT)/last

# ---- profile -----------------------------------------------------------------------------
$(FW_OUT)/fwprof: tools/fwprof/fwprof.c
	@mkdir -p $(FW_OUT)
	gcc -O2 -Wall -Wextra -Werror $(shell pkg-config --cflags simavr 2>/dev/null || echo -I/usr/include/simavr) -o $@ $< -lsimavr -lelf -lutil

profile-firmware: $(FW_ELF) $(FW_OUT)/fwprof
	@set -o pipefail; $(FW_OUT)/fwprof $(FW_ELF) 100 2>&1 | grep -v "^Loaded" | tee $(FW_OUT)/profile.txt
	@echo "saved $(FW_OUT)/profile.txt"
