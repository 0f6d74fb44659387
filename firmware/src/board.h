/* board.h: what the hardware-free logic needs from the board (ATmega328P in board_avr.c,
 * a recording fake in the native tests). Names no register; units are the protocol's. */
#ifndef BOARD_H
#define BOARD_H

#include <stdbool.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define BOARD_MOTOR_LEFT 0
#define BOARD_MOTOR_RIGHT 1

/* Pins, timers, UART, encoders and the watchdog; motors start stopped (coast). */
void board_init(void);

/* Reset cause (bit0 power-on, bit1 external, bit2 brown-out, bit3 watchdog, bit7 unknown:
 * the bootloader cleared MCUSR and did not hand it over), see boot_info.h. */
uint8_t board_reset_cause(void);
#define BOARD_RESET_UNKNOWN 0x80u

/* Brown-out detector level from the extended fuse, read at boot: mV, 0 off, 0xFFFF unknown. */
uint16_t board_bod_mv(void);

void board_watchdog_kick(void);

/* Milliseconds since reset from the 1 kHz control tick (wraps after 49 days). */
uint32_t board_millis(void);

/* Signed duty in permille (-1000..1000; sign = direction). 0 stops the motor, braking
 * (both inputs high, full enable) when brake is true, else coasting (both low, PWM 0). */
void board_motor_set(uint8_t motor, int16_t permille, bool brake);

/* Encoders: quadrature (A and B, x4), or single channel (A only, each edge counted in the
 * direction of the last non-zero PWM applied). */
void board_encoder_quadrature(bool quadrature);
/* Ticks counted since reset, read atomically. */
int32_t board_encoder_count(uint8_t motor);
/* Hall glitch filter on channel A (INT0/INT1): an edge closer than min_edge_us to the last
 * accepted edge of that wheel is not counted (0: every edge counts); and the edges so
 * rejected since reset, per wheel, saturating. */
void board_encoder_filter(uint16_t min_edge_us);
uint16_t board_encoder_glitches(uint8_t motor);

/* UART: one received byte if there is one; bytes lost because the RX ring was full. */
bool board_uart_getc(uint8_t *byte);
uint16_t board_uart_rx_overruns(void);
/* Start the transmitter if it idles: it pulls bytes with txq_next(). */
void board_uart_kick(void);

/* Interrupt masking for short critical sections shared with ISRs. */
uint8_t board_irq_save(void);
void board_irq_restore(uint8_t state);

/* EEPROM, non-blocking: write only when ready (one byte takes about 3.4 ms). */
bool board_eeprom_ready(void);
uint8_t board_eeprom_read(uint16_t addr);
void board_eeprom_write(uint16_t addr, uint8_t value);

void board_led_set(bool on);

/* Keeps the compiler from moving memory accesses across this point: a ring buffer's data
 * must be written (or read) before the index an interrupt looks at is published. */
static inline void board_barrier(void)
{
    __asm__ __volatile__("" ::: "memory");
}

#ifdef __cplusplus
}
#endif

#endif
