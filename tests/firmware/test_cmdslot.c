/* test_cmdslot.c: latest-wins by wrap-aware sequence number, STOP, and the time-to-live. */
#include "fwtest.h"

#include "cmdslot.h"

static void test_boot_waits(void **state)
{
    (void)state;
    cmdslot_t s;
    cmdslot_init(&s);
    assert_int_equal(s.kind, CMD_WAITING);
    assert_false(cmdslot_active(&s));
    assert_false(cmdslot_tick(&s, 100000)); /* nothing to expire */
}

static void test_first_command_any_seq_then_newer_only(void **state)
{
    (void)state;
    cmdslot_t s;
    cmdslot_init(&s);
    assert_true(cmdslot_offer(&s, CMD_DRIVE, 40000, 100, 200, 0, 250, 0));
    assert_int_equal(s.seq, 40000);
    assert_false(cmdslot_offer(&s, CMD_DRIVE, 40000, 1, 1, 0, 250, 1)); /* equal */
    assert_false(cmdslot_offer(&s, CMD_DRIVE, 39999, 1, 1, 0, 250, 1)); /* older */
    assert_int_equal(s.left, 100);                                      /* untouched */
    assert_true(cmdslot_offer(&s, CMD_DRIVE, 40001, 5, 6, 0, 250, 2));
    assert_int_equal(s.left, 5);
    assert_int_equal(s.right, 6);
    /* nothing queued: an out-of-order older frame after a newer one never takes effect */
    assert_true(cmdslot_offer(&s, CMD_DRIVE, 40010, 7, 7, 0, 250, 3));
    assert_false(cmdslot_offer(&s, CMD_DRIVE, 40005, 8, 8, 0, 250, 4));
    assert_int_equal(s.left, 7);
}

static void test_sequence_wrap(void **state)
{
    (void)state;
    cmdslot_t s;
    cmdslot_init(&s);
    assert_true(cmdslot_offer(&s, CMD_DRIVE, 65534, 1, 1, 0, 250, 0));
    assert_true(cmdslot_offer(&s, CMD_DRIVE, 65535, 2, 2, 0, 250, 0));
    assert_true(cmdslot_offer(&s, CMD_DRIVE, 0, 3, 3, 0, 250, 0)); /* 65535 -> 0 is newer */
    assert_true(cmdslot_offer(&s, CMD_DRIVE, 1, 4, 4, 0, 250, 0));
    assert_false(cmdslot_offer(&s, CMD_DRIVE, 65535, 5, 5, 0, 250, 0)); /* behind the wrap */
    assert_int_equal(s.left, 4);
    /* half the circle ahead is newer, the other half is older */
    assert_true(cmdslot_offer(&s, CMD_DRIVE, (uint16_t)(1 + 32767), 6, 6, 0, 250, 0));
    assert_false(cmdslot_offer(&s, CMD_DRIVE, (uint16_t)(32768 + 32768), 7, 7, 0, 250, 0));
}

static void test_raw_pwm_shares_the_sequence(void **state)
{
    (void)state;
    cmdslot_t s;
    cmdslot_init(&s);
    assert_true(cmdslot_offer(&s, CMD_RAW_PWM, 10, 500, -500, 0, 250, 0));
    assert_int_equal(s.kind, CMD_RAW_PWM);
    assert_false(cmdslot_offer(&s, CMD_DRIVE, 9, 1, 1, 0, 250, 0));
    assert_true(cmdslot_offer(&s, CMD_DRIVE, 11, 1, 1, 0, 250, 0));
    assert_int_equal(s.kind, CMD_DRIVE);
}

