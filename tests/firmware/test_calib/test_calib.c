/* test_calib.c: the fixed-point calibration against exact arithmetic, exhaustively over every
 * representable u (0..32767), and the dead band. */
#include <unity.h>

#include "fwtest.h"

#include "calib.h"
#include "fw_config.h"

void setUp(void) {}
void tearDown(void) {}

#define Q16(x) ((int32_t)((x) * 65536.0))

/* exact PWM(u) in permille, rounded half up, clamped to 0..1000 (128-bit: c3 u^3 needs 76 bits) */
static int exact_pwm(const calib_branch_t *b, uint32_t u)
{
    __int128 u1 = u, u2 = u1 * u1, u3 = u2 * u1;
    /* sum c_i u^i / 2^(15 i), in Q16.16: scale everything to 2^-45 then to Q16.16 */
    const __int128 p15 = (__int128)1 << 15, p30 = (__int128)1 << 30, p45 = (__int128)1 << 45;
    __int128 num = (__int128)b->c[0] * p45 + (__int128)b->c[1] * u1 * p30 +
                   (__int128)b->c[2] * u2 * p15 + (__int128)b->c[3] * u3;
    /* num / 2^45 is Q16.16; permille = num / 2^61 */
    __int128 half = (__int128)1 << 60;
    __int128 floor_div = (num + half) / ((__int128)1 << 61);
    if (num + half < 0 && (num + half) % ((__int128)1 << 61) != 0) {
        floor_div -= 1; /* division truncates toward zero */
    }
    if (floor_div < 0) {
        return 0;
    }
    if (floor_div > 1000) {
        return 1000;
    }
    return (int)floor_div;
}

/* an independent model of the firmware's own rule: Horner with exact floor products and
 * every sum saturated to int32, computed in 64-bit */
static int model_pwm(const calib_branch_t *b, uint32_t u)
{
    int64_t acc = b->c[3];
    for (int i = 2; i >= 0; i--) {
        int64_t prod = acc * (int64_t)u;
        int64_t fl = prod >= 0 ? prod / 32768 : -((-prod + 32767) / 32768); /* floor */
        acc = fl + b->c[i];
        if (acc > INT32_MAX) {
            acc = INT32_MAX;
        }
        if (acc < INT32_MIN) {
            acc = INT32_MIN;
        }
    }
    if (acc <= 0) {
        return 0;
    }
    if (acc >= (int64_t)1000 << 16) {
        return 1000;
    }
    return (int)((acc + 0x8000) >> 16);
}

static void test_default_is_identity_for_every_u(void)
{
    calib_branch_t b;
    calib_default(&b);
    for (uint32_t u = 0; u <= 32767; u++) {
        int want = (int)((u * 1000u + 16384u) / 32768u);
        TEST_ASSERT_EQUAL_INT(want, calib_poly(&b, (uint16_t)u));
    }
}

/* fitted-looking cubics: within one permille of exact for every u, and equal to the model */
static void test_realistic_cubics_exhaustive(void)
{
    const calib_branch_t sets[] = {
        {{Q16(95.5), Q16(1210.25), Q16(-610.75), Q16(290.125)}, 80},
        {{Q16(60.0), Q16(400.0), Q16(900.0), Q16(-360.0)}, 55},
        {{Q16(-20.0), Q16(1500.0), Q16(-1100.0), Q16(700.0)}, 0},
        {{Q16(0.0), Q16(0.0), Q16(0.0), Q16(1000.0)}, 0},
        {{Q16(120.0), Q16(3000.0), Q16(-5000.0), Q16(2500.0)}, 120},
    };
    for (size_t s = 0; s < sizeof sets / sizeof sets[0]; s++) {
        for (uint32_t u = 0; u <= 32767; u++) {
            int got = calib_poly(&sets[s], (uint16_t)u);
            int want = exact_pwm(&sets[s], u);
            if (got - want > 1 || want - got > 1) {
                FW_FAIL("set %zu u %u: got %d, exact %d", s, u, got, want);
            }
            TEST_ASSERT_EQUAL_INT(model_pwm(&sets[s], u), got);
        }
    }
}

/* every combination of extreme coefficients: no overflow (UBSan traps), always in range,
 * and exactly the saturating model */
