/* fake_board.h: a recording board for the native firmware tests: settable clock and encoder
 * counts, captured motor outputs, an RX byte queue, a TX drain through txq_next(), and an
 * EEPROM with write latency and fault injection. */
#ifndef FAKE_BOARD_H
#define FAKE_BOARD_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "board.h"

#define FAKE_EEPROM_SIZE 1024u

typedef struct {
    int16_t permille;
    bool brake;
    unsigned writes;
} fake_motor_t;

extern uint32_t fake_millis;
extern fake_motor_t fake_motor[2];
extern int32_t fake_encoder[2];
extern uint8_t fake_encoder_mode;
extern uint8_t fake_reset_cause;
extern uint16_t fake_bod_mv;
extern uint16_t fake_rx_overruns;
extern bool fake_led;
extern unsigned fake_watchdog_kicks;
extern uint16_t fake_min_edge_us;  /* the glitch filter's setting, as board_encoder_filter got it */
extern uint16_t fake_glitches[2];  /* edges the filter rejected (fake_edge_at_us) */

extern uint8_t fake_eeprom[FAKE_EEPROM_SIZE];
extern unsigned fake_eeprom_writes;     /* byte writes issued */
extern unsigned fake_eeprom_busy_polls; /* polls a write keeps the EEPROM busy */
extern int fake_eeprom_stuck_addr;      /* writes to this address are lost (-1: none) */

/* One channel A edge at an absolute time in microseconds (never earlier than the last one
 * given, on either wheel), through the firmware's glitch filter as the ISRs run it: the 1 kHz
 * tick ages it up to that millisecond, the edge's Timer2 count is its 8-us step within it.
 * Counted as a forward tick if accepted, else in fake_glitches. */
bool fake_edge_at_us(uint8_t motor, uint64_t us);

/* Everything back to power-on, the EEPROM erased (0xFF) unless keep_eeprom. */
void fake_board_reset(bool keep_eeprom);
void fake_rx_push(const uint8_t *bytes, size_t n);
size_t fake_rx_pending(void);
/* Everything the firmware queued for sending, as the UART ISR would pull it. */
size_t fake_tx_drain(uint8_t *out, size_t cap);

#endif
