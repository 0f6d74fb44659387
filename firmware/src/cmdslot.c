/* cmdslot.c: latest-wins command slot with a time-to-live failsafe. */
#include "cmdslot.h"

#include "fw_config.h"
#include "proto/cnp_frame.h"

void cmdslot_init(cmdslot_t *s)
{
    s->kind = CMD_WAITING;
    s->left = s->right = 0;
    s->seq = 0;
    s->have_seq = false;
    s->ttl_ms = 0;
    s->start_ms = 0;
}

void cmdslot_resync(cmdslot_t *s)
{
    s->have_seq = false;
}

bool cmdslot_offer(cmdslot_t *s, cmd_kind_t kind, uint16_t seq, int16_t left, int16_t right,
                   uint16_t ttl_ms, uint16_t default_ttl_ms, uint32_t now_ms)
{
    if (s->have_seq && !cnp_seq_newer(seq, s->seq)) {
        return false;
    }
    s->kind = kind;
    s->left = left;
    s->right = right;
    s->seq = seq;
    s->have_seq = true;
    s->ttl_ms = ttl_ms != 0 ? ttl_ms : default_ttl_ms;
    if (s->ttl_ms > FW_TTL_HARD_MAX_MS) {
        s->ttl_ms = FW_TTL_HARD_MAX_MS; /* whatever the caller and the settings say */
    }
    s->start_ms = now_ms;
    return true;
}

void cmdslot_stop(cmdslot_t *s, uint16_t seq)
{
    s->kind = CMD_STOPPED;
    s->left = s->right = 0;
    /* the baseline only moves forward: an older STOP (a second tool, a late frame) must not
     * let older DRIVEs run again, nor lock the host out until its counter catches up */
    if (!s->have_seq || cnp_seq_newer(seq, s->seq)) {
        s->seq = seq;
        s->have_seq = true;
    }
}

bool cmdslot_tick(cmdslot_t *s, uint32_t now_ms)
{
    if (!cmdslot_active(s)) {
        return false;
    }
    /* unsigned difference: correct across the 49-day wrap of the millisecond clock */
    if ((uint32_t)(now_ms - s->start_ms) < s->ttl_ms) {
        return false;
    }
    s->kind = CMD_EXPIRED;
    s->left = s->right = 0;
    return true;
}
