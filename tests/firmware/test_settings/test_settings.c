/* test_settings.c: EEPROM records: defaults on blank/corrupt/old-version data, round trip,
 * the reset counter, the non-blocking writer and its read-back check. */
#include <unity.h>

#include "fwtest.h"

#include "fake_board.h"
#include "settings.h"

void setUp(void)
{
    fake_board_reset(false);
}

void tearDown(void) {}

/* poll the writer until it idles; returns the last non-NONE result */
static settings_save_result_t run_writer(unsigned max_polls)
{
    settings_save_result_t last = SETTINGS_SAVE_NONE;
    for (unsigned i = 0; i < max_polls; i++) {
        settings_save_result_t r = settings_poll();
        if (r != SETTINGS_SAVE_NONE) {
            last = r;
        }
    }
    return last;
}

static void custom(settings_t *s)
{
    s->config.telemetry_period_ms = 50;
    s->config.default_ttl_ms = 333;
    s->config.stop_mode = CNP_STOP_MODE_COAST;
    s->config.encoder_mode = CNP_ENCODER_MODE_QUADRATURE;
    s->config.control_mode = CNP_CONTROL_MODE_CLOSED_LOOP;
    s->config.ticks_per_rev = 360;
    s->config.max_speed_tps = 2400;
    s->config.kp = 77;
    s->config.ki = 99;
    s->config.max_ttl_ms = 1500;
    s->config.encoder_polarity = CNP_ENCODER_POLARITY_RIGHT_INVERTED;
    s->config.ramp_pwm_per_ms = 37;
    for (int i = 0; i < 4; i++) {
        s->calib[i].c[0] = -12345 * (i + 1);
        s->calib[i].c[1] = 65536000 + i;
        s->calib[i].c[2] = INT32_MIN + i;
        s->calib[i].c[3] = INT32_MAX - i;
        s->calib[i].deadband_pwm = (uint16_t)(100 + i);
    }
}

static void test_blank_eeprom_gives_defaults(void)
{
    settings_t s;
    settings_load(&s);
    TEST_ASSERT_TRUE(s.config_defaults);
    TEST_ASSERT_TRUE(s.calib_defaults);
    TEST_ASSERT_EQUAL_INT(20, s.config.telemetry_period_ms);
    TEST_ASSERT_EQUAL_INT(1000 << 16, s.calib[0].c[1]);
    TEST_ASSERT_EQUAL_INT(1, s.resets);
}

static void test_round_trip_and_reset_counter(void)
{
    settings_t s;
    settings_load(&s);
    custom(&s);
    TEST_ASSERT_TRUE(settings_save_start(&s));
    TEST_ASSERT_FALSE(settings_save_start(&s)); /* busy until this one is done */
    TEST_ASSERT_EQUAL_INT(SETTINGS_SAVE_OK, run_writer(2000));
    TEST_ASSERT_FALSE(settings_save_pending());

    settings_t r;
    settings_load(&r);
    run_writer(100);
    TEST_ASSERT_FALSE(r.config_defaults);
    TEST_ASSERT_FALSE(r.calib_defaults);
    /* every field equal: compared in the wire encoding (the struct has padding now) */
    uint8_t want[CNP_CONFIG_LEN], got[CNP_CONFIG_LEN];
    cnp_config_pack(&s.config, want);
    cnp_config_pack(&r.config, got);
    FW_ASSERT_BYTES(want, got, sizeof got);
    for (int i = 0; i < 4; i++) {
        FW_ASSERT_BYTES(s.calib[i].c, r.calib[i].c, sizeof r.calib[i].c);
        TEST_ASSERT_EQUAL_INT(s.calib[i].deadband_pwm, r.calib[i].deadband_pwm);
    }
    TEST_ASSERT_EQUAL_INT(2, r.resets);
    settings_load(&r);
    run_writer(100);
    TEST_ASSERT_EQUAL_INT(3, r.resets);
}

