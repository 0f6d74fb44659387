/* control.c: command in force -> PWM per motor (calibration, dead band, optional PI). */
#include "control.h"

#include "board.h"
#include "fw_config.h"

void control_init(control_t *c)
{
    for (uint8_t m = 0; m < 2; m++) {
        encoder_speed_init(&c->speed[m], board_encoder_count(m));
        c->applied[m] = 0;
    }
    control_forget(c);
    control_reset(c);
    control_clear_fault(c);
}

int32_t control_count(const settings_t *s, uint8_t motor)
{
    int32_t n = board_encoder_count(motor);
    bool inverted = s->config.encoder_mode == CNP_ENCODER_MODE_QUADRATURE &&
                    (s->config.encoder_polarity & (1u << motor)) != 0;
    return inverted ? (int32_t)(0u - (uint32_t)n) : n;
}

void control_reseed(control_t *c, const settings_t *s)
{
    for (uint8_t m = 0; m < 2; m++) {
        encoder_speed_init(&c->speed[m], control_count(s, m));
    }
}

void control_clear_fault(control_t *c)
{
    c->runaway = false;
    c->runaway_steps[0] = c->runaway_steps[1] = 0;
}

void control_forget(control_t *c)
{
    c->ahead_valid = false;
}

void control_prepare(control_t *c, const settings_t *s, int16_t left, int16_t right)
{
    c->ahead_cmd[0] = left;
    c->ahead_cmd[1] = right;
    c->ahead_ff[0] = calib_drive(s->calib, BOARD_MOTOR_LEFT, left);
    c->ahead_ff[1] = calib_drive(s->calib, BOARD_MOTOR_RIGHT, right);
    c->ahead_valid = true;
}

void control_reset(control_t *c)
{
    for (uint8_t m = 0; m < 2; m++) {
        pi_reset(&c->pi[m]);
        c->correction[m] = 0;
        c->target_sign[m] = 0;
        c->reversing[m] = false;
    }
}

static int16_t clamp_pwm(int32_t v)
{
    return (int16_t)(v > 1000 ? 1000 : (v < -1000 ? -1000 : v));
}

static bool closed_loop(const cmdslot_t *slot, const settings_t *s)
{
    return slot->kind == CMD_DRIVE && s->config.control_mode == CNP_CONTROL_MODE_CLOSED_LOOP;
}

/* which motors brake on a zero: both with stop_mode brake, none with coast */
static uint8_t stop_brakes(const settings_t *s)
{
    return s->config.stop_mode == CNP_STOP_MODE_BRAKE ? 3u : 0u;
}

/* The registers first; what was applied is recorded after them. A zero brakes the motors
 * whose bit is set in brakes (bit 0 left, bit 1 right) and coasts the others. */
static void write_motors(control_t *c, int16_t left, int16_t right, uint8_t brakes)
{
    board_motor_set(BOARD_MOTOR_LEFT, left, (brakes & 1u) != 0);
    board_motor_set(BOARD_MOTOR_RIGHT, right, (brakes & 2u) != 0);
    c->applied[BOARD_MOTOR_LEFT] = left;
    c->applied[BOARD_MOTOR_RIGHT] = right;
}

/* ---- single-channel encoders ---------------------------------------------------------
 * A hall sensor on one channel says that the wheel turned, not which way: the board counts
 * each edge in the direction of the last non-zero PWM. Driving against a wheel that still
 * turns the old way would flip that direction, give the speed the wrong sign and turn the PI
 * into positive feedback. So in this mode the output never opposes the target's sign (zero,
 * braked, instead), the PI starts afresh when the target's sign changes, and a reversal
 * brakes until the wheel has (nearly) stopped before it drives the other way. */

/* at most one tick in the 40 ms speed window: the wheel has (nearly) stopped */
#define STOPPED_TPS 25

static bool single_channel_loop(const settings_t *s)
{
    return s->config.encoder_mode == CNP_ENCODER_MODE_SINGLE_CHANNEL;
}

static void track_target(control_t *c, uint8_t m, int16_t cmd)
{
    int8_t sign = (int8_t)(cmd > 0 ? 1 : (cmd < 0 ? -1 : 0));
    if (sign == c->target_sign[m]) {
        return;
    }
    pi_reset(&c->pi[m]);
    c->correction[m] = 0;
    int16_t tps = c->speed[m].tps;
    if ((sign > 0 && tps < -STOPPED_TPS) || (sign < 0 && tps > STOPPED_TPS)) {
        c->reversing[m] = true;
    }
    c->target_sign[m] = sign;
}

/* the output for motor m, and whether a zero of it must brake */
static int16_t guard_output(const control_t *c, uint8_t m, int16_t out, uint8_t *brakes)
{
    int8_t sign = c->target_sign[m];
    if (c->reversing[m] || (sign > 0 && out < 0) || (sign < 0 && out > 0)) {
        *brakes |= (uint8_t)(1u << m);
        return 0;
    }
    return out;
}

/* a zero command stops the wheel even in closed loop: no creeping on the PI */
static int16_t with_correction(int16_t ff, int16_t correction)
{
    return ff != 0 ? clamp_pwm((int32_t)ff + correction) : ff;
}

