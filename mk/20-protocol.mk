# mk/20-protocol.mk: the wire protocol: generated code, native C tests, Python tests, fuzzing, size.
## test-protocol-c    native Unity tests of the C codec against protocol/vectors (tests/protocol/c/test_*/)
## test-protocol-py   Python protocol tests (vectors, properties, CLI, generated files fresh)
## test-protocol-avr  the vectors checked by the avr-gcc build of the codec, run in simavr
## test-protocol-fuzz libFuzzer + ASan/UBSan on the C stream decoder, bounded (PROTO_FUZZ_SECONDS)
## fuzz               the same fuzzer for longer (FUZZ_SECONDS, default 600)
## proto-size         flash and static RAM of the C codec built with avr-gcc -Os for the ATmega328P
## proto-gen          regenerate C/Python messages, vectors and SPEC.md examples

TEST_SUITES += test-protocol-c test-protocol-avr test-protocol-py test-protocol-fuzz
.PHONY: test-protocol-c test-protocol-avr test-protocol-py test-protocol-fuzz fuzz proto-size proto-gen

PROTO_SRC := firmware/src/proto
PROTO_BUILD := $(BUILD)/protocol
PROTO_C := $(PROTO_SRC)/cnp_frame.c $(PROTO_SRC)/cnp_messages.c
PROTO_H := $(PROTO_SRC)/cnp_frame.h $(PROTO_SRC)/cnp_messages.h
PROTO_VECTORS := protocol/vectors/messages.json protocol/vectors/streams.json
PROTO_CFLAGS := -std=c99 -Wall -Wextra -Wpedantic -Wconversion -Wshadow -Werror -I$(PROTO_SRC)
PROTO_FUZZ_SECONDS ?= 45
FUZZ_SECONDS ?= 600

proto-gen: setup
	$(PY) tools/protogen.py
	$(PY) protocol/vectors/make_vectors.py
	$(PY) tools/protogen.py

$(PROTO_BUILD)/cnp_vectors.h: $(PROTO_VECTORS) protocol/messages.toml tools/protogen.py | setup
	@mkdir -p $(@D)
	$(PY) tools/protogen.py --c-vectors $@

