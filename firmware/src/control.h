/* control.h: turns the command in force into motor PWM: open-loop through the calibration
 * and dead band, or closed-loop PI on encoder speed around the same feed-forward. */
#ifndef CONTROL_H
#define CONTROL_H

#include <stdbool.h>
#include <stdint.h>

#include "cmdslot.h"
#include "encoder.h"
#include "pi.h"
#include "settings.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    encoder_speed_t speed[2];
    pi_t pi[2];
    int16_t correction[2]; /* closed loop: last PI output minus its feed-forward */
    int16_t applied[2];    /* signed PWM permille written to the board */
    /* the calibrated feed-forward of one pair of DRIVE ratios, worked out ahead */
    int16_t ahead_cmd[2];
    int16_t ahead_ff[2];
    bool ahead_valid;
    /* closed loop on single-channel encoders: the sign of the target in force, and whether a
     * commanded reversal is braking until the wheel has stopped turning the old way */
    int8_t target_sign[2];
    bool reversing[2];
    /* runaway failsafe: speed steps the output has been saturated against the wheel, and
     * whether the fault holds the motors off (until control_clear_fault: STOP or HELLO) */
    uint8_t runaway_steps[2];
    bool runaway;
} control_t;

void control_init(control_t *c);

/* Compute and write both motors' PWM for the command in force. Called when a command
 * arrives (so a DRIVE reaches the PWM registers at once) and when settings change. */
void control_apply(control_t *c, const cmdslot_t *slot, const settings_t *s);

/* Work out the calibration of a DRIVE's ratios before the command is in force (while the rest
 * of its frame arrives), so that control_apply only looks it up if they become the command.
 * Whatever changes the calibration must call control_forget before the next control_apply. */
void control_prepare(control_t *c, const settings_t *s, int16_t left, int16_t right);
void control_forget(control_t *c);

/* Every FW_SPEED_STEP_MS: new speed estimates, then in closed loop a PI step and a new PWM.
 * Returns true when this step raised the runaway fault (the motors are off from now on). */
bool control_speed_step(control_t *c, const cmdslot_t *slot, const settings_t *s);

/* A wheel's encoder count as the logic sees it: negated in quadrature mode when its bit of
 * encoder_polarity is set. */
int32_t control_count(const settings_t *s, uint8_t motor);

/* Restart the speed estimates from the counts as they are now (after a polarity change). */
void control_reseed(control_t *c, const settings_t *s);

void control_clear_fault(control_t *c);

/* Forget the PI state (e.g. control mode changed). */
void control_reset(control_t *c);

#ifdef __cplusplus
}
#endif

#endif
