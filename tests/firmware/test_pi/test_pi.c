/* test_pi.c: the integer PI: proportional action, integral, anti-windup, a closed loop. */
#include <unity.h>

#include "fwtest.h"

#include "pi.h"

void setUp(void) {}
void tearDown(void) {}

static void test_zero_error_gives_feed_forward(void)
{
    pi_t p;
    pi_reset(&p);
    TEST_ASSERT_EQUAL_INT(300, pi_step(&p, 300, 500, 500, 256, 256));
    TEST_ASSERT_EQUAL_INT(-300, pi_step(&p, -300, -500, -500, 256, 256));
}

static void test_proportional(void)
{
    pi_t p;
    pi_reset(&p);
    /* kp = 1.0 permille per tick/s, error 100 tick/s: +100, no integral with ki = 0 */
    TEST_ASSERT_EQUAL_INT(300, pi_step(&p, 200, 600, 500, 256, 0));
    TEST_ASSERT_EQUAL_INT(300, pi_step(&p, 200, 600, 500, 256, 0));
}

static void test_integral_accumulates(void)
{
    pi_t p;
    pi_reset(&p);
    /* ki = 1.0 permille per tick: error 100 tick/s for 10 ms adds 1 permille per step */
    int16_t out = 0;
    for (int i = 0; i < 100; i++) {
        out = pi_step(&p, 0, 100, 0, 0, 256);
    }
    /* 100 steps of 1 permille (reciprocal rounding: -1) */
    TEST_ASSERT_GREATER_OR_EQUAL_INT(99, out);
    TEST_ASSERT_LESS_OR_EQUAL_INT(100, out);
}

static void test_anti_windup(void)
{
    pi_t p;
    pi_reset(&p);
    /* a stalled wheel for 10 s: output saturates, the integral must not run away */
    for (int i = 0; i < 1000; i++) {
        TEST_ASSERT_EQUAL_INT(1000, pi_step(&p, 800, 1000, 0, 256, 2560));
    }
    /* the wheel now overshoots: the output leaves saturation within a few steps */
    int steps = 0;
    while (pi_step(&p, 800, 1000, 1400, 256, 2560) >= 1000 && steps < 1000) {
        steps++;
    }
    TEST_ASSERT_TRUE(steps <= 3);
}

static void test_extreme_inputs_stay_in_range(void)
{
    pi_t p;
    pi_reset(&p);
    for (int i = 0; i < 200; i++) {
        int16_t out = pi_step(&p, 1000, INT16_MAX, -INT16_MAX, 65535, 65535);
        TEST_ASSERT_INT_WITHIN(1000, 0, out);
    }
    for (int i = 0; i < 200; i++) {
        int16_t out = pi_step(&p, -1000, -INT16_MAX, INT16_MAX, 65535, 65535);
        TEST_ASSERT_INT_WITHIN(1000, 0, out);
    }
}

/* first-order wheel: speed follows 2 ticks/s per permille with a 50 ms time constant; the
 * feed-forward is 20 % low, the PI must remove the error */
static void test_closed_loop_converges(void)
{
    pi_t p;
    pi_reset(&p);
    int32_t speed = 0;
    const int16_t target = 800;
    const int16_t ff = 320; /* an exact model would say 400 */
    int16_t out = 0;
    for (int i = 0; i < 300; i++) { /* 3 s */
        out = pi_step(&p, ff, target, (int16_t)speed, 64, 256);
        speed += (2 * out - speed) / 5;
    }
    TEST_ASSERT_INT_WITHIN(8, target, speed);
    TEST_ASSERT_INT_WITHIN(5, 400, out);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_zero_error_gives_feed_forward);
    RUN_TEST(test_proportional);
    RUN_TEST(test_integral_accumulates);
    RUN_TEST(test_anti_windup);
    RUN_TEST(test_extreme_inputs_stay_in_range);
    RUN_TEST(test_closed_loop_converges);
    return UNITY_END();
}
