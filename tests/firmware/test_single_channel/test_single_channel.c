/* test_single_channel.c: the closed loop on single-channel hall encoders against a wheel with
 * inertia. The board counts every edge in the direction of the last non-zero PWM it applied, as
 * board_avr.c does, so a loop that drives against a wheel still turning the old way sees its
 * speed with the wrong sign. */
#include <unity.h> /* first, as in every suite: PlatformIO finds the framework by it */

#include "app_harness.h"

/* no libm: the suites build under PlatformIO's native environment too */
static double absd(double v) { return v < 0.0 ? -v : v; }

void setUp(void) { ah_setup(); }
void tearDown(void) {}

/* a first-order wheel: tau 200 ms driven, 30 ms braked, 1 s coasting; steady speed
 * gain * PWM ticks/s. The calibration is the identity (ratio 1.0 -> 1000 permille) and
 * max_speed_tps 1000, so gain 1.0 is a right calibration and 0.5 a 2x error. */
typedef struct {
    double w[2];     /* true speed, ticks/s */
    double frac[2];  /* ticks not yet counted */
    int sign[2];     /* direction the board counts in: the last non-zero PWM's sign */
    double gain;
    int last[2];     /* sign of the last non-zero PWM seen by hold(), across calls */
} wheel_t;

static void wheel_step_1ms(wheel_t *p)
{
    for (int m = 0; m < 2; m++) {
        int16_t pwm = fake_motor[m].permille;
        double target = 0.0, tau;
        if (pwm != 0) {
            target = p->gain * pwm;
            tau = 0.200;
            p->sign[m] = pwm > 0 ? 1 : -1;
        } else {
            tau = fake_motor[m].brake ? 0.030 : 1.0;
        }
        p->w[m] += (target - p->w[m]) * (0.001 / tau); /* first order, 1 ms Euler steps */
        p->frac[m] += absd(p->w[m]) * 0.001; /* a hall sensor sees edges, not their direction */
        while (p->frac[m] >= 1.0) {
            p->frac[m] -= 1.0;
            fake_encoder[m] += p->sign[m];
        }
    }
}

static void closed_loop_single(void)
{
    cnp_set_config_t c = ah_config();
    uint8_t err;
    c.telemetry_period_ms = 0;
    c.control_mode = CNP_CONTROL_MODE_CLOSED_LOOP;
    c.encoder_mode = CNP_ENCODER_MODE_SINGLE_CHANNEL;
    c.max_speed_tps = 1000;
    c.stop_mode = CNP_STOP_MODE_BRAKE;
    TEST_ASSERT_EQUAL_INT(CNP_MSG_ACK, ah_set_config(&c, &err));
}

typedef struct {
    int flips;        /* sign changes of the applied PWM (zeros skipped) */
    int opposed_ms;   /* ms the PWM had the opposite sign of the target */
    int backwards_ms; /* ms the wheel turned against the target by more than 5 % of it */
} run_t;

/* hold DRIVE(ratio) for ms, re-sent every 100 ms, one wheel step per firmware ms */
static run_t hold(wheel_t *p, int16_t ratio, int ms)
{
    run_t r = {0, 0, 0};
    int *last = p->last;
    for (int t = 0; t < ms; t++) {
        if (t % 100 == 0) {
            ah_drive(ratio, ratio, 300);
        }
        wheel_step_1ms(p);
        ah_run_ms(1);
        for (int m = 0; m < 2; m++) {
            int16_t pwm = fake_motor[m].permille;
            int s = pwm > 0 ? 1 : (pwm < 0 ? -1 : 0);
            if (s != 0 && last[m] != 0 && s != last[m]) {
                r.flips++;
            }
            if (s != 0) {
                last[m] = s;
            }
            if ((long)s * ratio < 0) {
                r.opposed_ms++;
            }
            if (p->w[m] * ratio < 0 && absd(p->w[m]) > 0.05 * absd(ratio * 1000.0 / 32767)) {
                r.backwards_ms++;
            }
        }
    }
    return r;
}

/* full forward, then full reverse: one change of sign per wheel, through a brake */
static void test_reversal_brakes_then_reverses_once(void)
{
    closed_loop_single();
    wheel_t p = {.sign = {1, 1}, .gain = 1.0};
    hold(&p, 32767, 1500);
    TEST_ASSERT_TRUE(p.w[0] > 900);
    run_t r = hold(&p, -32767, 100); /* the first 100 ms after the step */
    TEST_ASSERT_EQUAL_INT(0, r.flips);     /* still braking: the wheel has not stopped yet */
    TEST_ASSERT_EQUAL_INT(0, r.opposed_ms);
    r = hold(&p, -32767, 1500);
    TEST_ASSERT_TRUE(r.flips <= 2); /* exactly one per wheel, the reversal itself */
    TEST_ASSERT_EQUAL_INT(0, r.opposed_ms);
    TEST_ASSERT_TRUE(p.w[0] < -900 && p.w[1] < -900);
    /* and the speed the firmware measures agrees with the wheel's sign */
    TEST_ASSERT_TRUE(app_control()->speed[0].tps < -800);
}

/* a 2x calibration error (the wheel gives half the speed per PWM the calibration says):
 * the integral has to do half the work, and the output never pulls against the target */
static void test_forward_command_never_drives_backwards(void)
{
    closed_loop_single();
    wheel_t p = {.sign = {1, 1}, .gain = 0.5};
    hold(&p, -16384, 2000);
    run_t r = hold(&p, 16384, 5000);
    TEST_ASSERT_TRUE(r.flips <= 2);
    TEST_ASSERT_EQUAL_INT(0, r.opposed_ms);
    TEST_ASSERT_TRUE(r.backwards_ms < 2 * 150); /* only while it brakes from reverse */
    TEST_ASSERT_TRUE((long)p.w[0] >= 450 && (long)p.w[0] <= 550); /* and it gets there */
    TEST_ASSERT_TRUE((long)p.w[1] >= 450 && (long)p.w[1] <= 550);
}

/* a step from slow to fast forward: no sign flip at all, no braking needed */
static void test_step_same_sign_no_chatter(void)
{
    closed_loop_single();
    wheel_t p = {.sign = {1, 1}, .gain = 2.0}; /* a 2x error the other way: overshoot */
    hold(&p, 6554, 1500);
    run_t r = hold(&p, 32767, 1500);
    r.flips += hold(&p, 3277, 1500).flips; /* and a step down */
    TEST_ASSERT_EQUAL_INT(0, r.flips);
    TEST_ASSERT_EQUAL_INT(0, r.opposed_ms);
}

/* the integral starts again from zero when the target's sign changes */
static void test_integral_resets_on_sign_change(void)
{
    closed_loop_single();
    wheel_t p = {.sign = {1, 1}, .gain = 0.5};
    hold(&p, 16384, 2000);
    TEST_ASSERT_TRUE(app_control()->pi[0].integral > 0); /* it made up for the weak wheel */
    ah_drive(-16384, -16384, 300);
    ah_settle();
    TEST_ASSERT_EQUAL_INT(0, app_control()->pi[0].integral);
    TEST_ASSERT_EQUAL_INT(0, app_control()->correction[0]);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_reversal_brakes_then_reverses_once);
    RUN_TEST(test_forward_command_never_drives_backwards);
    RUN_TEST(test_step_same_sign_no_chatter);
    RUN_TEST(test_integral_resets_on_sign_change);
    return UNITY_END();
}
