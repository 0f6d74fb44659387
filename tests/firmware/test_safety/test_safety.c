/* test_safety.c: the firmware's safety rules through its byte stream: the time-to-live
 * ceiling, a sequence baseline that never moves backwards, the boot state. */
#include <unity.h> /* first, as in every suite: PlatformIO finds the framework by it */

#include "app_harness.h"

#include "cmdslot.h"
#include "settings.h"

void setUp(void) { ah_setup(); }
void tearDown(void) {}

/* ---- time-to-live ceiling ------------------------------------------------------------ */

static void test_ttl_hard_ceiling_in_the_slot(void)
{
    cmdslot_t s;
    cmdslot_init(&s);
    TEST_ASSERT_TRUE(cmdslot_offer(&s, CMD_DRIVE, 1, 1, 1, 65535, 200, 0));
    TEST_ASSERT_EQUAL_INT(FW_TTL_HARD_MAX_MS, s.ttl_ms);
    TEST_ASSERT_FALSE(cmdslot_tick(&s, FW_TTL_HARD_MAX_MS - 1));
    TEST_ASSERT_TRUE(cmdslot_tick(&s, FW_TTL_HARD_MAX_MS));
    /* a default above the hard limit (a settings bug) is clamped the same way */
    TEST_ASSERT_TRUE(cmdslot_offer(&s, CMD_DRIVE, 2, 1, 1, 0, 60000, 0));
    TEST_ASSERT_EQUAL_INT(FW_TTL_HARD_MAX_MS, s.ttl_ms);
}

/* one DRIVE asking for a minute, then the host dies: the motors stop at max_ttl_ms */
static void test_drive_ttl_clamped_to_max_ttl_and_counted(void)
{
    TEST_ASSERT_EQUAL_INT(FW_TTL_DEFAULT_MAX_MS, app_settings()->config.max_ttl_ms);
    ah_drive(16384, 16384, 60000);
    ah_settle();
    TEST_ASSERT_EQUAL_INT(500, fake_motor[0].permille);
    ah_run_ms(FW_TTL_DEFAULT_MAX_MS - 1);
    TEST_ASSERT_EQUAL_INT(500, fake_motor[0].permille);
    ah_run_ms(1);
    TEST_ASSERT_EQUAL_INT(0, fake_motor[0].permille);
    TEST_ASSERT_EQUAL_INT(0, fake_motor[1].permille);
    cnp_status_t s = ah_status();
    TEST_ASSERT_EQUAL_INT(1, s.ttl_clamped);
    TEST_ASSERT_EQUAL_INT(1, s.ttl_expiries);

    /* RAW_PWM obeys the same ceiling; a TTL at or below it is not counted */
    ah_raw(300, -300, 65535);
    ah_settle();
    ah_run_ms(FW_TTL_DEFAULT_MAX_MS);
    TEST_ASSERT_EQUAL_INT(0, fake_motor[0].permille);
    ah_drive(16384, 16384, FW_TTL_DEFAULT_MAX_MS);
    ah_settle();
    s = ah_status();
    TEST_ASSERT_EQUAL_INT(2, s.ttl_clamped);
}

static void test_max_ttl_is_configured_checked_and_persisted(void)
{
    cnp_set_config_t c = ah_config();
    uint8_t err;
    c.max_ttl_ms = 150;
    c.default_ttl_ms = 100;
    TEST_ASSERT_EQUAL_INT(CNP_MSG_ACK, ah_set_config(&c, &err));
    ah_drive(16384, 16384, 1000);
    ah_settle();
    ah_run_ms(149);
    TEST_ASSERT_EQUAL_INT(500, fake_motor[0].permille);
    ah_run_ms(1);
    TEST_ASSERT_EQUAL_INT(0, fake_motor[0].permille);

    /* a default above the ceiling, a ceiling above the hard limit: refused whole */
    cnp_set_config_t bad = c;
    bad.default_ttl_ms = 151;
    TEST_ASSERT_EQUAL_INT(CNP_MSG_NACK, ah_set_config(&bad, &err));
    TEST_ASSERT_EQUAL_INT(CNP_NACK_ERROR_OUT_OF_RANGE, err);
    bad = c;
    bad.max_ttl_ms = FW_TTL_HARD_MAX_MS + 1;
    TEST_ASSERT_EQUAL_INT(CNP_MSG_NACK, ah_set_config(&bad, &err));
    TEST_ASSERT_EQUAL_INT(CNP_NACK_ERROR_OUT_OF_RANGE, err);
    bad = c;
    bad.default_ttl_ms = 60000; /* the old range allowed a minute */
    bad.max_ttl_ms = FW_TTL_HARD_MAX_MS;
    TEST_ASSERT_EQUAL_INT(CNP_MSG_NACK, ah_set_config(&bad, &err));
    TEST_ASSERT_EQUAL_INT(150, app_settings()->config.max_ttl_ms);

    /* saved with the rest of the configuration, back after a reset */
    ah_send(CNP_MSG_SAVE_CALIBRATION, NULL, 0);
    ah_settle();
    TEST_ASSERT_TRUE(settings_save_pending());
    for (int i = 0; i < 2000 && settings_save_pending(); i++) {
        ah_run_ms(1);
    }
    TEST_ASSERT_FALSE(settings_save_pending());
    fake_board_reset(true);
    app_init();
    TEST_ASSERT_FALSE(app_settings()->config_defaults);
    TEST_ASSERT_EQUAL_INT(150, app_settings()->config.max_ttl_ms);
    TEST_ASSERT_EQUAL_INT(100, app_settings()->config.default_ttl_ms);
}

