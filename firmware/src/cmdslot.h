/* cmdslot.h: the latest-wins command slot: one command in force, never a queue. A newer
 * DRIVE/RAW_PWM (wrap-aware sequence) replaces it, older or equal ones are dropped; the
 * command's time-to-live stops the motors when no newer one arrives in time. */
#ifndef CMDSLOT_H
#define CMDSLOT_H

#include <stdbool.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef enum {
    CMD_WAITING = 0, /* since boot: motors off until the first valid command */
    CMD_DRIVE,       /* left/right are Q15 ratios */
    CMD_RAW_PWM,     /* left/right are signed permille */
    CMD_STOPPED,     /* by STOP */
    CMD_EXPIRED,     /* failsafe: the time-to-live ran out */
} cmd_kind_t;

typedef struct {
    cmd_kind_t kind;
    int16_t left, right;
    uint16_t seq;      /* of the command in force (DRIVE, RAW_PWM or STOP) */
    bool have_seq;     /* false until the first command, and again after HELLO */
    uint16_t ttl_ms;
    uint32_t start_ms; /* when the command in force arrived */
} cmdslot_t;

void cmdslot_init(cmdslot_t *s);

/* Forget the sequence baseline (a new host session may restart its counter). */
void cmdslot_resync(cmdslot_t *s);

/* Offer a validated DRIVE or RAW_PWM; ttl_ms 0 means default_ttl_ms, and the result is never
 * above FW_TTL_HARD_MAX_MS (the caller clamps to the configured ceiling). Returns false, and
 * changes nothing, when seq is not newer than the command in force. */
bool cmdslot_offer(cmdslot_t *s, cmd_kind_t kind, uint16_t seq, int16_t left, int16_t right,
                   uint16_t ttl_ms, uint16_t default_ttl_ms, uint32_t now_ms);

/* STOP is never stale: it always takes effect. Its sequence becomes the baseline only when
 * it is newer (or there is none): the baseline never moves backwards, HELLO alone resets it. */
void cmdslot_stop(cmdslot_t *s, uint16_t seq);

/* Called every control tick: true exactly once when the time-to-live runs out. */
bool cmdslot_tick(cmdslot_t *s, uint32_t now_ms);

/* Whether motors should be driven (DRIVE or RAW_PWM in force). */
static inline bool cmdslot_active(const cmdslot_t *s)
{
    return s->kind == CMD_DRIVE || s->kind == CMD_RAW_PWM;
}

#ifdef __cplusplus
}
#endif

#endif
