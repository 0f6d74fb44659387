/* settings.c: EEPROM records (version, length, payload, CRC-16) and the non-blocking writer.
 * The payloads use the protocol's own encodings (CONFIG, CALIBRATION) so there is one codec. */
#include "settings.h"

#include "board.h"
#include "fw_config.h"
#include "proto/cnp_frame.h"

/* A worst-case main-loop pass stays short: the writer reads at most this many bytes. */
#define READS_PER_POLL 8u

typedef enum { WRITER_IDLE = 0, WRITER_WRITING, WRITER_VERIFYING } writer_state_t;

static uint8_t image[SETTINGS_IMAGE_SIZE];
static writer_state_t writer;
static uint8_t writer_pos;
static bool save_requested; /* a SAVE waits for its result (the boot counter write does not) */

void settings_default_config(cnp_config_t *c)
{
    c->telemetry_period_ms = 20;
    c->default_ttl_ms = 200;
    c->stop_mode = CNP_STOP_MODE_BRAKE;
    c->encoder_mode = CNP_ENCODER_MODE_SINGLE_CHANNEL;
    c->control_mode = CNP_CONTROL_MODE_OPEN_LOOP;
    c->ticks_per_rev = FW_DEFAULT_TICKS_PER_REV;
    c->max_speed_tps = FW_DEFAULT_MAX_SPEED_TPS;
    c->kp = 128; /* 0.5 permille per tick/s */
    c->ki = 256; /* 1.0 permille per tick */
    c->max_ttl_ms = FW_TTL_DEFAULT_MAX_MS;
    c->encoder_polarity = 0;
    c->ramp_pwm_per_ms = FW_RAMP_DEFAULT_PWM_PER_MS;
    c->min_edge_us = (uint16_t)FW_EDGE_MIN_DEFAULT_US;
}

bool settings_config_valid(const cnp_config_t *c)
{
    return cnp_config_valid(c) && c->max_ttl_ms <= FW_TTL_HARD_MAX_MS &&
           c->default_ttl_ms <= c->max_ttl_ms;
}

void settings_default_calib(calib_branch_t calib[CALIB_BRANCHES])
{
    for (uint8_t i = 0; i < CALIB_BRANCHES; i++) {
        calib_default(&calib[i]);
    }
}

static void record_seal(uint8_t *rec, uint8_t payload_len)
{
    rec[0] = SETTINGS_VERSION;
    rec[1] = payload_len;
    uint16_t crc = cnp_crc16(rec, 2u + payload_len);
    rec[2u + payload_len] = (uint8_t)crc;
    rec[3u + payload_len] = (uint8_t)(crc >> 8);
}

/* The payload if version, length and CRC hold, else NULL. */
static const uint8_t *record_open(const uint8_t *rec, uint8_t payload_len)
{
    if (rec[0] != SETTINGS_VERSION || rec[1] != payload_len) {
        return NULL;
    }
    uint16_t crc = cnp_crc16(rec, 2u + payload_len);
    uint16_t stored = (uint16_t)(rec[2u + payload_len] | ((uint16_t)rec[3u + payload_len] << 8));
    return crc == stored ? rec + 2 : NULL;
}

static void serialise_resets(uint16_t resets, uint8_t *img)
{
    uint8_t *rec = img + SETTINGS_RESETS_ADDR;
    rec[2] = (uint8_t)resets;
    rec[3] = (uint8_t)(resets >> 8);
    record_seal(rec, SETTINGS_RESETS_PAYLOAD);
}

void settings_serialise(const settings_t *s, uint8_t *img)
{
    serialise_resets(s->resets, img);

    uint8_t *rec = img + SETTINGS_CONFIG_ADDR;
    cnp_config_pack(&s->config, rec + 2);
    record_seal(rec, SETTINGS_CONFIG_PAYLOAD);

    rec = img + SETTINGS_CALIB_ADDR;
    for (uint8_t i = 0; i < CALIB_BRANCHES; i++) {
        const calib_branch_t *b = &s->calib[i];
        cnp_calibration_t m = {
            .branch = i, .c0 = b->c[0], .c1 = b->c[1], .c2 = b->c[2], .c3 = b->c[3],
            .deadband_pwm = b->deadband_pwm,
        };
        cnp_calibration_pack(&m, rec + 2 + i * CNP_CALIBRATION_LEN);
    }
    record_seal(rec, SETTINGS_CALIB_PAYLOAD);
}