static void test_ttl_expiry(void **state)
{
    (void)state;
    cmdslot_t s;
    cmdslot_init(&s);
    assert_true(cmdslot_offer(&s, CMD_DRIVE, 1, 1000, 1000, 100, 250, 5000));
    assert_false(cmdslot_tick(&s, 5099));
    assert_true(cmdslot_tick(&s, 5100)); /* exactly ttl after arrival */
    assert_int_equal(s.kind, CMD_EXPIRED);
    assert_int_equal(s.left, 0);
    assert_false(cmdslot_tick(&s, 5101)); /* reported once */
    /* a newer command revives it */
    assert_true(cmdslot_offer(&s, CMD_DRIVE, 2, 1, 1, 0, 250, 6000));
    assert_int_equal(s.ttl_ms, 250); /* 0 = the default */
    assert_false(cmdslot_tick(&s, 6249));
    assert_true(cmdslot_tick(&s, 6250));
}

static void test_ttl_across_millisecond_wrap(void **state)
{
    (void)state;
    cmdslot_t s;
    cmdslot_init(&s);
    uint32_t t0 = UINT32_MAX - 10;
    assert_true(cmdslot_offer(&s, CMD_DRIVE, 1, 1, 1, 50, 250, t0));
    assert_false(cmdslot_tick(&s, t0 + 49)); /* wrapped past 0 */
    assert_true(cmdslot_tick(&s, t0 + 50));
}

static void test_fresh_commands_keep_it_alive(void **state)
{
    (void)state;
    cmdslot_t s;
    cmdslot_init(&s);
    for (uint16_t i = 0; i < 200; i++) {
        assert_true(cmdslot_offer(&s, CMD_DRIVE, i, 1, 1, 100, 250, i * 50u));
        assert_false(cmdslot_tick(&s, i * 50u + 49));
    }
}

static void test_stop_is_never_stale(void **state)
{
    (void)state;
    cmdslot_t s;
    cmdslot_init(&s);
    assert_true(cmdslot_offer(&s, CMD_DRIVE, 100, 1, 1, 0, 250, 0));
    cmdslot_stop(&s, 50); /* older sequence, still obeyed */
    assert_int_equal(s.kind, CMD_STOPPED);
    assert_int_equal(s.seq, 100); /* ... but the baseline never moves backwards */
    assert_false(cmdslot_active(&s));
    assert_false(cmdslot_tick(&s, 1000000)); /* a stop does not expire */
    assert_false(cmdslot_offer(&s, CMD_DRIVE, 51, 1, 1, 0, 250, 0)); /* older than DRIVE #100 */
    assert_false(cmdslot_offer(&s, CMD_DRIVE, 100, 1, 1, 0, 250, 0));
    assert_true(cmdslot_offer(&s, CMD_DRIVE, 101, 1, 1, 0, 250, 0));
    cmdslot_stop(&s, 102); /* a newer STOP moves it forward */
    assert_int_equal(s.seq, 102);
    assert_false(cmdslot_offer(&s, CMD_DRIVE, 102, 1, 1, 0, 250, 0));
    assert_true(cmdslot_offer(&s, CMD_DRIVE, 103, 1, 1, 0, 250, 0));
}

static void test_resync_accepts_any_next(void **state)
{
    (void)state;
    cmdslot_t s;
    cmdslot_init(&s);
    assert_true(cmdslot_offer(&s, CMD_DRIVE, 30000, 1, 1, 0, 250, 0));
    cmdslot_resync(&s);
    assert_true(cmdslot_offer(&s, CMD_DRIVE, 0, 2, 2, 0, 250, 0));
    assert_false(cmdslot_offer(&s, CMD_DRIVE, 0, 3, 3, 0, 250, 0));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_boot_waits),
        cmocka_unit_test(test_first_command_any_seq_then_newer_only),
        cmocka_unit_test(test_sequence_wrap),
        cmocka_unit_test(test_raw_pwm_shares_the_sequence),
        cmocka_unit_test(test_ttl_expiry),
        cmocka_unit_test(test_ttl_across_millisecond_wrap),
        cmocka_unit_test(test_fresh_commands_keep_it_alive),
        cmocka_unit_test(test_stop_is_never_stale),
        cmocka_unit_test(test_resync_accepts_any_next),
    };
    return cmocka_run_group_tests_name("cmdslot", tests, NULL, NULL);
}
