/* test_safety.c: the firmware's safety rules through its byte stream: the time-to-live
 * ceiling, a sequence baseline that never moves backwards, the boot state. */
#include "app_harness.h"

#include "cmdslot.h"
#include "settings.h"

/* ---- time-to-live ceiling ------------------------------------------------------------ */

static void test_ttl_hard_ceiling_in_the_slot(void **state)
{
    (void)state;
    cmdslot_t s;
    cmdslot_init(&s);
    assert_true(cmdslot_offer(&s, CMD_DRIVE, 1, 1, 1, 65535, 200, 0));
    assert_int_equal(s.ttl_ms, FW_TTL_HARD_MAX_MS);
    assert_false(cmdslot_tick(&s, FW_TTL_HARD_MAX_MS - 1));
    assert_true(cmdslot_tick(&s, FW_TTL_HARD_MAX_MS));
    /* a default above the hard limit (a settings bug) is clamped the same way */
    assert_true(cmdslot_offer(&s, CMD_DRIVE, 2, 1, 1, 0, 60000, 0));
    assert_int_equal(s.ttl_ms, FW_TTL_HARD_MAX_MS);
}

/* one DRIVE asking for a minute, then the host dies: the motors stop at max_ttl_ms */
static void test_drive_ttl_clamped_to_max_ttl_and_counted(void **state)
{
    (void)state;
    assert_int_equal(app_settings()->config.max_ttl_ms, FW_TTL_DEFAULT_MAX_MS);
    ah_drive(16384, 16384, 60000);
    ah_settle();
    assert_int_equal(fake_motor[0].permille, 500);
    ah_run_ms(FW_TTL_DEFAULT_MAX_MS - 1);
    assert_int_equal(fake_motor[0].permille, 500);
    ah_run_ms(1);
    assert_int_equal(fake_motor[0].permille, 0);
    assert_int_equal(fake_motor[1].permille, 0);
    cnp_status_t s = ah_status();
    assert_int_equal(s.ttl_clamped, 1);
    assert_int_equal(s.ttl_expiries, 1);

    /* RAW_PWM obeys the same ceiling; a TTL at or below it is not counted */
    ah_raw(300, -300, 65535);
    ah_settle();
    ah_run_ms(FW_TTL_DEFAULT_MAX_MS);
    assert_int_equal(fake_motor[0].permille, 0);
    ah_drive(16384, 16384, FW_TTL_DEFAULT_MAX_MS);
    ah_settle();
    s = ah_status();
    assert_int_equal(s.ttl_clamped, 2);
}

static void test_max_ttl_is_configured_checked_and_persisted(void **state)
{
    (void)state;
    cnp_set_config_t c = ah_config();
    uint8_t err;
    c.max_ttl_ms = 150;
    c.default_ttl_ms = 100;
    assert_int_equal(ah_set_config(&c, &err), CNP_MSG_ACK);
    ah_drive(16384, 16384, 1000);
    ah_settle();
    ah_run_ms(149);
    assert_int_equal(fake_motor[0].permille, 500);
    ah_run_ms(1);
    assert_int_equal(fake_motor[0].permille, 0);

    /* a default above the ceiling, a ceiling above the hard limit: refused whole */
    cnp_set_config_t bad = c;
    bad.default_ttl_ms = 151;
    assert_int_equal(ah_set_config(&bad, &err), CNP_MSG_NACK);
    assert_int_equal(err, CNP_NACK_ERROR_OUT_OF_RANGE);
    bad = c;
    bad.max_ttl_ms = FW_TTL_HARD_MAX_MS + 1;
    assert_int_equal(ah_set_config(&bad, &err), CNP_MSG_NACK);
    assert_int_equal(err, CNP_NACK_ERROR_OUT_OF_RANGE);
    bad = c;
    bad.default_ttl_ms = 60000; /* the old range allowed a minute */
    bad.max_ttl_ms = FW_TTL_HARD_MAX_MS;
    assert_int_equal(ah_set_config(&bad, &err), CNP_MSG_NACK);
    assert_int_equal(app_settings()->config.max_ttl_ms, 150);

    /* saved with the rest of the configuration, back after a reset */
    ah_send(CNP_MSG_SAVE_CALIBRATION, NULL, 0);
    ah_settle();
    assert_true(settings_save_pending());
    for (int i = 0; i < 2000 && settings_save_pending(); i++) {
        ah_run_ms(1);
    }
    assert_false(settings_save_pending());
    fake_board_reset(true);
    app_init();
    assert_false(app_settings()->config_defaults);
    assert_int_equal(app_settings()->config.max_ttl_ms, 150);
    assert_int_equal(app_settings()->config.default_ttl_ms, 100);
}

