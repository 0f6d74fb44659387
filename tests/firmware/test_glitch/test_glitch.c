/* test_glitch.c: the hall glitch filter: CONFIG.min_edge_us (default, range, the board told,
 * persisted), the filter the INT0/INT1 handlers run (encoder_edge_accept on millisecond +
 * Timer2 stamps: ringing rejected, real edges at full speed kept, right across the clock's
 * wrap and after long pauses) and the rejected edges in STATUS. */
#include <unity.h> /* first, as in every suite: PlatformIO finds the framework by it */

#include "app_harness.h"

#include "encoder.h"
#include "settings.h"

void setUp(void) { ah_setup(); }
void tearDown(void) {}

/* a robot that has been up for about 50 days: the millisecond clock is near its wrap */
#define UPTIME_US (4294960000ull * 1000ull + 37ull)

/* the default follows from the default top speed, and the board gets it at boot */
static void test_default_is_derived_and_applied_at_boot(void)
{
    const cnp_config_t *c = &app_settings()->config;
    TEST_ASSERT_EQUAL_UINT(FW_DEFAULT_MAX_SPEED_TPS, c->max_speed_tps);
    /* a quarter of the mean edge gap at max_speed_tps: 1e6 / 1000 / 4 */
    TEST_ASSERT_EQUAL_UINT(250, c->min_edge_us);
    TEST_ASSERT_EQUAL_UINT(250, fake_min_edge_us);
}

/* range-checked (0..20000), handed to the board at once, and kept in EEPROM over a reset */
static void test_setting_is_checked_applied_and_persisted(void)
{
    cnp_set_config_t c = ah_config();
    uint8_t err;
    c.min_edge_us = FW_EDGE_MIN_MAX_US + 1u;
    TEST_ASSERT_EQUAL_INT(CNP_MSG_NACK, ah_set_config(&c, &err));
    TEST_ASSERT_EQUAL_INT(CNP_NACK_ERROR_OUT_OF_RANGE, err);
    TEST_ASSERT_EQUAL_UINT(250, fake_min_edge_us);
    c.min_edge_us = 600;
    TEST_ASSERT_EQUAL_INT(CNP_MSG_ACK, ah_set_config(&c, &err));
    TEST_ASSERT_EQUAL_UINT(600, fake_min_edge_us);
    c.min_edge_us = 0; /* off is a valid setting */
    TEST_ASSERT_EQUAL_INT(CNP_MSG_ACK, ah_set_config(&c, &err));
    TEST_ASSERT_EQUAL_UINT(0, fake_min_edge_us);
    c.min_edge_us = 600;
    TEST_ASSERT_EQUAL_INT(CNP_MSG_ACK, ah_set_config(&c, &err));

    ah_send(CNP_MSG_SAVE_CALIBRATION, NULL, 0);
    const fw_reply_t *ack = NULL;
    for (unsigned ms = 0; ms < 2000 && ack == NULL; ms++) {
        ah_run_ms(1);
        ack = ah_find(ah_collect(), CNP_MSG_ACK);
    }
    TEST_ASSERT_NOT_NULL(ack);

    fake_board_reset(true); /* power cycle, EEPROM kept */
    app_init();
    TEST_ASSERT_FALSE(app_settings()->config_defaults);
    TEST_ASSERT_EQUAL_UINT(600, app_settings()->config.min_edge_us);
    TEST_ASSERT_EQUAL_UINT(600, fake_min_edge_us);
}

/* a hall sensor at twice max_speed_tps with a 25/75 duty cycle: gaps of 250 and 750 us, every
 * edge a tick; started at an odd phase of the clock, crossing the millisecond clock's wrap */