void control_apply(control_t *c, const cmdslot_t *slot, const settings_t *s)
{
    int16_t left = 0, right = 0;
    if (c->runaway) {
        write_motors(c, 0, 0, stop_brakes(s)); /* held off until STOP or HELLO */
        control_reset(c);
        return;
    }
    /* from boot until the first command the motors coast, whatever stop_mode says: a robot
     * that is pushed by hand, or sits on a slope, is not fought by its own bridge */
    uint8_t brakes = slot->kind == CMD_WAITING ? 0u : stop_brakes(s);
    bool pi_on = closed_loop(slot, s);
    if (slot->kind == CMD_RAW_PWM) {
        left = clamp_pwm(slot->left);
        right = clamp_pwm(slot->right);
    } else if (slot->kind == CMD_DRIVE) {
        if (c->ahead_valid && c->ahead_cmd[0] == slot->left && c->ahead_cmd[1] == slot->right) {
            left = c->ahead_ff[0];
            right = c->ahead_ff[1];
        } else {
            left = calib_drive(s->calib, BOARD_MOTOR_LEFT, slot->left);
            right = calib_drive(s->calib, BOARD_MOTOR_RIGHT, slot->right);
        }
        if (pi_on) {
            if (single_channel_loop(s)) {
                track_target(c, BOARD_MOTOR_LEFT, slot->left);
                track_target(c, BOARD_MOTOR_RIGHT, slot->right);
            }
            left = with_correction(left, c->correction[BOARD_MOTOR_LEFT]);
            right = with_correction(right, c->correction[BOARD_MOTOR_RIGHT]);
            if (single_channel_loop(s)) {
                left = guard_output(c, BOARD_MOTOR_LEFT, left, &brakes);
                right = guard_output(c, BOARD_MOTOR_RIGHT, right, &brakes);
            }
        }
    }
    write_motors(c, left, right, brakes);
    /* after the PWM registers: bookkeeping that the output does not depend on */
    if (!pi_on) {
        control_reset(c);
    }
}

/* ratio (Q15) * max_speed_tps, saturated to int16 */
static int16_t target_tps(int16_t ratio_q15, uint16_t max_speed_tps)
{
    int32_t t = ((int32_t)ratio_q15 * (int32_t)max_speed_tps) >> 15;
    return (int16_t)(t > INT16_MAX ? INT16_MAX : (t < -INT16_MAX ? -INT16_MAX : t));
}

/* the output saturated one way while the wheel measurably turns the other */
static bool against_the_wheel(int16_t pwm, int16_t tps)
{
    return (pwm >= 1000 && tps < -STOPPED_TPS) || (pwm <= -1000 && tps > STOPPED_TPS);
}

#define RUNAWAY_STEPS ((FW_RUNAWAY_MS + FW_SPEED_STEP_MS - 1u) / FW_SPEED_STEP_MS)

bool control_speed_step(control_t *c, const cmdslot_t *slot, const settings_t *s)
{
    for (uint8_t m = 0; m < 2; m++) {
        encoder_speed_sample(&c->speed[m], control_count(s, m));
    }
    if (!closed_loop(slot, s) || c->runaway) {
        c->runaway_steps[0] = c->runaway_steps[1] = 0;
        return false;
    }
    int16_t cmd[2] = {slot->left, slot->right};
    int16_t pwm[2];
    uint8_t brakes = stop_brakes(s);
    bool single = single_channel_loop(s);
    for (uint8_t m = 0; m < 2; m++) {
        int16_t ff = calib_drive(s->calib, m, cmd[m]);
        if (single) {
            track_target(c, m, ff != 0 ? cmd[m] : 0);
            if (c->reversing[m]) {
                int16_t tps = c->speed[m].tps;
                if (tps > STOPPED_TPS || tps < -STOPPED_TPS) {
                    pwm[m] = guard_output(c, m, 0, &brakes); /* still braking */
                    continue;
                }
                c->reversing[m] = false;
            }
        }
        if (ff == 0) {
            pi_reset(&c->pi[m]);
            c->correction[m] = 0;
            pwm[m] = 0;
            continue;
        }
        int32_t integral = c->pi[m].integral;
        int16_t out = pi_step(&c->pi[m], ff, target_tps(cmd[m], s->config.max_speed_tps),
                              c->speed[m].tps, s->config.kp, s->config.ki);
        if (single) {
            int16_t kept = guard_output(c, m, out, &brakes);
            if (kept != out) {
                /* held at zero: the integral must not wind further the opposing way */
                bool further = ff > 0 ? c->pi[m].integral < integral : c->pi[m].integral > integral;
                if (further) {
                    c->pi[m].integral = integral;
                }
                out = kept;
            }
        }
        c->correction[m] = (int16_t)(out - ff);
        pwm[m] = out;
        /* single channel takes its direction from the output, so it cannot see this */
        if (!single && against_the_wheel(out, c->speed[m].tps)) {
            if (++c->runaway_steps[m] >= RUNAWAY_STEPS) {
                c->runaway = true;
            }
        } else {
            c->runaway_steps[m] = 0;
        }
    }
    if (c->runaway) {
        write_motors(c, 0, 0, stop_brakes(s));
        control_reset(c);
        return true;
    }
    write_motors(c, pwm[0], pwm[1], brakes);
    return false;
}
