/* encoder.h: encoder maths shared by the ISRs and the control loop: the quadrature step
 * table, the single-channel direction rule, and the windowed speed estimate. */
#ifndef ENCODER_H
#define ENCODER_H

#include <stdbool.h>
#include <stdint.h>

#include "fw_config.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Quadrature: state = (A << 1) | B; index = (previous << 2) | current. +1 when A leads B
 * (forward), -1 when B leads, 0 for no change or an impossible double step. */
extern const int8_t encoder_quad_table[16];

static inline int8_t encoder_quad_step(uint8_t prev_state, uint8_t state)
{
    return encoder_quad_table[((prev_state & 3u) << 2) | (state & 3u)];
}

/* Single channel: every edge is one tick, counted in the direction of the last non-zero
 * PWM applied (a coasting wheel keeps turning the way it was driven). */
static inline int8_t encoder_single_step(int16_t last_pwm_sign)
{
    return last_pwm_sign < 0 ? -1 : 1;
}

/* Hall glitch filter. An edge is stamped with the millisecond clock and the Timer2 count within
 * that millisecond (FW_EDGE_SUBS_PER_MS counts of FW_EDGE_SUB_US); it is a tick only if it comes
 * at least min_subs counts after the previous accepted edge of that wheel. Integer only and
 * short: it runs in the INT0/INT1 handlers. */
typedef struct {
    uint32_t ms; /* stamp of the last accepted edge */
    uint8_t sub;
} encoder_edge_t;

/* CONFIG.min_edge_us in Timer2 counts (0: the filter is off). */
static inline uint16_t encoder_edge_min_subs(uint16_t min_edge_us)
{
    return (uint16_t)(min_edge_us / FW_EDGE_SUB_US);
}

/* Beyond this many milliseconds any edge passes, whatever min_subs: the interval is then
 * computed in 16 bits only when it is short, and a long pause (the 32-bit clock's difference
 * is right across its wrap) is never mistaken for a short one. */
#define ENCODER_EDGE_LONG_MS (FW_EDGE_MIN_MAX_US / 1000u + 1u)
_Static_assert((ENCODER_EDGE_LONG_MS + 1u) * FW_EDGE_SUBS_PER_MS < 32767u, "the short interval fits int16");

/* true: the edge at (ms, sub) is a tick, and becomes the last accepted edge; false: a glitch. */
static inline bool encoder_edge_accept(encoder_edge_t *last, uint32_t ms, uint8_t sub, uint16_t min_subs)
{
    uint32_t dms = ms - last->ms;
    if (min_subs != 0 && dms <= ENCODER_EDGE_LONG_MS) {
        int16_t d = (int16_t)((int16_t)((uint8_t)dms * (uint8_t)FW_EDGE_SUBS_PER_MS) + (int16_t)sub -
                              (int16_t)last->sub);
        if (d < (int16_t)min_subs) {
            return false;
        }
    }
    last->ms = ms;
    last->sub = sub;
    return true;
}

/* Speed over a sliding window of FW_SPEED_STEPS samples taken every FW_SPEED_STEP_MS. */
typedef struct {
    int32_t history[FW_SPEED_STEPS];
    uint8_t next;   /* index of the oldest sample, overwritten next */
    uint8_t filled; /* samples held, up to FW_SPEED_STEPS */
    int16_t tps;    /* last estimate, ticks/s, saturated to int16 */
} encoder_speed_t;

void encoder_speed_init(encoder_speed_t *e, int32_t count);
/* Feed the count every FW_SPEED_STEP_MS; returns the new estimate in ticks/s. */
int16_t encoder_speed_sample(encoder_speed_t *e, int32_t count);

#ifdef __cplusplus
}
#endif

#endif
