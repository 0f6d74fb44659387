/* test_cmdslot.c: latest-wins by wrap-aware sequence number, STOP, and the time-to-live. */
#include <unity.h>

#include "fwtest.h"

#include "cmdslot.h"

void setUp(void) {}
void tearDown(void) {}

static void test_boot_waits(void)
{
    cmdslot_t s;
    cmdslot_init(&s);
    TEST_ASSERT_EQUAL_INT(CMD_WAITING, s.kind);
    TEST_ASSERT_FALSE(cmdslot_active(&s));
    TEST_ASSERT_FALSE(cmdslot_tick(&s, 100000)); /* nothing to expire */
}

static void test_first_command_any_seq_then_newer_only(void)
{
    cmdslot_t s;
    cmdslot_init(&s);
    TEST_ASSERT_TRUE(cmdslot_offer(&s, CMD_DRIVE, 40000, 100, 200, 0, 250, 0));
    TEST_ASSERT_EQUAL_INT(40000, s.seq);
    TEST_ASSERT_FALSE(cmdslot_offer(&s, CMD_DRIVE, 40000, 1, 1, 0, 250, 1)); /* equal */
    TEST_ASSERT_FALSE(cmdslot_offer(&s, CMD_DRIVE, 39999, 1, 1, 0, 250, 1)); /* older */
    TEST_ASSERT_EQUAL_INT(100, s.left);                                      /* untouched */
    TEST_ASSERT_TRUE(cmdslot_offer(&s, CMD_DRIVE, 40001, 5, 6, 0, 250, 2));
    TEST_ASSERT_EQUAL_INT(5, s.left);
    TEST_ASSERT_EQUAL_INT(6, s.right);
    /* nothing queued: an out-of-order older frame after a newer one never takes effect */
    TEST_ASSERT_TRUE(cmdslot_offer(&s, CMD_DRIVE, 40010, 7, 7, 0, 250, 3));
    TEST_ASSERT_FALSE(cmdslot_offer(&s, CMD_DRIVE, 40005, 8, 8, 0, 250, 4));
    TEST_ASSERT_EQUAL_INT(7, s.left);
}

static void test_sequence_wrap(void)
{
    cmdslot_t s;
    cmdslot_init(&s);
    TEST_ASSERT_TRUE(cmdslot_offer(&s, CMD_DRIVE, 65534, 1, 1, 0, 250, 0));
    TEST_ASSERT_TRUE(cmdslot_offer(&s, CMD_DRIVE, 65535, 2, 2, 0, 250, 0));
    TEST_ASSERT_TRUE(cmdslot_offer(&s, CMD_DRIVE, 0, 3, 3, 0, 250, 0)); /* 65535 -> 0 is newer */
    TEST_ASSERT_TRUE(cmdslot_offer(&s, CMD_DRIVE, 1, 4, 4, 0, 250, 0));
    TEST_ASSERT_FALSE(cmdslot_offer(&s, CMD_DRIVE, 65535, 5, 5, 0, 250, 0)); /* behind the wrap */
    TEST_ASSERT_EQUAL_INT(4, s.left);
    /* half the circle ahead is newer, the other half is older */
    TEST_ASSERT_TRUE(cmdslot_offer(&s, CMD_DRIVE, (uint16_t)(1 + 32767), 6, 6, 0, 250, 0));
    TEST_ASSERT_FALSE(cmdslot_offer(&s, CMD_DRIVE, (uint16_t)(32768 + 32768), 7, 7, 0, 250, 0));
}

static void test_raw_pwm_shares_the_sequence(void)
{
    cmdslot_t s;
    cmdslot_init(&s);
    TEST_ASSERT_TRUE(cmdslot_offer(&s, CMD_RAW_PWM, 10, 500, -500, 0, 250, 0));
    TEST_ASSERT_EQUAL_INT(CMD_RAW_PWM, s.kind);
    TEST_ASSERT_FALSE(cmdslot_offer(&s, CMD_DRIVE, 9, 1, 1, 0, 250, 0));
    TEST_ASSERT_TRUE(cmdslot_offer(&s, CMD_DRIVE, 11, 1, 1, 0, 250, 0));
    TEST_ASSERT_EQUAL_INT(CMD_DRIVE, s.kind);
}