static bool parse_calib(calib_branch_t calib[CALIB_BRANCHES], const uint8_t *payload)
{
    for (uint8_t i = 0; i < CALIB_BRANCHES; i++) {
        cnp_calibration_t m;
        if (!cnp_calibration_unpack(payload + i * CNP_CALIBRATION_LEN, CNP_CALIBRATION_LEN, &m) ||
            !cnp_calibration_valid(&m) || m.branch != i) {
            return false;
        }
    }
    for (uint8_t i = 0; i < CALIB_BRANCHES; i++) {
        cnp_calibration_t m;
        cnp_calibration_unpack(payload + i * CNP_CALIBRATION_LEN, CNP_CALIBRATION_LEN, &m);
        calib[i].c[0] = m.c0;
        calib[i].c[1] = m.c1;
        calib[i].c[2] = m.c2;
        calib[i].c[3] = m.c3;
        calib[i].deadband_pwm = m.deadband_pwm;
    }
    return true;
}

void settings_parse(settings_t *s, const uint8_t *img)
{
    const uint8_t *p = record_open(img + SETTINGS_RESETS_ADDR, SETTINGS_RESETS_PAYLOAD);
    s->resets = p ? (uint16_t)(p[0] | ((uint16_t)p[1] << 8)) : 0;

    cnp_config_t c;
    p = record_open(img + SETTINGS_CONFIG_ADDR, SETTINGS_CONFIG_PAYLOAD);
    s->config_defaults = !(p && cnp_config_unpack(p, SETTINGS_CONFIG_PAYLOAD, &c) &&
                           settings_config_valid(&c));
    if (s->config_defaults) {
        settings_default_config(&s->config);
    } else {
        s->config = c;
    }

    p = record_open(img + SETTINGS_CALIB_ADDR, SETTINGS_CALIB_PAYLOAD);
    s->calib_defaults = !(p && parse_calib(s->calib, p));
    if (s->calib_defaults) {
        settings_default_calib(s->calib);
    }
}

static void writer_start(void)
{
    writer = WRITER_WRITING;
    writer_pos = 0;
}

void settings_load(settings_t *s)
{
    for (uint16_t i = 0; i < SETTINGS_IMAGE_SIZE; i++) {
        image[i] = board_eeprom_read((uint16_t)i);
    }
    settings_parse(s, image);
    if (s->resets != UINT16_MAX) {
        s->resets++;
    }
    /* only the counter changes in the image, so only its bytes get written */
    serialise_resets(s->resets, image);
    save_requested = false;
    writer_start();
}

bool settings_save_start(const settings_t *s)
{
    if (save_requested) {
        return false;
    }
    settings_serialise(s, image);
    save_requested = true;
    writer_start();
    return true;
}

bool settings_save_pending(void)
{
    return save_requested;
}

settings_save_result_t settings_poll(void)
{
    if (writer == WRITER_IDLE || !board_eeprom_ready()) {
        return SETTINGS_SAVE_NONE;
    }
    for (uint8_t n = 0; n < READS_PER_POLL; n++) {
        if (writer_pos >= SETTINGS_IMAGE_SIZE) {
            if (writer == WRITER_WRITING) {
                writer = WRITER_VERIFYING;
                writer_pos = 0;
                return SETTINGS_SAVE_NONE;
            }
            writer = WRITER_IDLE;
            if (!save_requested) {
                return SETTINGS_SAVE_NONE;
            }
            save_requested = false;
            return SETTINGS_SAVE_OK;
        }
        uint8_t have = board_eeprom_read(writer_pos);
        if (have != image[writer_pos]) {
            if (writer == WRITER_WRITING) {
                board_eeprom_write(writer_pos, image[writer_pos]);
                writer_pos++;
                return SETTINGS_SAVE_NONE; /* the cell is busy for about 3.4 ms now */
            }
            writer = WRITER_IDLE;
            if (!save_requested) {
                return SETTINGS_SAVE_NONE;
            }
            save_requested = false;
            return SETTINGS_SAVE_FAILED;
        }
        writer_pos++;
    }
    return SETTINGS_SAVE_NONE;
}
