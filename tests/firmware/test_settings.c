/* test_settings.c: EEPROM records: defaults on blank/corrupt/old-version data, round trip,
 * the reset counter, the non-blocking writer and its read-back check. */
#include "fwtest.h"

#include "fake_board.h"
#include "settings.h"

static int setup(void **state)
{
    (void)state;
    fake_board_reset(false);
    return 0;
}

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
    for (int i = 0; i < 4; i++) {
        s->calib[i].c[0] = -12345 * (i + 1);
        s->calib[i].c[1] = 65536000 + i;
        s->calib[i].c[2] = INT32_MIN + i;
        s->calib[i].c[3] = INT32_MAX - i;
        s->calib[i].deadband_pwm = (uint16_t)(100 + i);
    }
}

static void test_blank_eeprom_gives_defaults(void **state)
{
    (void)state;
    settings_t s;
    settings_load(&s);
    assert_true(s.config_defaults);
    assert_true(s.calib_defaults);
    assert_int_equal(s.config.telemetry_period_ms, 20);
    assert_int_equal(s.calib[0].c[1], 1000 << 16);
    assert_int_equal(s.resets, 1);
}

static void test_round_trip_and_reset_counter(void **state)
{
    (void)state;
    settings_t s;
    settings_load(&s);
    custom(&s);
    assert_true(settings_save_start(&s));
    assert_false(settings_save_start(&s)); /* busy until this one is done */
    assert_int_equal(run_writer(2000), SETTINGS_SAVE_OK);
    assert_false(settings_save_pending());

    settings_t r;
    settings_load(&r);
    run_writer(100);
    assert_false(r.config_defaults);
    assert_false(r.calib_defaults);
    assert_memory_equal(&r.config, &s.config, sizeof r.config);
    for (int i = 0; i < 4; i++) {
        assert_memory_equal(r.calib[i].c, s.calib[i].c, sizeof r.calib[i].c);
        assert_int_equal(r.calib[i].deadband_pwm, s.calib[i].deadband_pwm);
    }
    assert_int_equal(r.resets, 2);
    settings_load(&r);
    run_writer(100);
    assert_int_equal(r.resets, 3);
}

static void test_one_flipped_bit_restores_that_record_only(void **state)
{
    (void)state;
    settings_t s;
    settings_load(&s);
    custom(&s);
    settings_save_start(&s);
    assert_int_equal(run_writer(2000), SETTINGS_SAVE_OK);

    fake_eeprom[SETTINGS_CONFIG_ADDR + 5] ^= 0x04;
    settings_t r;
    settings_load(&r);
    assert_true(r.config_defaults);
    assert_false(r.calib_defaults);
    assert_int_equal(r.config.telemetry_period_ms, 20);
    assert_int_equal(r.calib[2].deadband_pwm, 102);

    fake_eeprom[SETTINGS_CALIB_ADDR + 40] ^= 0x80;
    settings_load(&r);
    assert_true(r.calib_defaults);
    assert_int_equal(r.calib[2].deadband_pwm, 0);
}

static void test_other_version_gives_defaults(void **state)
{
    (void)state;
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
    assert_true(r.config_defaults);
    assert_false(r.calib_defaults);
}

static void test_valid_crc_but_out_of_range_value_refused(void **state)
{
    (void)state;
    settings_t s;
    settings_load(&s);
    custom(&s);
    s.config.stop_mode = 7; /* sealed with a good CRC, but not a stop mode */
    uint8_t img[SETTINGS_IMAGE_SIZE];
    settings_serialise(&s, img);
    settings_t r;
    settings_parse(&r, img);
    assert_true(r.config_defaults);
}

static void test_writer_waits_for_ready_and_skips_equal_bytes(void **state)
{
    (void)state;
    settings_t s;
    settings_load(&s);
    run_writer(100);
    custom(&s);
    fake_eeprom_busy_polls = 3;
    unsigned before = fake_eeprom_writes;
    settings_save_start(&s);
    assert_int_equal(settings_poll(), SETTINGS_SAVE_NONE);
    assert_int_equal(fake_eeprom_writes, before + 1);
    for (int i = 0; i < 3; i++) { /* busy: no write */
        settings_poll();
        assert_int_equal(fake_eeprom_writes, before + 1);
    }
    assert_int_equal(run_writer(5000), SETTINGS_SAVE_OK);
    /* saving the same again writes nothing */
    before = fake_eeprom_writes;
    settings_save_start(&s);
    assert_int_equal(run_writer(5000), SETTINGS_SAVE_OK);
    assert_int_equal(fake_eeprom_writes, before);
}

static void test_failed_write_is_reported(void **state)
{
    (void)state;
    settings_t s;
    settings_load(&s);
    run_writer(100);
    custom(&s);
    fake_eeprom_stuck_addr = SETTINGS_CALIB_ADDR + 10;
    settings_save_start(&s);
    assert_int_equal(run_writer(5000), SETTINGS_SAVE_FAILED);
    assert_false(settings_save_pending());
    settings_t r;
    settings_load(&r);
    assert_true(r.calib_defaults); /* the broken record is not trusted */
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup(test_blank_eeprom_gives_defaults, setup),
        cmocka_unit_test_setup(test_round_trip_and_reset_counter, setup),
        cmocka_unit_test_setup(test_one_flipped_bit_restores_that_record_only, setup),
        cmocka_unit_test_setup(test_other_version_gives_defaults, setup),
        cmocka_unit_test_setup(test_valid_crc_but_out_of_range_value_refused, setup),
        cmocka_unit_test_setup(test_writer_waits_for_ready_and_skips_equal_bytes, setup),
        cmocka_unit_test_setup(test_failed_write_is_reported, setup),
    };
    return cmocka_run_group_tests_name("settings", tests, NULL, NULL);
}