static void test_real_edges_at_full_speed_all_count(void)
{
    uint64_t t = UPTIME_US;
    unsigned edges = 0;
    for (unsigned i = 0; i < 40000; i++) { /* 20 s of edges, the wrap 7.96 s in */
        t += (i & 1u) ? 750u : 250u;
        edges += fake_edge_at_us(BOARD_MOTOR_LEFT, t);
    }
    TEST_ASSERT_TRUE(t / 1000u > UINT32_MAX); /* the run crossed the wrap */
    TEST_ASSERT_EQUAL_UINT(40000, edges);
    TEST_ASSERT_EQUAL_INT(40000, fake_encoder[BOARD_MOTOR_LEFT]);
    TEST_ASSERT_EQUAL_UINT(0, fake_glitches[BOARD_MOTOR_LEFT]);
}

/* ringing after each real edge (4 to 200 us later) is rejected, counted, and the real edges
 * still count */
static void test_ringing_is_rejected_and_counted(void)
{
    static const uint16_t ring_us[] = {4, 12, 30, 90, 200};
    uint64_t t = UPTIME_US;
    for (unsigned i = 0; i < 100; i++) {
        t += 1000u;
        TEST_ASSERT_TRUE(fake_edge_at_us(BOARD_MOTOR_RIGHT, t));
        for (unsigned k = 0; k < sizeof ring_us / sizeof ring_us[0]; k++) {
            TEST_ASSERT_FALSE(fake_edge_at_us(BOARD_MOTOR_RIGHT, t + ring_us[k]));
        }
    }
    TEST_ASSERT_EQUAL_INT(100, fake_encoder[BOARD_MOTOR_RIGHT]);
    TEST_ASSERT_EQUAL_UINT(500, fake_glitches[BOARD_MOTOR_RIGHT]);
    TEST_ASSERT_EQUAL_INT(0, fake_encoder[BOARD_MOTOR_LEFT]); /* per wheel */
    TEST_ASSERT_EQUAL_UINT(0, fake_glitches[BOARD_MOTOR_LEFT]);

    cnp_status_t s = ah_status();
    TEST_ASSERT_EQUAL_UINT(0, s.left_edge_glitches);
    TEST_ASSERT_EQUAL_UINT(500, s.right_edge_glitches);
}

/* the threshold to the Timer2 count (8 us): a gap one count short of min_edge_us is rejected,
 * one count over is a tick, measured from the last accepted edge (not from a rejected one) */
static void test_threshold_and_reference_edge(void)
{
    uint64_t t = UPTIME_US - 37u; /* on a count boundary */
    TEST_ASSERT_TRUE(fake_edge_at_us(BOARD_MOTOR_LEFT, t));
    TEST_ASSERT_FALSE(fake_edge_at_us(BOARD_MOTOR_LEFT, t + 250u - 8u));
    TEST_ASSERT_TRUE(fake_edge_at_us(BOARD_MOTOR_LEFT, t + 250u + 8u));
    t += 258u;
    /* a storm of edges 100 us apart: each one is under 250 us from the last accepted one only
     * until the gap has grown past it */
    unsigned accepted = 0;
    for (unsigned i = 1; i <= 10; i++) {
        accepted += fake_edge_at_us(BOARD_MOTOR_LEFT, t + 100u * i);
    }
    TEST_ASSERT_EQUAL_UINT(3, accepted); /* at +300, +600, +900 */
    TEST_ASSERT_EQUAL_UINT(1 + 7, fake_glitches[BOARD_MOTOR_LEFT]);
}

/* a wheel that stood still: an edge a whole number of 256 ms, 65.536 s or 2^32 ms after the
 * last one, give or take less than min_edge_us, is a tick (no clock that wraps under the
 * filter: its age saturates) */
static void test_edges_after_long_pauses_count(void)
{
    static const uint64_t pause_us[] = {256000u, 65536000u, 21000u, 4294967296000ull, 1000u * 3600u};
    uint64_t t = UPTIME_US;
    TEST_ASSERT_TRUE(fake_edge_at_us(BOARD_MOTOR_LEFT, t));
    for (unsigned k = 0; k < sizeof pause_us / sizeof pause_us[0]; k++) {
        t += pause_us[k] + 40u;
        TEST_ASSERT_TRUE(fake_edge_at_us(BOARD_MOTOR_LEFT, t));
    }
    TEST_ASSERT_EQUAL_UINT(0, fake_glitches[BOARD_MOTOR_LEFT]);
}

