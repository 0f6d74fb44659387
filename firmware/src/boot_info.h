/* boot_info.h: what the firmware can tell about its last reset and its brown-out setting,
 * decoded from raw register and flash values. Hardware-free: the board layer reads the raw
 * values, this decides what they mean (and is tested natively). */
#ifndef BOOT_INFO_H
#define BOOT_INFO_H

#include <stdbool.h>
#include <stdint.h>

/* MCUSR bits: 0 power-on, 1 external, 2 brown-out, 3 watchdog; bit 7: not known. */
#define BOOT_RESET_FLAGS 0x0Fu
#define BOOT_RESET_UNKNOWN 0x80u

/* The word at the end of flash where optiboot keeps its version (major << 8 | minor);
 * 0xFFFF when erased (no optiboot). */
#define BOOT_OPTIBOOT_VERSION_ADDR 0x7FFEu

/* Optiboot clears MCUSR before it starts the sketch. From version 4.6 on it hands the value
 * over in r2; the stock UNO's optiboot (4.4) does not, and leaves r2 holding whatever it held.
 * So: MCUSR itself when something is left in it (no bootloader, or one that does not clear
 * it); r2 when the bootloader's version word says it passes it; otherwise unknown. */
static inline uint8_t boot_reset_cause(uint8_t mcusr, uint8_t r2, uint16_t loader_version)
{
    if ((mcusr & BOOT_RESET_FLAGS) != 0) {
        return (uint8_t)(mcusr & BOOT_RESET_FLAGS);
    }
    uint8_t major = (uint8_t)(loader_version >> 8), minor = (uint8_t)loader_version;
    bool hands_over = loader_version != 0xFFFFu && (major > 4 || (major == 4 && minor >= 6));
    if (hands_over && (r2 & BOOT_RESET_FLAGS) != 0) {
        return (uint8_t)(r2 & BOOT_RESET_FLAGS);
    }
    return BOOT_RESET_UNKNOWN;
}

/* Brown-out detector level from the extended fuse (BODLEVEL, bits 2..0, ATmega328P):
 * 111 off, 110 1.8 V, 101 2.7 V (the stock UNO), 100 4.3 V; 0xFFFF for the reserved codes. */
static inline uint16_t boot_bod_mv(uint8_t efuse)
{
    switch (efuse & 7u) {
    case 7u: return 0u;
    case 6u: return 1800u;
    case 5u: return 2700u;
    case 4u: return 4300u;
    default: return 0xFFFFu;
    }
}

#endif