static void test_extreme_coefficients_exhaustive(void)
{
    const int32_t edge[] = {INT32_MIN, -1, 0, Q16(1000.0), INT32_MAX};
    calib_branch_t b = {{0, 0, 0, 0}, 0};
    for (int i0 = 0; i0 < 5; i0++)
        for (int i1 = 0; i1 < 5; i1++)
            for (int i2 = 0; i2 < 5; i2++)
                for (int i3 = 0; i3 < 5; i3++) {
                    b.c[0] = edge[i0];
                    b.c[1] = edge[i1];
                    b.c[2] = edge[i2];
                    b.c[3] = edge[i3];
                    for (uint32_t u = 0; u <= 32767; u++) {
                        int got = calib_poly(&b, (uint16_t)u);
                        TEST_ASSERT_INT_WITHIN(500, 500, got);
                        TEST_ASSERT_EQUAL_INT(model_pwm(&b, u), got);
                    }
                }
}

static void test_u_above_one_is_clamped(void)
{
    calib_branch_t b;
    calib_default(&b);
    TEST_ASSERT_EQUAL_INT(calib_poly(&b, 32767), calib_poly(&b, 40000));
    TEST_ASSERT_EQUAL_INT(1000, calib_poly(&b, 65535));
}

static void test_dead_band_and_zero_threshold(void)
{
    calib_branch_t br[CALIB_BRANCHES];
    for (int i = 0; i < 4; i++) {
        calib_default(&br[i]);
    }
    br[CALIB_BRANCH(0, 0)].deadband_pwm = 150;
    /* below the zero threshold: nothing, in both directions */
    TEST_ASSERT_EQUAL_INT(0, calib_drive(br, 0, FW_ZERO_THRESHOLD_Q15 - 1));
    TEST_ASSERT_EQUAL_INT(0, calib_drive(br, 0, -(FW_ZERO_THRESHOLD_Q15 - 1)));
    TEST_ASSERT_EQUAL_INT(0, calib_drive(br, 0, 0));
    /* at the threshold: starts at the dead-band edge */
    TEST_ASSERT_EQUAL_INT(150, calib_drive(br, 0, FW_ZERO_THRESHOLD_Q15));
    /* once the polynomial exceeds the edge, it is used unchanged */
    TEST_ASSERT_EQUAL_INT(500, calib_drive(br, 0, 16384));
    TEST_ASSERT_EQUAL_INT(1000, calib_drive(br, 0, 32767));
    /* reverse has its own branch (no dead band set here): sign kept, polynomial value */
    TEST_ASSERT_EQUAL_INT(-500, calib_drive(br, 0, -16384));
    TEST_ASSERT_EQUAL_INT(-1000, calib_drive(br, 0, -32767));
    /* smallest moving command in reverse with a dead band */
    br[CALIB_BRANCH(0, 1)].deadband_pwm = 90;
    TEST_ASSERT_EQUAL_INT(-90, calib_drive(br, 0, -FW_ZERO_THRESHOLD_Q15));
    /* a dead band beyond full scale is capped */
    br[CALIB_BRANCH(1, 0)].deadband_pwm = 5000;
    TEST_ASSERT_EQUAL_INT(1000, calib_drive(br, 1, 1000));
}

static void test_branch_selection(void)
{
    calib_branch_t br[CALIB_BRANCHES];
    for (int i = 0; i < 4; i++) {
        br[i].c[0] = Q16(100.0 * (i + 1)); /* constant PWM, one per branch */
        br[i].c[1] = br[i].c[2] = br[i].c[3] = 0;
        br[i].deadband_pwm = 0;
    }
    TEST_ASSERT_EQUAL_INT(100, calib_drive(br, 0, 20000));  /* left forward = branch 0 */
    TEST_ASSERT_EQUAL_INT(-200, calib_drive(br, 0, -20000)); /* left reverse = branch 1 */
    TEST_ASSERT_EQUAL_INT(300, calib_drive(br, 1, 20000));  /* right forward = branch 2 */
    TEST_ASSERT_EQUAL_INT(-400, calib_drive(br, 1, -20000)); /* right reverse = branch 3 */
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_default_is_identity_for_every_u);
    RUN_TEST(test_realistic_cubics_exhaustive);
    RUN_TEST(test_extreme_coefficients_exhaustive);
    RUN_TEST(test_u_above_one_is_clamped);
    RUN_TEST(test_dead_band_and_zero_threshold);
    RUN_TEST(test_branch_selection);
    return UNITY_END();
}