/* min_edge_us 0: every edge counts, however close */
static void test_zero_turns_the_filter_off(void)
{
    cnp_set_config_t c = ah_config();
    uint8_t err;
    c.min_edge_us = 0;
    TEST_ASSERT_EQUAL_INT(CNP_MSG_ACK, ah_set_config(&c, &err));
    uint64_t t = UPTIME_US;
    for (unsigned i = 0; i < 50; i++) {
        TEST_ASSERT_TRUE(fake_edge_at_us(BOARD_MOTOR_LEFT, t + i * 8u));
        TEST_ASSERT_TRUE(fake_edge_at_us(BOARD_MOTOR_LEFT, t + i * 8u)); /* even at once */
    }
    TEST_ASSERT_EQUAL_INT(100, fake_encoder[BOARD_MOTOR_LEFT]);
}

/* the largest setting (20 ms): the short-interval arithmetic still holds at its edge */
static void test_largest_setting(void)
{
    cnp_set_config_t c = ah_config();
    uint8_t err;
    c.min_edge_us = FW_EDGE_MIN_MAX_US;
    TEST_ASSERT_EQUAL_INT(CNP_MSG_ACK, ah_set_config(&c, &err));
    uint64_t t = UPTIME_US - 37u;
    TEST_ASSERT_TRUE(fake_edge_at_us(BOARD_MOTOR_LEFT, t));
    TEST_ASSERT_FALSE(fake_edge_at_us(BOARD_MOTOR_LEFT, t + 19992u));
    TEST_ASSERT_TRUE(fake_edge_at_us(BOARD_MOTOR_LEFT, t + 20000u));
    TEST_ASSERT_FALSE(fake_edge_at_us(BOARD_MOTOR_LEFT, t + 20000u + 19000u));
    TEST_ASSERT_TRUE(fake_edge_at_us(BOARD_MOTOR_LEFT, t + 20000u + 21500u));
}

/* an edge whose ISR holds off the tick just after the compare match: its count belongs to the
 * next millisecond, so a glitch 80 us after it is still rejected once the tick has run, and a
 * real edge a whole gap later still passes */
static void test_tick_pending_inside_the_isr(void)
{
    encoder_edge_t e = {ENCODER_EDGE_NEVER, 0};
    uint16_t min = encoder_edge_min_subs(250);
    TEST_ASSERT_EQUAL_UINT(127, encoder_edge_sub(2, true));
    TEST_ASSERT_EQUAL_UINT(124, encoder_edge_sub(124, true)); /* matched, not yet cleared */
    TEST_ASSERT_EQUAL_UINT(2, encoder_edge_sub(2, false));
    TEST_ASSERT_TRUE(encoder_edge_accept(&e, encoder_edge_sub(2, true), min));
    encoder_edge_tick(&e); /* the held-off tick runs after the edge's ISR */
    TEST_ASSERT_FALSE(encoder_edge_accept(&e, encoder_edge_sub(12, false), min)); /* 80 us on */
    TEST_ASSERT_FALSE(encoder_edge_accept(&e, encoder_edge_sub(32, false), min)); /* 240 us on */
    TEST_ASSERT_TRUE(encoder_edge_accept(&e, encoder_edge_sub(34, false), min));  /* 256 us on */
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_default_is_derived_and_applied_at_boot);
    RUN_TEST(test_setting_is_checked_applied_and_persisted);
    RUN_TEST(test_real_edges_at_full_speed_all_count);
    RUN_TEST(test_ringing_is_rejected_and_counted);
    RUN_TEST(test_threshold_and_reference_edge);
    RUN_TEST(test_edges_after_long_pauses_count);
    RUN_TEST(test_zero_turns_the_filter_off);
    RUN_TEST(test_largest_setting);
    RUN_TEST(test_tick_pending_inside_the_isr);
    return UNITY_END();
}
