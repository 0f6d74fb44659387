/* test_ramp.c: the slew limit through the byte stream: a rising PWM climbs ramp_pwm_per_ms each
 * millisecond, a reversal brakes at zero before it rises the other way, and a STOP, a TTL
 * expiry or a falling command cut at once. */
#include <unity.h> /* first, as in every suite: PlatformIO finds the framework by it */

#include "app_harness.h"

#include "settings.h"

void setUp(void) { ah_setup(); }
void tearDown(void) {}

/* full forward from standstill: FW_RAMP_DEFAULT_PWM_PER_MS a millisecond, never more */
static void test_rise_is_limited(void)
{
    TEST_ASSERT_EQUAL_INT(FW_RAMP_DEFAULT_PWM_PER_MS, app_settings()->config.ramp_pwm_per_ms);
    ah_raw(1000, -1000, 300);
    ah_settle();
    TEST_ASSERT_EQUAL_INT(FW_RAMP_DEFAULT_PWM_PER_MS, fake_motor[0].permille); /* at once */
    TEST_ASSERT_EQUAL_INT(-(int)FW_RAMP_DEFAULT_PWM_PER_MS, fake_motor[1].permille);
    int16_t last = fake_motor[0].permille;
    unsigned ms = 0;
    while (fake_motor[0].permille < 1000 && ms < 300) {
        ah_run_ms(1);
        ms++;
        TEST_ASSERT_TRUE(fake_motor[0].permille - last <= (int)FW_RAMP_DEFAULT_PWM_PER_MS);
        TEST_ASSERT_TRUE(fake_motor[0].permille >= last);
        last = fake_motor[0].permille;
    }
    TEST_ASSERT_EQUAL_INT(1000 / FW_RAMP_DEFAULT_PWM_PER_MS - 1, ms);
    TEST_ASSERT_EQUAL_INT(-1000, fake_motor[1].permille);
}

/* open loop, full forward to full reverse: a braked zero first (even with stop_mode coast),
 * then the reverse rises at the limit; the sign never flips between two samples */
static void test_reversal_brakes_through_zero(void)
{
    cnp_set_config_t c = ah_config();
    uint8_t err;
    c.stop_mode = CNP_STOP_MODE_COAST;
    TEST_ASSERT_EQUAL_INT(CNP_MSG_ACK, ah_set_config(&c, &err));
    ah_drive(32767, 32767, 400);
    ah_settle();
    ah_run_ms(150);
    TEST_ASSERT_EQUAL_INT(1000, fake_motor[0].permille);
    ah_drive(-32767, -32767, 400);
    ah_settle();
    TEST_ASSERT_EQUAL_INT(0, fake_motor[0].permille);
    TEST_ASSERT_TRUE(fake_motor[0].brake);
    TEST_ASSERT_EQUAL_INT(0, fake_motor[1].permille);
    TEST_ASSERT_TRUE(fake_motor[1].brake);
    int16_t last = 0;
    for (int ms = 0; ms < 150; ms++) {
        ah_run_ms(1);
        int16_t now = fake_motor[0].permille;
        TEST_ASSERT_TRUE(now <= 0);
        TEST_ASSERT_TRUE(last - now <= (int)FW_RAMP_DEFAULT_PWM_PER_MS);
        last = now;
    }
    TEST_ASSERT_EQUAL_INT(-1000, fake_motor[0].permille);
}

/* less PWM is never ramped: a slower command, a STOP, a TTL expiry take effect at once */
static void test_falling_and_stopping_cut_at_once(void)
{
    ah_raw(800, 800, 300);
    ah_settle();
    ah_run_ms(100);
    TEST_ASSERT_EQUAL_INT(800, fake_motor[0].permille);
    ah_raw(200, 200, 300);
    ah_settle();
    TEST_ASSERT_EQUAL_INT(200, fake_motor[0].permille);
    ah_raw(900, 900, 300);
    ah_settle();
    ah_run_ms(100);
    TEST_ASSERT_EQUAL_INT(900, fake_motor[0].permille);
    ah_stop();
    ah_settle();
    TEST_ASSERT_EQUAL_INT(0, fake_motor[0].permille);
    TEST_ASSERT_EQUAL_INT(0, fake_motor[1].permille);
    ah_raw(900, 900, 120);
    ah_settle();
    ah_run_ms(119);
    TEST_ASSERT_EQUAL_INT(900, fake_motor[0].permille);
    ah_run_ms(1); /* the TTL runs out */
    TEST_ASSERT_EQUAL_INT(0, fake_motor[0].permille);
    TEST_ASSERT_EQUAL_INT(0, fake_motor[1].permille);
}

/* the rate is a CONFIG field: range-checked (1..1000), applied, and persisted */
static void test_ramp_is_configured_checked_and_persisted(void)
{
    cnp_set_config_t c = ah_config();
    uint8_t err;
    c.ramp_pwm_per_ms = 0;
    TEST_ASSERT_EQUAL_INT(CNP_MSG_NACK, ah_set_config(&c, &err));
    TEST_ASSERT_EQUAL_INT(CNP_NACK_ERROR_OUT_OF_RANGE, err);
    c.ramp_pwm_per_ms = 1001;
    TEST_ASSERT_EQUAL_INT(CNP_MSG_NACK, ah_set_config(&c, &err));
    c.ramp_pwm_per_ms = 250;
    TEST_ASSERT_EQUAL_INT(CNP_MSG_ACK, ah_set_config(&c, &err));
    ah_raw(1000, 1000, 300);
    ah_settle();
    TEST_ASSERT_EQUAL_INT(250, fake_motor[0].permille);
    ah_run_ms(3);
    TEST_ASSERT_EQUAL_INT(1000, fake_motor[0].permille);
    settings_t s = *app_settings();
    uint8_t image[SETTINGS_IMAGE_SIZE];
    settings_serialise(&s, image);
    settings_t back;
    settings_parse(&back, image);
    TEST_ASSERT_FALSE(back.config_defaults);
    TEST_ASSERT_EQUAL_INT(250, back.config.ramp_pwm_per_ms);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_rise_is_limited);
    RUN_TEST(test_reversal_brakes_through_zero);
    RUN_TEST(test_falling_and_stopping_cut_at_once);
    RUN_TEST(test_ramp_is_configured_checked_and_persisted);
    return UNITY_END();
}
