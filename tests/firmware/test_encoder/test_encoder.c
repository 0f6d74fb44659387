/* test_encoder.c: quadrature decoding, single-channel direction, windowed speed. */
#include <unity.h>

#include "fwtest.h"

#include "encoder.h"

void setUp(void) {}
void tearDown(void) {}

static const uint8_t forward_cycle[4] = {0, 2, 3, 1}; /* (A << 1) | B with A leading B */

static void test_quadrature_cycles(void)
{
    int32_t count = 0;
    uint8_t s = 0;
    for (int n = 0; n < 40; n++) { /* ten full cycles forward */
        uint8_t next = forward_cycle[(n + 1) % 4];
        count += encoder_quad_step(s, next);
        s = next;
    }
    TEST_ASSERT_EQUAL_INT(40, count);
    for (int n = 40; n > 0; n--) { /* and back */
        uint8_t next = forward_cycle[(n - 1) % 4];
        count += encoder_quad_step(s, next);
        s = next;
    }
    TEST_ASSERT_EQUAL_INT(0, count);
}

static void test_quadrature_no_change_and_double_steps_count_zero(void)
{
    for (uint8_t s = 0; s < 4; s++) {
        TEST_ASSERT_EQUAL_INT(0, encoder_quad_step(s, s));
        TEST_ASSERT_EQUAL_INT(0, encoder_quad_step(s, (uint8_t)(s ^ 3u))); /* both channels flipped */
    }
}

static void test_single_channel_direction(void)
{
    TEST_ASSERT_EQUAL_INT(1, encoder_single_step(1));
    TEST_ASSERT_EQUAL_INT(-1, encoder_single_step(-1));
    TEST_ASSERT_EQUAL_INT(1, encoder_single_step(0));
}

static void test_speed_constant_rate(void)
{
    encoder_speed_t e;
    encoder_speed_init(&e, 1000);
    int32_t c = 1000;
    int16_t v = 0;
    for (int i = 0; i < 20; i++) {
        c += 5; /* 5 ticks per 10 ms = 500 ticks/s */
        v = encoder_speed_sample(&e, c);
        TEST_ASSERT_EQUAL_INT(500 - (i == 2 ? 5 : 0), v); /* 3 samples: 15 * 33 = 495 */
    }
    TEST_ASSERT_EQUAL_INT(500, e.tps);
}

static void test_speed_reverse_and_stop(void)
{
    encoder_speed_t e;
    encoder_speed_init(&e, 0);
    int32_t c = 0;
    for (int i = 0; i < 4; i++) {
        c -= 12;
        encoder_speed_sample(&e, c);
    }
    TEST_ASSERT_EQUAL_INT(-1200, e.tps);
    for (int i = 0; i < 4; i++) {
        encoder_speed_sample(&e, c);
    }
    TEST_ASSERT_EQUAL_INT(0, e.tps);
}

static void test_speed_across_count_wrap_and_saturation(void)
{
    encoder_speed_t e;
    int32_t c = INT32_MAX - 10;
    encoder_speed_init(&e, c);
    for (int i = 0; i < 4; i++) {
        c = (int32_t)((uint32_t)c + 10u);
        encoder_speed_sample(&e, c);
    }
    TEST_ASSERT_EQUAL_INT(1000, e.tps);
    /* an absurd jump saturates instead of overflowing */
    encoder_speed_sample(&e, (int32_t)((uint32_t)c + 2000000000u));
    TEST_ASSERT_EQUAL_INT(INT16_MAX, e.tps);
}

/* The estimate as a plain formula: the difference over the window times 1000 / window ms,
 * saturated to +-INT16_MAX; the firmware's shortcuts must give exactly this. */
static int16_t speed_reference(int64_t delta, unsigned samples)
{
    int64_t tps = delta * (int64_t)(samples == 1 ? 100 : samples == 2 ? 50 : samples == 3 ? 33 : 25);
    return (int16_t)(tps > INT16_MAX ? INT16_MAX : tps < -INT16_MAX ? -INT16_MAX : tps);
}

static void test_speed_equals_the_formula_for_every_small_delta(void)
{
    for (unsigned samples = 1; samples <= FW_SPEED_STEPS; samples++) {
        for (int32_t delta = -3000; delta <= 3000; delta++) {
            encoder_speed_t e;
            encoder_speed_init(&e, 77);
            for (unsigned k = 1; k < samples; k++) {
                encoder_speed_sample(&e, 77);
            }
            TEST_ASSERT_EQUAL_INT(speed_reference(delta, samples), encoder_speed_sample(&e, 77 + delta));
        }
        const int32_t big[] = {INT32_MAX, INT32_MIN + 78, 0xFFFFFF, -0xFFFFFF, 1 << 20, -(1 << 20)};
        for (size_t k = 0; k < sizeof big / sizeof big[0]; k++) {
            encoder_speed_t e;
            encoder_speed_init(&e, 77);
            for (unsigned j = 1; j < samples; j++) {
                encoder_speed_sample(&e, 77);
            }
            int32_t c = (int32_t)((uint32_t)77 + (uint32_t)big[k]);
            TEST_ASSERT_EQUAL_INT(speed_reference(big[k], samples), encoder_speed_sample(&e, c));
        }
    }
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_quadrature_cycles);
    RUN_TEST(test_quadrature_no_change_and_double_steps_count_zero);
    RUN_TEST(test_single_channel_direction);
    RUN_TEST(test_speed_constant_rate);
    RUN_TEST(test_speed_reverse_and_stop);
    RUN_TEST(test_speed_across_count_wrap_and_saturation);
    RUN_TEST(test_speed_equals_the_formula_for_every_small_delta);
    return UNITY_END();
}
