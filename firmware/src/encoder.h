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

/* Hall glitch filter. An edge is a tick only if it comes at least min_subs Timer2 counts
 * (FW_EDGE_SUB_US each, FW_EDGE_SUBS_PER_MS to the millisecond) after the previous accepted edge
 * of that wheel. The time since that edge is kept as whole milliseconds, ticked by the 1 kHz
 * interrupt (saturating, so a long pause is never mistaken for a short one, and the millisecond
 * clock's wrap does not matter), plus the Timer2 count within the millisecond. 8-bit state and a
 * 16-bit difference: it runs in the INT0/INT1 handlers, which must stay short. */
typedef struct {
    uint8_t age; /* milliseconds ticked since the last accepted edge; 255: long ago (or never) */
    uint8_t sub; /* that edge's Timer2 count, counted from the start of the millisecond age counts from */
} encoder_edge_t;

#define ENCODER_EDGE_NEVER 255u

/* CONFIG.min_edge_us in Timer2 counts (0: the filter is off). */
static inline uint16_t encoder_edge_min_subs(uint16_t min_edge_us)
{
    return (uint16_t)(min_edge_us / FW_EDGE_SUB_US);
}

/* The 1 kHz tick, for each wheel. */
static inline void encoder_edge_tick(encoder_edge_t *e)
{
    if (e->age != ENCODER_EDGE_NEVER) {
        e->age++;
    }
}

/* An edge's count within the millisecond from Timer2's count: when the compare match has
 * cleared the counter but its interrupt has not run yet (an edge's ISR holds it off), the
 * count belongs to the next millisecond, which the tick has not counted yet. */
static inline uint8_t encoder_edge_sub(uint8_t tcnt, bool tick_pending)
{
    return (tick_pending && tcnt < FW_EDGE_SUBS_PER_MS / 2u) ? (uint8_t)(tcnt + FW_EDGE_SUBS_PER_MS) : tcnt;
}

/* Beyond this many milliseconds any edge passes, whatever min_subs. */
#define ENCODER_EDGE_LONG_MS (FW_EDGE_MIN_MAX_US / 1000u + 1u)
_Static_assert(ENCODER_EDGE_LONG_MS < ENCODER_EDGE_NEVER, "a pause that long is still seen as one");
_Static_assert((ENCODER_EDGE_LONG_MS + 2u) * FW_EDGE_SUBS_PER_MS < 32767u, "the interval fits int16");

/* true: an edge at count sub (encoder_edge_sub) is a tick, and becomes the last accepted edge;
 * false: a glitch. */
static inline bool encoder_edge_accept(encoder_edge_t *e, uint8_t sub, uint16_t min_subs)
{
    uint8_t age = e->age;
    if (age <= ENCODER_EDGE_LONG_MS) {
        int16_t d = (int16_t)((int16_t)(age * FW_EDGE_SUBS_PER_MS) + (int16_t)sub - (int16_t)e->sub);
        if (d < (int16_t)min_subs) {
            return false;
        }
    }
    e->age = 0;
    e->sub = sub;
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