/* a stored record whose default exceeds its ceiling is not trusted */
static void test_stored_config_with_default_above_ceiling_falls_back(void **state)
{
    (void)state;
    settings_t s;
    settings_default_config(&s.config);
    settings_default_calib(s.calib);
    s.resets = 3;
    s.config.max_ttl_ms = 100;
    s.config.default_ttl_ms = 200;
    uint8_t image[SETTINGS_IMAGE_SIZE];
    settings_serialise(&s, image);
    settings_t back;
    settings_parse(&back, image);
    assert_true(back.config_defaults);
    assert_int_equal(back.config.max_ttl_ms, FW_TTL_DEFAULT_MAX_MS);
    assert_true(back.config.default_ttl_ms <= back.config.max_ttl_ms);
}

/* ---- boot state ---------------------------------------------------------------------- */

/* the motors coast from boot until the first command, even with stop_mode brake (the
 * default); a STOP or an expired TTL then stops them in stop_mode */
static void test_boot_coasts_until_the_first_command(void **state)
{
    (void)state;
    assert_int_equal(app_settings()->config.stop_mode, CNP_STOP_MODE_BRAKE);
    for (int m = 0; m < 2; m++) {
        assert_true(fake_motor[m].writes > 0); /* set at boot, not left to chance */
        assert_int_equal(fake_motor[m].permille, 0);
        assert_false(fake_motor[m].brake);
    }
    ah_run_ms(100);
    assert_false(fake_motor[0].brake);
    assert_false(fake_motor[1].brake);
    /* a configuration change before any command keeps them coasting */
    cnp_set_config_t c = ah_config();
    uint8_t err;
    c.telemetry_period_ms = 50;
    assert_int_equal(ah_set_config(&c, &err), CNP_MSG_ACK);
    assert_false(fake_motor[0].brake);
    ah_drive(16384, 16384, 100);
    ah_settle();
    ah_run_ms(100);
    assert_int_equal(fake_motor[0].permille, 0);
    assert_true(fake_motor[0].brake); /* after the first command: stop_mode */
    assert_true(fake_motor[1].brake);
}

/* ---- sequence baseline --------------------------------------------------------------- */

/* DRIVE #100, STOP #50 (a second tool): DRIVE #51 is older than #100 and must not run */
static void test_old_stop_does_not_move_the_baseline_back(void **state)
{
    (void)state;
    ah_seq = 100;
    ah_drive(16384, 16384, 0);
    ah_settle();
    assert_int_equal(fake_motor[0].permille, 500);
    ah_seq = 50;
    ah_stop();
    ah_settle();
    assert_int_equal(fake_motor[0].permille, 0); /* the STOP itself is obeyed */
    ah_drive(-16384, -16384, 0);                 /* #51 */
    ah_settle();
    assert_int_equal(fake_motor[0].permille, 0);
    assert_int_equal(app_slot()->kind, CMD_STOPPED);
    assert_int_equal(app_counters()->stale_drives_dropped, 1);
    /* the main host's next DRIVE (#101) is not locked out */
    ah_seq = 101;
    ah_drive(8192, 8192, 0);
    ah_settle();
    assert_int_equal(fake_motor[0].permille, 250);
    /* HELLO still resyncs: a new session may start anywhere */
    ah_hello();
    ah_settle();
    ah_seq = 7;
    ah_drive(16384, 16384, 0);
    ah_settle();
    assert_int_equal(fake_motor[0].permille, 500);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_ttl_hard_ceiling_in_the_slot),
        cmocka_unit_test_setup(test_drive_ttl_clamped_to_max_ttl_and_counted, ah_setup),
        cmocka_unit_test_setup(test_max_ttl_is_configured_checked_and_persisted, ah_setup),
        cmocka_unit_test(test_stored_config_with_default_above_ceiling_falls_back),
        cmocka_unit_test_setup(test_old_stop_does_not_move_the_baseline_back, ah_setup),
        cmocka_unit_test_setup(test_boot_coasts_until_the_first_command, ah_setup),
    };
    return cmocka_run_group_tests_name("safety", tests, NULL, NULL);
}