static void test_one_flipped_bit_restores_that_record_only(void)
{
    settings_t s;
    settings_load(&s);
    custom(&s);
    settings_save_start(&s);
    TEST_ASSERT_EQUAL_INT(SETTINGS_SAVE_OK, run_writer(2000));

    fake_eeprom[SETTINGS_CONFIG_ADDR + 5] ^= 0x04;
    settings_t r;
    settings_load(&r);
    TEST_ASSERT_TRUE(r.config_defaults);
    TEST_ASSERT_FALSE(r.calib_defaults);
    TEST_ASSERT_EQUAL_INT(20, r.config.telemetry_period_ms);
    TEST_ASSERT_EQUAL_INT(102, r.calib[2].deadband_pwm);

    fake_eeprom[SETTINGS_CALIB_ADDR + 40] ^= 0x80;
    settings_load(&r);
    TEST_ASSERT_TRUE(r.calib_defaults);
    TEST_ASSERT_EQUAL_INT(0, r.calib[2].deadband_pwm);
}

static void test_other_version_gives_defaults(void)
{
    settings_t s;
    settings_load(&s);
    custom(&s);
    uint8_t img[SETTINGS_IMAGE_SIZE];
    settings_serialise(&s, img);
    /* the same payload sealed as the next version: a correct CRC, but not ours */
    img[SETTINGS_CONFIG_ADDR] = SETTINGS_VERSION + 1u;
    uint16_t crc = cnp_crc16(img + SETTINGS_CONFIG_ADDR, 2 + SETTINGS_CONFIG_PAYLOAD);
    img[SETTINGS_CONFIG_ADDR + 2 + SETTINGS_CONFIG_PAYLOAD] = (uint8_t)crc;
    img[SETTINGS_CONFIG_ADDR + 3 + SETTINGS_CONFIG_PAYLOAD] = (uint8_t)(crc >> 8);
    settings_t r;
    settings_parse(&r, img);
    TEST_ASSERT_TRUE(r.config_defaults);
    TEST_ASSERT_FALSE(r.calib_defaults);
}

static void test_valid_crc_but_out_of_range_value_refused(void)
{
    settings_t s;
    settings_load(&s);
    custom(&s);
    s.config.stop_mode = 7; /* sealed with a good CRC, but not a stop mode */
    uint8_t img[SETTINGS_IMAGE_SIZE];
    settings_serialise(&s, img);
    settings_t r;
    settings_parse(&r, img);
    TEST_ASSERT_TRUE(r.config_defaults);
}

static void test_writer_waits_for_ready_and_skips_equal_bytes(void)
{
    settings_t s;
    settings_load(&s);
    run_writer(100);
    custom(&s);
    fake_eeprom_busy_polls = 3;
    unsigned before = fake_eeprom_writes;
    settings_save_start(&s);
    TEST_ASSERT_EQUAL_INT(SETTINGS_SAVE_NONE, settings_poll());
    TEST_ASSERT_EQUAL_INT(before + 1, fake_eeprom_writes);
    for (int i = 0; i < 3; i++) { /* busy: no write */
        settings_poll();
        TEST_ASSERT_EQUAL_INT(before + 1, fake_eeprom_writes);
    }
    TEST_ASSERT_EQUAL_INT(SETTINGS_SAVE_OK, run_writer(5000));
    /* saving the same again writes nothing */
    before = fake_eeprom_writes;
    settings_save_start(&s);
    TEST_ASSERT_EQUAL_INT(SETTINGS_SAVE_OK, run_writer(5000));
    TEST_ASSERT_EQUAL_INT(before, fake_eeprom_writes);
}

static void test_failed_write_is_reported(void)
{
    settings_t s;
    settings_load(&s);
    run_writer(100);
    custom(&s);
    fake_eeprom_stuck_addr = SETTINGS_CALIB_ADDR + 10;
    settings_save_start(&s);
    TEST_ASSERT_EQUAL_INT(SETTINGS_SAVE_FAILED, run_writer(5000));
    TEST_ASSERT_FALSE(settings_save_pending());
    settings_t r;
    settings_load(&r);
    TEST_ASSERT_TRUE(r.calib_defaults); /* the broken record is not trusted */
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_blank_eeprom_gives_defaults);
    RUN_TEST(test_round_trip_and_reset_counter);
    RUN_TEST(test_one_flipped_bit_restores_that_record_only);
    RUN_TEST(test_other_version_gives_defaults);
    RUN_TEST(test_valid_crc_but_out_of_range_value_refused);
    RUN_TEST(test_writer_waits_for_ready_and_skips_equal_bytes);
    RUN_TEST(test_failed_write_is_reported);
    return UNITY_END();
}
