/* settings.h: configuration and calibration, kept in EEPROM as versioned records with a
 * CRC-16 each, restored to compiled-in defaults on any mismatch; plus the reset counter.
 * Saving is non-blocking: the main loop polls the writer one byte at a time. */
#ifndef SETTINGS_H
#define SETTINGS_H

#include <stdbool.h>
#include <stdint.h>

#include "calib.h"
#include "proto/cnp_messages.h"

#ifdef __cplusplus
extern "C" {
#endif

#define SETTINGS_VERSION 3u

/* EEPROM layout: three records back to back, each version, length, payload, CRC-16 LE
 * (CRC over version, length and payload). */
#define SETTINGS_RESETS_ADDR 0u
#define SETTINGS_RESETS_PAYLOAD 2u
#define SETTINGS_CONFIG_ADDR (SETTINGS_RESETS_ADDR + 4u + SETTINGS_RESETS_PAYLOAD)
#define SETTINGS_CONFIG_PAYLOAD CNP_CONFIG_LEN
#define SETTINGS_CALIB_ADDR (SETTINGS_CONFIG_ADDR + 4u + SETTINGS_CONFIG_PAYLOAD)
#define SETTINGS_CALIB_PAYLOAD (CALIB_BRANCHES * CNP_CALIBRATION_LEN)
#define SETTINGS_IMAGE_SIZE (SETTINGS_CALIB_ADDR + 4u + SETTINGS_CALIB_PAYLOAD)

typedef struct {
    cnp_config_t config;
    calib_branch_t calib[CALIB_BRANCHES];
    bool config_defaults; /* EEPROM config record was missing or corrupt at boot */
    bool calib_defaults;  /* same for the calibration record */
    uint16_t resets;      /* boots counted in EEPROM, this one included */
} settings_t;

typedef enum {
    SETTINGS_SAVE_NONE = 0, /* nothing finished since the last poll */
    SETTINGS_SAVE_OK,       /* a requested save is written and read back equal */
    SETTINGS_SAVE_FAILED,   /* read-back differed */
} settings_save_result_t;

void settings_default_config(cnp_config_t *c);
/* The protocol's ranges plus what they cannot say: default_ttl_ms <= max_ttl_ms <= the hard
 * ceiling. */
bool settings_config_valid(const cnp_config_t *c);
void settings_default_calib(calib_branch_t calib[CALIB_BRANCHES]);

/* Reads the records (falls back to defaults per record), counts this boot and starts
 * writing the reset counter back. */
void settings_load(settings_t *s);

/* Snapshot config and calibration and start writing them; false while an earlier
 * requested save is still in progress (the boot counter write is simply restarted). */
bool settings_save_start(const settings_t *s);
bool settings_save_pending(void);

/* Advance the writer by at most one byte write or a few reads; report a finished save. */
settings_save_result_t settings_poll(void);

/* Record codec, exposed for the tests: serialise into image (SETTINGS_IMAGE_SIZE bytes) and
 * parse from it. settings_parse sets the *_defaults flags for records that fail checks. */
void settings_serialise(const settings_t *s, uint8_t *image);
void settings_parse(settings_t *s, const uint8_t *image);

#ifdef __cplusplus
}
#endif

#endif