# One program per suite folder tests/protocol/c/test_<name>/ (PlatformIO's layout; the same
# suites run under `pio test -e native`), with the sources of tests/protocol/c/ beside it.
PROTO_C_SUITES := $(sort $(patsubst %/,%,$(dir $(wildcard tests/protocol/c/test_*/*.c))))
PROTO_C_TESTS := $(patsubst tests/protocol/c/%,$(PROTO_BUILD)/%,$(PROTO_C_SUITES))
define proto_c_suite
$(PROTO_BUILD)/$(notdir $(1)): $(wildcard $(1)/*.c $(1)/*.h) $(wildcard tests/protocol/c/*.c tests/protocol/c/*.h) \
    $(PROTO_C) $(PROTO_H) $(PROTO_BUILD)/cnp_vectors.h $(UNITY_OBJ)
	$(CC) $(PROTO_CFLAGS) -Wno-conversion -g -O1 -fsanitize=address,undefined -fno-sanitize-recover=all \
	    -I$(PROTO_BUILD) -Itests/protocol/c -I$(1) -isystem $(UNITY_SRC) \
	    $(wildcard $(1)/*.c tests/protocol/c/*.c) $(PROTO_C) $(UNITY_OBJ) -o $$@
endef
$(foreach s,$(PROTO_C_SUITES),$(eval $(call proto_c_suite,$(s))))

test-protocol-c: $(PROTO_C_TESTS)
	@set -e; for t in $(PROTO_C_TESTS); do echo "-- $$t"; $$t; done

# On AVR pack/unpack take the memcpy path, which the native build never compiles: run the
# vectors through it. An ATmega1284P only for its 16 KB of RAM (the tables do not fit in 2 KB).
$(PROTO_BUILD)/vectors_on_avr.elf: tests/protocol/avr/vectors_on_avr.c $(PROTO_C) $(PROTO_H) $(PROTO_BUILD)/cnp_vectors.h
	avr-gcc -std=c99 -Os -mmcu=atmega1284p -Wall -Wextra -Werror -I$(PROTO_SRC) -I$(PROTO_BUILD) \
	    tests/protocol/avr/vectors_on_avr.c $(PROTO_C) -o $@

test-protocol-avr: $(PROTO_BUILD)/vectors_on_avr.elf
	@out=$$(timeout 120 simavr -m atmega1284p -f 16000000 $< 2>&1 | sed 's/\x1b\[[0-9;]*m//g'); \
	    echo "$$out" | grep -E '^(avr vectors|FAIL)'; echo "$$out" | grep -q '^avr vectors: [0-9]* ok'

test-protocol-py: setup
	$(PY) -m pytest -q tests/protocol

$(PROTO_BUILD)/fuzz_decoder: tests/protocol/fuzz/fuzz_decoder.c $(PROTO_C) $(PROTO_H) $(PROTO_BUILD)/cnp_vectors.h
	@mkdir -p $(@D)
	clang -g -O1 -I$(PROTO_SRC) -I$(PROTO_BUILD) -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all \
	    tests/protocol/fuzz/fuzz_decoder.c $(PROTO_C) -o $@

$(PROTO_BUILD)/fuzz-seeds/.stamp: $(PROTO_VECTORS) tests/protocol/fuzz/seeds.py | setup
	$(PY) tests/protocol/fuzz/seeds.py $(@D)
	@touch $@

# The corpus grows in build/ (never in the repo); the seeds are rewritten from the vectors.
define proto_fuzz_run
	@mkdir -p $(PROTO_BUILD)/fuzz-corpus
	$(PROTO_BUILD)/fuzz_decoder -max_total_time=$(1) -max_len=512 -print_final_stats=1 \
	    -artifact_prefix=$(PROTO_BUILD)/ $(PROTO_BUILD)/fuzz-corpus $(PROTO_BUILD)/fuzz-seeds \
	    2>&1 | grep -E '^(#[0-9]+[[:space:]]+DONE|stat::number_of_executed_units|==[0-9]+==|SUMMARY|.*ERROR)' ; \
	    test $${PIPESTATUS[0]} -eq 0
endef

test-protocol-fuzz: $(PROTO_BUILD)/fuzz_decoder $(PROTO_BUILD)/fuzz-seeds/.stamp
	$(call proto_fuzz_run,$(PROTO_FUZZ_SECONDS))

fuzz: $(PROTO_BUILD)/fuzz_decoder $(PROTO_BUILD)/fuzz-seeds/.stamp
	$(call proto_fuzz_run,$(FUZZ_SECONDS))

# Two numbers: the whole codec (every message both ways, as objects), and the part the firmware
# links (decode host->firmware, encode firmware->host) plus the RAM of one decoder and one frame
# buffer: symbols of a linked probe that its bare baseline lacks, minus the probe's own glue.
PROTO_AVR := avr-gcc -std=c99 -Os -mmcu=atmega328p -Wall -Wextra -Werror -I$(PROTO_SRC) \
    -ffunction-sections -fdata-sections -Wl,--gc-sections
proto-size: $(PROTO_C) $(PROTO_H) tests/protocol/size/probe.c
	@mkdir -p $(PROTO_BUILD)/avr
	@$(PROTO_AVR) -c $(PROTO_SRC)/cnp_frame.c -o $(PROTO_BUILD)/avr/cnp_frame.o
	@$(PROTO_AVR) -c $(PROTO_SRC)/cnp_messages.c -o $(PROTO_BUILD)/avr/cnp_messages.o
	@$(PROTO_AVR) tests/protocol/size/probe.c $(PROTO_BUILD)/avr/cnp_frame.o \
	    $(PROTO_BUILD)/avr/cnp_messages.o -o $(PROTO_BUILD)/avr/probe.elf
	@$(PROTO_AVR) -DPROBE_BASELINE tests/protocol/size/probe.c -o $(PROTO_BUILD)/avr/baseline.elf
	@echo "avr-gcc $$(avr-gcc -dumpversion) -Os -mmcu=atmega328p"
	@avr-size $(PROTO_BUILD)/avr/cnp_frame.o $(PROTO_BUILD)/avr/cnp_messages.o | awk 'NR > 1 { \
	    f += $$1 + $$2; r += $$2 + $$3 } END { \
	    printf "codec objects, every message both ways: flash %d B (text+data), static RAM %d B (data+bss)\n", f, r }'
	@{ avr-nm -S $(PROTO_BUILD)/avr/baseline.elf | sed 's/^/B /'; \
	   avr-nm -S $(PROTO_BUILD)/avr/probe.elf | sed 's/^/P /'; } | awk ' \
	    function hex(s, i, n) { n = 0; s = tolower(s); \
	      for (i = 1; i <= length(s); i++) n = n * 16 + index("0123456789abcdef", substr(s, i, 1)) - 1; \
	      return n } \
	    NF == 5 && $$1 == "B" { base[$$5] = 1; next } \
	    NF == 5 && $$1 == "P" && !($$5 in base) && $$5 != "main" && $$5 !~ /^probe_/ { \
	      size = hex($$3); \
	      if ($$4 ~ /[TtWw]/) flash += size; else if ($$4 ~ /[bBdD]/) ram += size } \
	    END { printf "firmware use, linked: flash %d B, static RAM %d B (one cnp_decoder_t + one CNP_MAX_FRAME buffer)\n", flash, ram; \
	      print "targets: flash <= 2048 B, static RAM <= 160 B"; \
	      if (flash > 2048 || ram > 160) { print "proto-size: over target"; exit 1 } }'
