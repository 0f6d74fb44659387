/* txq.c: transmit queue shared between the main loop (producer) and the UART ISR (consumer).
 * The ring's head moves only after a whole frame is copied, so the ISR never sees half of one. */
#include "txq.h"

#include "board.h"
#include "counters.h"

#define RING_MASK (TXQ_RING_SIZE - 1u)
#define NO_SLOT (-1)

static uint8_t ring[TXQ_RING_SIZE];
static volatile uint8_t ring_head; /* written by the main loop */
static volatile uint8_t ring_tail; /* written by the ISR */
static bool in_ring_frame;         /* ISR: a ring frame is part-sent, finish it first */

static uint8_t slot[2][TXQ_TELEMETRY_MAX];
static uint8_t slot_len[2];
static volatile int8_t slot_sending = NO_SLOT; /* ISR owns this slot while it sends it */
static volatile int8_t slot_pending = NO_SLOT; /* complete, waiting for a frame boundary */
static uint8_t slot_pos;
static int8_t slot_building = 0;

static uint16_t dropped;

void txq_init(void)
{
    uint8_t s = board_irq_save();
    ring_head = ring_tail = 0;
    in_ring_frame = false;
    slot_sending = slot_pending = NO_SLOT;
    slot_pos = 0;
    slot_building = 0;
    dropped = 0;
    board_irq_restore(s);
}

bool txq_put_frame(const uint8_t *frame, uint8_t len)
{
    uint8_t head = ring_head;
    uint8_t used = (uint8_t)((head - ring_tail) & RING_MASK);
    if (len == 0 || len > (uint8_t)(TXQ_RING_SIZE - 1u - used)) {
        uint8_t s = board_irq_save();
        counter_bump(&dropped);
        board_irq_restore(s);
        return false;
    }
    for (uint8_t i = 0; i < len; i++) {
        ring[head] = frame[i];
        head = (uint8_t)((head + 1u) & RING_MASK);
    }
    board_barrier(); /* the whole frame is in the ring before the ISR can see it */
    ring_head = head;
    board_uart_kick();
    return true;
}

uint8_t *txq_telemetry_begin(void)
{
    uint8_t s = board_irq_save();
    if (slot_pending != NO_SLOT) {
        slot_pending = NO_SLOT;
        counter_bump(&dropped);
    }
    slot_building = (slot_sending == 0) ? 1 : 0;
    board_irq_restore(s);
    return slot[slot_building];
}

void txq_telemetry_commit(uint8_t len)
{
    if (len == 0 || len > TXQ_TELEMETRY_MAX) {
        return;
    }
    slot_len[slot_building] = len;
    uint8_t s = board_irq_save();
    slot_pending = slot_building;
    board_irq_restore(s);
    board_uart_kick();
}

bool txq_next(uint8_t *byte)
{
    if (slot_sending == NO_SLOT) {
        if (in_ring_frame || ring_tail != ring_head) {
            uint8_t tail = ring_tail;
            if (tail == ring_head) {
                return false; /* cannot happen: frames are queued whole */
            }
            *byte = ring[tail];
            ring_tail = (uint8_t)((tail + 1u) & RING_MASK);
            in_ring_frame = (*byte != 0); /* COBS: 0x00 only ends a frame */
            return true;
        }
        if (slot_pending == NO_SLOT) {
            return false;
        }
        slot_sending = slot_pending;
        slot_pending = NO_SLOT;
        slot_pos = 0;
    }
    int8_t i = slot_sending;
    *byte = slot[i][slot_pos++];
    if (slot_pos >= slot_len[i]) {
        slot_sending = NO_SLOT;
    }
    return true;
}

uint16_t txq_dropped(void)
{
    uint8_t s = board_irq_save();
    uint16_t d = dropped;
    board_irq_restore(s);
    return d;
}
