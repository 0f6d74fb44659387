/* fake_board.c: the board layer for the native tests (see fake_board.h). */
#include "fake_board.h"

#include <assert.h>
#include <string.h>

#include "encoder.h"
#include "txq.h"

uint32_t fake_millis;
fake_motor_t fake_motor[2];
int32_t fake_encoder[2];
uint8_t fake_encoder_mode;
uint8_t fake_reset_cause;
uint16_t fake_bod_mv;
uint16_t fake_rx_overruns;
bool fake_led;
unsigned fake_watchdog_kicks;
uint16_t fake_min_edge_us;
uint16_t fake_glitches[2];
static encoder_edge_t edge_last[2]; /* the glitch filter's state, as the ISRs keep it */
static uint64_t edge_clock_ms;      /* the millisecond the filter has been ticked up to */

uint8_t fake_eeprom[FAKE_EEPROM_SIZE];
unsigned fake_eeprom_writes;
unsigned fake_eeprom_busy_polls;
int fake_eeprom_stuck_addr = -1;
static unsigned eeprom_busy_left;

#define RX_CAP 4096u
static uint8_t rx_buf[RX_CAP];
static size_t rx_head, rx_tail;

void fake_board_reset(bool keep_eeprom)
{
    fake_millis = 0;
    memset(fake_motor, 0, sizeof fake_motor);
    memset(fake_encoder, 0, sizeof fake_encoder);
    fake_encoder_mode = 0xFF;
    fake_reset_cause = 0x01;
    fake_bod_mv = 2700; /* the stock UNO fuse */
    fake_rx_overruns = 0;
    fake_led = false;
    fake_watchdog_kicks = 0;
    fake_min_edge_us = 0xFFFFu; /* never set */
    memset(fake_glitches, 0, sizeof fake_glitches);
    edge_last[0] = edge_last[1] = (encoder_edge_t){ENCODER_EDGE_NEVER, 0};
    edge_clock_ms = 0;
    if (!keep_eeprom) {
        memset(fake_eeprom, 0xFF, sizeof fake_eeprom);
    }
    fake_eeprom_writes = 0;
    fake_eeprom_busy_polls = 0;
    fake_eeprom_stuck_addr = -1;
    eeprom_busy_left = 0;
    rx_head = rx_tail = 0;
}

void fake_rx_push(const uint8_t *bytes, size_t n)
{
    if (rx_tail == rx_head) {
        rx_tail = rx_head = 0; /* drained: start over, so long tests never fill the buffer */
    }
    assert(rx_head + n <= RX_CAP);
    for (size_t i = 0; i < n; i++) {
        rx_buf[rx_head++] = bytes[i];
    }
}

size_t fake_rx_pending(void)
{
    return rx_head - rx_tail;
}

size_t fake_tx_drain(uint8_t *out, size_t cap)
{
    size_t n = 0;
    uint8_t b;
    while (n < cap && txq_next(&b)) {
        out[n++] = b;
    }
    return n;
}

void board_init(void) {}
uint8_t board_reset_cause(void) { return fake_reset_cause; }
uint16_t board_bod_mv(void) { return fake_bod_mv; }
void board_watchdog_kick(void) { fake_watchdog_kicks++; }
uint32_t board_millis(void) { return fake_millis; }

void board_motor_set(uint8_t motor, int16_t permille, bool brake)
{
    fake_motor[motor].permille = permille;
    fake_motor[motor].brake = (permille == 0) && brake;
    fake_motor[motor].writes++;
}

void board_encoder_quadrature(bool quadrature) { fake_encoder_mode = quadrature ? 1 : 0; }
int32_t board_encoder_count(uint8_t motor) { return fake_encoder[motor]; }


void board_encoder_filter(uint16_t min_edge_us) { fake_min_edge_us = min_edge_us; }
uint16_t board_encoder_glitches(uint8_t motor) { return fake_glitches[motor]; }

bool fake_edge_at_us(uint8_t motor, uint64_t us)
{
    /* the 1 kHz tick up to this edge's millisecond (beyond 255 ticks the filter saturates) */
    uint64_t ms = us / 1000u;
    assert(ms >= edge_clock_ms);
    if (ms - edge_clock_ms > 300u) {
        edge_clock_ms = ms - 300u;
    }
    for (; edge_clock_ms < ms; edge_clock_ms++) {
        encoder_edge_tick(&edge_last[0]);
        encoder_edge_tick(&edge_last[1]);
    }
    uint8_t sub = encoder_edge_sub((uint8_t)((us % 1000u) / FW_EDGE_SUB_US), false);
    if (!encoder_edge_accept(&edge_last[motor], sub, encoder_edge_min_subs(fake_min_edge_us))) {
        if (fake_glitches[motor] != UINT16_MAX) {
            fake_glitches[motor]++;
        }
        return false;
    }
    fake_encoder[motor] += 1;
    return true;
}

bool board_uart_getc(uint8_t *byte)
{
    if (rx_tail == rx_head) {
        return false;
    }
    *byte = rx_buf[rx_tail++];
    return true;
}

uint16_t board_uart_rx_overruns(void) { return fake_rx_overruns; }
void board_uart_kick(void) {}
uint8_t board_irq_save(void) { return 0; }
void board_irq_restore(uint8_t state) { (void)state; }

bool board_eeprom_ready(void)
{
    if (eeprom_busy_left > 0) {
        eeprom_busy_left--;
        return false;
    }
    return true;
}

uint8_t board_eeprom_read(uint16_t addr)
{
    return addr < FAKE_EEPROM_SIZE ? fake_eeprom[addr] : 0xFF;
}

void board_eeprom_write(uint16_t addr, uint8_t value)
{
    fake_eeprom_writes++;
    eeprom_busy_left = fake_eeprom_busy_polls;
    if (addr < FAKE_EEPROM_SIZE && (int)addr != fake_eeprom_stuck_addr) {
        fake_eeprom[addr] = value;
    }
}

void board_led_set(bool on) { fake_led = on; }