static void test_ttl_expiry(void)
{
    cmdslot_t s;
    cmdslot_init(&s);
    TEST_ASSERT_TRUE(cmdslot_offer(&s, CMD_DRIVE, 1, 1000, 1000, 100, 250, 5000));
    TEST_ASSERT_FALSE(cmdslot_tick(&s, 5099));
    TEST_ASSERT_TRUE(cmdslot_tick(&s, 5100)); /* exactly ttl after arrival */
    TEST_ASSERT_EQUAL_INT(CMD_EXPIRED, s.kind);
    TEST_ASSERT_EQUAL_INT(0, s.left);
    TEST_ASSERT_FALSE(cmdslot_tick(&s, 5101)); /* reported once */
    /* a newer command revives it */
    TEST_ASSERT_TRUE(cmdslot_offer(&s, CMD_DRIVE, 2, 1, 1, 0, 250, 6000));
    TEST_ASSERT_EQUAL_INT(250, s.ttl_ms); /* 0 = the default */
    TEST_ASSERT_FALSE(cmdslot_tick(&s, 6249));
    TEST_ASSERT_TRUE(cmdslot_tick(&s, 6250));
}

static void test_ttl_across_millisecond_wrap(void)
{
    cmdslot_t s;
    cmdslot_init(&s);
    uint32_t t0 = UINT32_MAX - 10;
    TEST_ASSERT_TRUE(cmdslot_offer(&s, CMD_DRIVE, 1, 1, 1, 50, 250, t0));
    TEST_ASSERT_FALSE(cmdslot_tick(&s, t0 + 49)); /* wrapped past 0 */
    TEST_ASSERT_TRUE(cmdslot_tick(&s, t0 + 50));
}

static void test_fresh_commands_keep_it_alive(void)
{
    cmdslot_t s;
    cmdslot_init(&s);
    for (uint16_t i = 0; i < 200; i++) {
        TEST_ASSERT_TRUE(cmdslot_offer(&s, CMD_DRIVE, i, 1, 1, 100, 250, i * 50u));
        TEST_ASSERT_FALSE(cmdslot_tick(&s, i * 50u + 49));
    }
}

static void test_stop_is_never_stale(void)
{
    cmdslot_t s;
    cmdslot_init(&s);
    TEST_ASSERT_TRUE(cmdslot_offer(&s, CMD_DRIVE, 100, 1, 1, 0, 250, 0));
    cmdslot_stop(&s, 50); /* older sequence, still obeyed */
    TEST_ASSERT_EQUAL_INT(CMD_STOPPED, s.kind);
    TEST_ASSERT_EQUAL_INT(100, s.seq); /* ... but the baseline never moves backwards */
    TEST_ASSERT_FALSE(cmdslot_active(&s));
    TEST_ASSERT_FALSE(cmdslot_tick(&s, 1000000)); /* a stop does not expire */
    TEST_ASSERT_FALSE(cmdslot_offer(&s, CMD_DRIVE, 51, 1, 1, 0, 250, 0)); /* older than #100 */
    TEST_ASSERT_FALSE(cmdslot_offer(&s, CMD_DRIVE, 100, 1, 1, 0, 250, 0));
    TEST_ASSERT_TRUE(cmdslot_offer(&s, CMD_DRIVE, 101, 1, 1, 0, 250, 0));
    cmdslot_stop(&s, 102); /* a newer STOP moves it forward */
    TEST_ASSERT_EQUAL_INT(102, s.seq);
    TEST_ASSERT_FALSE(cmdslot_offer(&s, CMD_DRIVE, 102, 1, 1, 0, 250, 0));
    TEST_ASSERT_TRUE(cmdslot_offer(&s, CMD_DRIVE, 103, 1, 1, 0, 250, 0));
}

static void test_resync_accepts_any_next(void)
{
    cmdslot_t s;
    cmdslot_init(&s);
    TEST_ASSERT_TRUE(cmdslot_offer(&s, CMD_DRIVE, 30000, 1, 1, 0, 250, 0));
    cmdslot_resync(&s);
    TEST_ASSERT_TRUE(cmdslot_offer(&s, CMD_DRIVE, 0, 2, 2, 0, 250, 0));
    TEST_ASSERT_FALSE(cmdslot_offer(&s, CMD_DRIVE, 0, 3, 3, 0, 250, 0));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_boot_waits);
    RUN_TEST(test_first_command_any_seq_then_newer_only);
    RUN_TEST(test_sequence_wrap);
    RUN_TEST(test_raw_pwm_shares_the_sequence);
    RUN_TEST(test_ttl_expiry);
    RUN_TEST(test_ttl_across_millisecond_wrap);
    RUN_TEST(test_fresh_commands_keep_it_alive);
    RUN_TEST(test_stop_is_never_stale);
    RUN_TEST(test_resync_accepts_any_next);
    return UNITY_END();
}
