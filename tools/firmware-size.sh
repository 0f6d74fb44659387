#!/usr/bin/env bash
# firmware-size.sh: size report, budget check and build comparison for the curlnav firmware ELF.
#   firmware-size.sh ELF              print flash and static RAM use
#   firmware-size.sh --check ELF      also fail unless flash <= 12 KB, data+bss <= 1 KB, no float
#   firmware-size.sh --compare A B [WHAT]  fail unless A and B have the same section sizes
#                                   (WHAT names build B; default: the arduino-cli build)
set -euo pipefail

FLASH_BUDGET=12288
RAM_BUDGET=1024

section() { # ELF NAME -> size in bytes (0 if absent)
    avr-size -A "$1" | awk -v s="$2" '$1 == s { print $2; found = 1 } END { if (!found) print 0 }'
}

report() {
    local elf=$1 text data bss
    text=$(section "$elf" .text); data=$(section "$elf" .data); bss=$(section "$elf" .bss)
    printf '%s: flash %d bytes (.text %d + .data %d) of 32256, static RAM %d bytes (.data %d + .bss %d) of 2048\n' \
        "$elf" $((text + data)) "$text" "$data" $((data + bss)) "$data" "$bss"
}

check() {
    local elf=$1 text data bss flash ram fail=0
    text=$(section "$elf" .text); data=$(section "$elf" .data); bss=$(section "$elf" .bss)
    flash=$((text + data)); ram=$((data + bss))
    report "$elf"
    if [ "$flash" -gt "$FLASH_BUDGET" ]; then
        echo "FAIL: $elf: flash $flash bytes exceeds the budget of $FLASH_BUDGET" >&2; fail=1
    fi
    if [ "$ram" -gt "$RAM_BUDGET" ]; then
        echo "FAIL: $elf: static RAM $ram bytes exceeds the budget of $RAM_BUDGET" >&2; fail=1
    fi
    # libgcc's soft-float routines (__addsf3, __fixsfsi, __floatsisf, __fp_*, ...) and libm
    local floats
    floats=$(avr-nm "$elf" | awk '{ print $NF }' |
        grep -E '^__([a-z]+[sdt]f[0-9]?|fp_[a-z_]*|fixuns[sdt]f[a-z]*|float(un)?[sd]i[sdt]f)$|^(sqrt|sin|cos|tan|atan2?|exp|log|pow|fabs|floor|ceil|round|lround|fmod)f?$' || true)
    if [ -n "$floats" ]; then
        echo "FAIL: $elf: floating-point symbols linked: $(echo $floats)" >&2; fail=1
    else
        echo "$elf: no floating-point symbols linked"
    fi
    [ "$fail" -eq 0 ] && echo "$elf: within budget (flash <= $FLASH_BUDGET, data+bss <= $RAM_BUDGET)"
    return "$fail"
}

compare() {
    local a=$1 b=$2 what=${3:-the arduino-cli build} fail=0
    for s in .text .data .bss; do
        local sa sb
        sa=$(section "$a" "$s"); sb=$(section "$b" "$s")
        printf '%-6s %6d (%s)  %6d (%s)\n' "$s" "$sa" "$(basename "$a")" "$sb" "$(basename "$b")"
        [ "$sa" = "$sb" ] || fail=1
    done
    if [ "$fail" -ne 0 ]; then
        echo "FAIL: $what differs from make firmware" >&2
        return 1
    fi
    echo "$what equals make firmware in .text, .data and .bss"
}

case "${1:-}" in
    --check) check "$2" ;;
    --compare) compare "$2" "$3" "${4:-}" ;;
    -*) echo "usage: $0 [--check] ELF | --compare ELF ELF [WHAT]" >&2; exit 2 ;;
    *) report "$1" ;;
esac
