/* test_runaway.c: quadrature closed loop with a wheel whose encoder phase disagrees with its
 * motor: the runaway failsafe stops it, the encoder polarity setting fixes it. */
#include <unity.h> /* first, as in every suite: PlatformIO finds the framework by it */

#include "app_harness.h"

/* no libm: the suites build under PlatformIO's native environment too */
static int32_t floor_i32(double v)
{
    int32_t i = (int32_t)v;
    return (double)i > v ? i - 1 : i;
}

void setUp(void) { ah_setup(); }
void tearDown(void) {}

/* first-order wheels (tau 200 ms driven, 30 ms braked, 1 s coasting), 1 tick/s per permille;
 * a quadrature decoder counts true direction, negated on an inverted wheel */
typedef struct {
    double w[2], pos[2];
    bool inverted[2];
    int32_t base[2];
} quad_wheels_t;

static void wheels_step_1ms(quad_wheels_t *p)
{
    for (int m = 0; m < 2; m++) {
        int16_t pwm = fake_motor[m].permille;
        double target = pwm, tau = pwm != 0 ? 0.200 : (fake_motor[m].brake ? 0.030 : 1.0);
        p->w[m] += (target - p->w[m]) * (0.001 / tau); /* first order, 1 ms Euler steps */
        p->pos[m] += p->w[m] * 0.001;
        int32_t n = floor_i32(p->pos[m]);
        fake_encoder[m] = p->inverted[m] ? -n : n;
    }
}

static void quadrature_closed_loop(uint8_t polarity)
{
    cnp_set_config_t c = ah_config();
    uint8_t err;
    c.telemetry_period_ms = 0;
    c.control_mode = CNP_CONTROL_MODE_CLOSED_LOOP;
    c.encoder_mode = CNP_ENCODER_MODE_QUADRATURE;
    c.encoder_polarity = polarity;
    c.max_speed_tps = 1000;
    TEST_ASSERT_EQUAL_INT(CNP_MSG_ACK, ah_set_config(&c, &err));
}

/* DRIVE(ratio) re-sent every 100 ms for ms; returns the first ms at which both motors were off
 * with the runaway flag up, or -1 */
static int run(quad_wheels_t *p, int16_t ratio, int ms)
{
    int stopped_at = -1;
    for (int t = 0; t < ms; t++) {
        if (t % 100 == 0) {
            ah_drive(ratio, ratio, 300);
        }
        wheels_step_1ms(p);
        ah_run_ms(1);
        if (stopped_at < 0 && (app_status_flags() & CNP_STATUS_RUNAWAY)) {
            TEST_ASSERT_EQUAL_INT(0, fake_motor[0].permille);
            TEST_ASSERT_EQUAL_INT(0, fake_motor[1].permille);
            stopped_at = t;
        }
    }
    return stopped_at;
}

static void test_inverted_encoder_trips_the_runaway_failsafe(void)
{
    quadrature_closed_loop(0);
    quad_wheels_t p = {.inverted = {false, true}};
    int at = run(&p, 16384, 1500);
    /* positive feedback drives the right wheel to full PWM at once; the fault needs
     * FW_RUNAWAY_MS of it, plus the 40 ms speed window to see the wheel move */
    TEST_ASSERT_TRUE(at > 0);
    TEST_ASSERT_TRUE(at <= (int)FW_RUNAWAY_MS + 150);
    cnp_status_t s = ah_status();
    TEST_ASSERT_EQUAL_INT(1, s.runaway_faults);
    TEST_ASSERT_TRUE(s.fault_refused >= 10); /* the DRIVEs after it were dropped */
    TEST_ASSERT_EQUAL_INT(0, fake_motor[1].permille);

    /* STOP clears it; with the right polarity the loop holds the target */
    ah_stop();
    ah_settle();
    TEST_ASSERT_FALSE(app_status_flags() & CNP_STATUS_RUNAWAY);
    quadrature_closed_loop(CNP_ENCODER_POLARITY_RIGHT_INVERTED);
    TEST_ASSERT_EQUAL_INT(-1, run(&p, 16384, 3000));
    TEST_ASSERT_INT_WITHIN(25, 500, app_control()->speed[0].tps);
    TEST_ASSERT_INT_WITHIN(25, 500, app_control()->speed[1].tps);
    TEST_ASSERT_TRUE(p.w[1] > 450); /* the real wheel turns forward, as commanded */
}

/* a reversal at full output on a heavy wheel is not a runaway */
static void test_full_reversal_does_not_trip(void)
{
    quadrature_closed_loop(0);
    quad_wheels_t p = {.inverted = {false, false}};
    TEST_ASSERT_EQUAL_INT(-1, run(&p, 32767, 1500));
    TEST_ASSERT_EQUAL_INT(-1, run(&p, -32767, 1500));
    TEST_ASSERT_TRUE(p.w[0] < -900);
    TEST_ASSERT_EQUAL_INT(0, ah_status().runaway_faults);
}

/* HELLO clears the fault too; RAW_PWM is refused while it holds */
static void test_hello_clears_and_raw_pwm_is_refused(void)
{
    quadrature_closed_loop(0);
    quad_wheels_t p = {.inverted = {true, true}};
    TEST_ASSERT_TRUE(run(&p, 16384, 1000) > 0);
    ah_raw(500, 500, 200);
    ah_settle();
    TEST_ASSERT_EQUAL_INT(0, fake_motor[0].permille);
    ah_hello();
    ah_settle();
    TEST_ASSERT_FALSE(app_status_flags() & CNP_STATUS_RUNAWAY);
    ah_raw(500, 500, 200);
    ah_settle();
    TEST_ASSERT_EQUAL_INT(500, fake_motor[0].permille);
}

/* the polarity is persisted and negates the reported ticks (quadrature only) */
static void test_polarity_negates_ticks_and_persists(void)
{
    quadrature_closed_loop(CNP_ENCODER_POLARITY_LEFT_INVERTED);
    fake_encoder[0] = 1234;
    fake_encoder[1] = 99;
    TEST_ASSERT_EQUAL_INT(-1234, control_count(app_settings(), 0));
    TEST_ASSERT_EQUAL_INT(99, control_count(app_settings(), 1));
    ah_send(CNP_MSG_SAVE_CALIBRATION, NULL, 0);
    ah_settle();
    for (int i = 0; i < 2000 && settings_save_pending(); i++) {
        ah_run_ms(1);
    }
    fake_board_reset(true);
    app_init();
    TEST_ASSERT_EQUAL_INT(CNP_ENCODER_POLARITY_LEFT_INVERTED, app_settings()->config.encoder_polarity);
    fake_encoder[0] = 7;
    TEST_ASSERT_EQUAL_INT(-7, control_count(app_settings(), 0));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_inverted_encoder_trips_the_runaway_failsafe);
    RUN_TEST(test_full_reversal_does_not_trip);
    RUN_TEST(test_hello_clears_and_raw_pwm_is_refused);
    RUN_TEST(test_polarity_negates_ticks_and_persists);
    return UNITY_END();
}
