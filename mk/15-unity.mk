# 15-unity.mk: Unity (ThrowTheSwitch, PlatformIO's test framework) for the native C suites that
# make builds itself (test-firmware-native, test-protocol-c); `pio test -e native` brings its own.
# From ../shared/vendor/unity, or from the copy `pio test -e native` installed in .pio/libdeps.
UNITY_SRC ?= $(firstword $(wildcard ../shared/vendor/unity/src .pio/libdeps/native/Unity/src))
UNITY_OUT := $(BUILD)/unity
UNITY_OBJ := $(UNITY_OUT)/unity.o
# the same sanitizers as the suites it links into
UNITY_CFLAGS := -std=gnu11 -O1 -g -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer

$(UNITY_OBJ): $(if $(UNITY_SRC),$(UNITY_SRC)/unity.c,unity-missing) mk/15-unity.mk
	@mkdir -p $(@D)
	gcc $(UNITY_CFLAGS) -isystem $(UNITY_SRC) -c -o $@ $<

.PHONY: unity-missing
unity-missing:
	@echo "Unity not found: no ../shared/vendor/unity/src and no .pio/libdeps/native/Unity/src (run 'pio test -e native' once, or set UNITY_SRC=/path/to/Unity/src)" >&2; exit 1