/* a stored record whose default exceeds its ceiling is not trusted */
static void test_stored_config_with_default_above_ceiling_falls_back(void)
{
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
    TEST_ASSERT_TRUE(back.config_defaults);
    TEST_ASSERT_EQUAL_INT(FW_TTL_DEFAULT_MAX_MS, back.config.max_ttl_ms);
    TEST_ASSERT_TRUE(back.config.default_ttl_ms <= back.config.max_ttl_ms);
}

/* ---- boot state ---------------------------------------------------------------------- */

/* the motors coast from boot until the first command, even with stop_mode brake (the
 * default); a STOP or an expired TTL then stops them in stop_mode */
static void test_boot_coasts_until_the_first_command(void)
{
    TEST_ASSERT_EQUAL_INT(CNP_STOP_MODE_BRAKE, app_settings()->config.stop_mode);
    for (int m = 0; m < 2; m++) {
        TEST_ASSERT_TRUE(fake_motor[m].writes > 0); /* set at boot, not left to chance */
        TEST_ASSERT_EQUAL_INT(0, fake_motor[m].permille);
        TEST_ASSERT_FALSE(fake_motor[m].brake);
    }
    ah_run_ms(100);
    TEST_ASSERT_FALSE(fake_motor[0].brake);
    TEST_ASSERT_FALSE(fake_motor[1].brake);
    /* a configuration change before any command keeps them coasting */
    cnp_set_config_t c = ah_config();
    uint8_t err;
    c.telemetry_period_ms = 50;
    TEST_ASSERT_EQUAL_INT(CNP_MSG_ACK, ah_set_config(&c, &err));
    TEST_ASSERT_FALSE(fake_motor[0].brake);
    ah_drive(16384, 16384, 100);
    ah_settle();
    ah_run_ms(100);
    TEST_ASSERT_EQUAL_INT(0, fake_motor[0].permille);
    TEST_ASSERT_TRUE(fake_motor[0].brake); /* after the first command: stop_mode */
    TEST_ASSERT_TRUE(fake_motor[1].brake);
}

/* ---- watchdog ------------------------------------------------------------------------ */

/* the tick dies (the clock stands still): the loop stops feeding the watchdog, so it resets
 * the MCU instead of running a command whose time-to-live can never expire */
static void test_watchdog_starves_when_the_tick_stops(void)
{
    ah_drive(16384, 16384, 100);
    ah_settle();
    ah_run_ms(10);
    unsigned before = fake_watchdog_kicks;
    TEST_ASSERT_TRUE(before > 0);
    for (int i = 0; i < 20000; i++) { /* many passes, fake_millis frozen */
        app_poll();
    }
    unsigned fed = fake_watchdog_kicks - before;
    TEST_ASSERT_TRUE(fed <= FW_TICK_STALL_PASSES);
    TEST_ASSERT_EQUAL_INT(500, fake_motor[0].permille); /* frozen clock: the TTL never runs out */
    /* the tick comes back: fed again from the next pass on */
    ah_run_ms(1);
    app_poll();
    TEST_ASSERT_TRUE(fake_watchdog_kicks > before + fed);
    /* a running tick with many passes per millisecond is always fed */
    before = fake_watchdog_kicks;
    for (int ms = 0; ms < 20; ms++) {
        for (int i = 0; i < 200; i++) {
            app_poll();
        }
        fake_millis++;
    }
    TEST_ASSERT_EQUAL_INT(before + 20 * 200, fake_watchdog_kicks);
}

/* ---- sequence baseline --------------------------------------------------------------- */

/* DRIVE #100, STOP #50 (a second tool): DRIVE #51 is older than #100 and must not run */
static void test_old_stop_does_not_move_the_baseline_back(void)
{
    ah_seq = 100;
    ah_drive(16384, 16384, 0);
    ah_settle();
    TEST_ASSERT_EQUAL_INT(500, fake_motor[0].permille);
    ah_seq = 50;
    ah_stop();
    ah_settle();
    TEST_ASSERT_EQUAL_INT(0, fake_motor[0].permille); /* the STOP itself is obeyed */
    ah_drive(-16384, -16384, 0);                 /* #51 */
    ah_settle();
    TEST_ASSERT_EQUAL_INT(0, fake_motor[0].permille);
    TEST_ASSERT_EQUAL_INT(CMD_STOPPED, app_slot()->kind);
    TEST_ASSERT_EQUAL_INT(1, app_counters()->stale_drives_dropped);
    /* the main host's next DRIVE (#101) is not locked out */
    ah_seq = 101;
    ah_drive(8192, 8192, 0);
    ah_settle();
    TEST_ASSERT_EQUAL_INT(250, fake_motor[0].permille);
    /* HELLO still resyncs: a new session may start anywhere */
    ah_hello();
    ah_settle();
    ah_seq = 7;
    ah_drive(16384, 16384, 0);
    ah_settle();
    TEST_ASSERT_EQUAL_INT(500, fake_motor[0].permille);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_ttl_hard_ceiling_in_the_slot);
    RUN_TEST(test_drive_ttl_clamped_to_max_ttl_and_counted);
    RUN_TEST(test_max_ttl_is_configured_checked_and_persisted);
    RUN_TEST(test_stored_config_with_default_above_ceiling_falls_back);
    RUN_TEST(test_old_stop_does_not_move_the_baseline_back);
    RUN_TEST(test_boot_coasts_until_the_first_command);
    RUN_TEST(test_watchdog_starves_when_the_tick_stops);
    return UNITY_END();
}
