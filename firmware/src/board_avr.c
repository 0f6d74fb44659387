/* board_avr.c: the ATmega328P board layer: Timer1 PWM, H-bridge pins, encoder ISRs, the
 * 1 kHz tick, UART ISRs, watchdog, EEPROM. ISRs only move a byte or bump a count. */
#include "board.h"

#include <avr/boot.h>
#include <avr/eeprom.h>
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/pgmspace.h>
#include <avr/wdt.h>

#include "board_map.h"
#include "boot_info.h"

_Static_assert(BOOT_RESET_UNKNOWN == BOARD_RESET_UNKNOWN, "boot_info.h and board.h agree");
#include "encoder.h"
#include "txq.h"

/* ---- reset cause, brown-out level -------------------------------------------------------
 * MCUSR and r2 are read and MCUSR cleared before the C runtime starts (.init3): a watchdog
 * reset leaves the watchdog running with its shortest timeout, which would reset again during
 * start-up. .noinit so the clearing of .bss that follows does not erase them. What they mean
 * depends on the bootloader (boot_info.h), decoded in board_init. */
static uint8_t early_mcusr __attribute__((section(".noinit")));
static uint8_t early_r2 __attribute__((section(".noinit")));
static uint8_t reset_cause;
static uint16_t bod_mv;

void board_early_reset_capture(void) __attribute__((naked, used, section(".init3")));
void board_early_reset_capture(void)
{
    uint8_t from_loader;
    __asm__ __volatile__("mov %0, r2" : "=r"(from_loader));
    early_r2 = from_loader;
    early_mcusr = MCUSR;
    MCUSR = 0;
    wdt_disable();
}

uint8_t board_reset_cause(void)
{
    return reset_cause;
}

uint16_t board_bod_mv(void)
{
    return bod_mv;
}

static void boot_info_init(void)
{
    uint16_t loader = pgm_read_word(BOOT_OPTIBOOT_VERSION_ADDR);
    reset_cause = boot_reset_cause(early_mcusr, early_r2, loader);
    bod_mv = boot_bod_mv(boot_lock_fuse_bits_get(GET_EXTENDED_FUSE_BITS));
}

/* ---- interrupts ------------------------------------------------------------------------ */

uint8_t board_irq_save(void)
{
    uint8_t s = SREG;
    cli();
    return s;
}

void board_irq_restore(uint8_t state)
{
    SREG = state;
}

/* ---- 1 kHz tick (Timer2 CTC) ----------------------------------------------------------- */

static volatile uint32_t millis;
/* the glitch filter's last accepted edge of each wheel's A, aged by the tick (ISRs only) */
static encoder_edge_t enc_last_edge[2] = {{ENCODER_EDGE_NEVER, 0}, {ENCODER_EDGE_NEVER, 0}};

/* INT0/INT1 masked after a burst of glitches, until the next tick (see enc_edge_ok) */
static volatile uint8_t enc_masked;
static uint8_t enc_burst[2]; /* glitches of each wheel in this millisecond */

ISR(TIMER2_COMPA_vect)
{
    millis++;
    encoder_edge_tick(&enc_last_edge[BOARD_MOTOR_LEFT]);
    encoder_edge_tick(&enc_last_edge[BOARD_MOTOR_RIGHT]);
    enc_burst[BOARD_MOTOR_LEFT] = 0;
    enc_burst[BOARD_MOTOR_RIGHT] = 0;
    uint8_t m = enc_masked;
    if (m != 0) {
        enc_masked = 0;
        EIMSK |= m; /* an edge meanwhile left its flag set: it is served now */
    }
}

uint32_t board_millis(void)
{
    uint8_t s = board_irq_save();
    uint32_t m = millis;
    board_irq_restore(s);
    return m;
}

/* ---- motors ------------------------------------------------------------------------------ */

static volatile int8_t drive_sign[2] = {1, 1}; /* single-channel encoder direction */

/* permille -> Timer1 counts: p * PWM_TOP / 1000 as p * (PWM_TOP * 2^16 / 1000) >> 16, no
 * division at run time (1000 is exact: full on) */
#define PWM_PER_PERMILLE_Q16 (((uint32_t)PWM_TOP << 16) / 1000u)
_Static_assert((999u * PWM_PER_PERMILLE_Q16 >> 16) < PWM_TOP, "999 permille must stay below full on");
_Static_assert((500u * PWM_PER_PERMILLE_Q16 >> 16) == PWM_TOP / 2u, "half duty is half of PWM_TOP");
static uint16_t pwm_counts(uint16_t permille)
{
    if (permille >= 1000u) {
        return PWM_TOP;
    }
    return (uint16_t)(((uint32_t)permille * PWM_PER_PERMILLE_Q16) >> 16);
}

void board_motor_set(uint8_t motor, int16_t permille, bool brake)
{
    bool in1, in2;
    uint16_t counts;
    if (permille == 0) {
        in1 = in2 = brake;
        counts = brake ? PWM_TOP : 0;
    } else if (permille > 0) {
        in1 = true;
        in2 = false;
        counts = pwm_counts((uint16_t)permille);
        drive_sign[motor] = 1;
    } else {
        in1 = false;
        in2 = true;
        counts = pwm_counts((uint16_t)(-permille));
        drive_sign[motor] = -1;
    }
    /* Fast PWM with OCR = 0 still drives the pin high for one timer count per period: on an
     * L298N that is enable pulses with IN1 = IN2, a weak brake, not a coast. A zero duty
     * disconnects the compare output instead, and the pin falls to its PORT bit (low). */
    if (motor == BOARD_MOTOR_LEFT) {
        if (in1) { LEFT_IN1_PORT |= _BV(LEFT_IN1_BIT); } else { LEFT_IN1_PORT &= (uint8_t)~_BV(LEFT_IN1_BIT); }
        if (in2) { LEFT_IN2_PORT |= _BV(LEFT_IN2_BIT); } else { LEFT_IN2_PORT &= (uint8_t)~_BV(LEFT_IN2_BIT); }
        PWM_LEFT_OCR = counts;
        if (counts != 0) { TCCR1A |= _BV(COM1A1); } else { TCCR1A &= (uint8_t)~_BV(COM1A1); }
    } else {
        if (in1) { RIGHT_IN1_PORT |= _BV(RIGHT_IN1_BIT); } else { RIGHT_IN1_PORT &= (uint8_t)~_BV(RIGHT_IN1_BIT); }
        if (in2) { RIGHT_IN2_PORT |= _BV(RIGHT_IN2_BIT); } else { RIGHT_IN2_PORT &= (uint8_t)~_BV(RIGHT_IN2_BIT); }
        PWM_RIGHT_OCR = counts;
        if (counts != 0) { TCCR1A |= _BV(COM1B1); } else { TCCR1A &= (uint8_t)~_BV(COM1B1); }
    }
}

static void motors_init(void)
{
    LEFT_IN1_DDR |= _BV(LEFT_IN1_BIT);
    LEFT_IN2_DDR |= _BV(LEFT_IN2_BIT);
    RIGHT_IN1_DDR |= _BV(RIGHT_IN1_BIT);
    RIGHT_IN2_DDR |= _BV(RIGHT_IN2_BIT);
    /* fast PWM mode 14 (WGM13..11, TOP = ICR1), non-inverting on OC1A/OC1B, no prescaler;
     * the mode goes first so the compare registers are written in the mode they serve */
    TCCR1A = _BV(COM1A1) | _BV(COM1B1) | _BV(WGM11);
    TCCR1B = _BV(WGM13) | _BV(WGM12) | _BV(CS10);
    ICR1 = PWM_TOP;
    PWM_LEFT_OCR = 0;
    PWM_RIGHT_OCR = 0;
    PWM_DDR |= _BV(PWM_LEFT_BIT) | _BV(PWM_RIGHT_BIT);
    board_motor_set(BOARD_MOTOR_LEFT, 0, false);
    board_motor_set(BOARD_MOTOR_RIGHT, 0, false);
#if CURLNAV_DRIVER == CURLNAV_DRIVER_TB6612
    STBY_DDR |= _BV(STBY_BIT);
    STBY_PORT |= _BV(STBY_BIT); /* leave standby only once the inputs say coast */
#endif
}

/* ---- encoders ---------------------------------------------------------------------------- */

static volatile int32_t enc_count[2];
static volatile bool enc_quadrature;
static uint8_t enc_state[2]; /* (A << 1) | B, quadrature only */
static volatile uint16_t enc_min_subs;  /* CONFIG.min_edge_us in Timer2 counts */
static volatile uint16_t enc_glitches[2];

static inline __attribute__((always_inline)) uint8_t enc_read(uint8_t motor)
{
    uint8_t pins = ENC_PIN;
    if (motor == BOARD_MOTOR_LEFT) {
        return (uint8_t)(((pins >> ENC_LEFT_A_BIT) & 1u) << 1 | ((pins >> ENC_LEFT_B_BIT) & 1u));
    }
    return (uint8_t)(((pins >> ENC_RIGHT_A_BIT) & 1u) << 1 | ((pins >> ENC_RIGHT_B_BIT) & 1u));
}

/* Ticks of one edge interrupt: the step of the quadrature table, or the drive direction for
 * a single channel. Always inline, and one 32-bit add per ISR: a call from an ISR makes it
 * save every call-clobbered register, which more than doubles its cost, and these ISRs can
 * land inside the DRIVE -> PWM path. */
static inline __attribute__((always_inline)) int8_t enc_quad_delta(uint8_t motor)
{
    uint8_t s = enc_read(motor);
    int8_t d = encoder_quad_step(enc_state[motor], s);
    enc_state[motor] = s;
    return d;
}

static inline __attribute__((always_inline)) void enc_quad_update(uint8_t motor)
{
    enc_count[motor] += enc_quad_delta(motor);
}

/* The glitch filter (encoder.h): whether this edge of A is a tick. Inside an ISR the 1 kHz
 * tick cannot run, which encoder_edge_sub accounts for. A rejected edge is counted and leaves
 * the quadrature state alone: the next accepted edge reads the pins as they then are.
 * FW_EDGE_BURST glitches within one millisecond (more than an edge's ringing) mask that wheel's
 * interrupt until the next tick: a storm of edges (PWM noise on a hall line comes at tens of
 * kHz on both wheels) would otherwise keep the CPU in these handlers, starve the tick (its
 * interrupt comes after INT0/INT1) and end in a watchdog reset. So a wheel costs at most about
 * FW_EDGE_BURST handler runs a millisecond, however fast the storm; an edge while masked leaves
 * its flag set and is served, late but counted, at the tick (a second one is lost). */
static inline __attribute__((always_inline)) bool enc_edge_ok(uint8_t motor)
{
    uint8_t sub = encoder_edge_sub(TCNT2, (TIFR2 & _BV(OCF2A)) != 0);
    if (encoder_edge_accept(&enc_last_edge[motor], sub, enc_min_subs)) {
        return true;
    }
    if (++enc_burst[motor] >= FW_EDGE_BURST) {
        uint8_t bit = motor == BOARD_MOTOR_LEFT ? _BV(INT0) : _BV(INT1);
        EIMSK &= (uint8_t)~bit;
        enc_masked |= bit;
    }
    uint16_t n = enc_glitches[motor]; /* saturating, as counter_bump (see enc_quad_delta) */
    if (n != UINT16_MAX) {
        enc_glitches[motor] = (uint16_t)(n + 1u);
    }
    return false;
}

ISR(INT0_vect)
{
    if (!enc_edge_ok(BOARD_MOTOR_LEFT)) {
        return;
    }
    int8_t d = enc_quadrature ? enc_quad_delta(BOARD_MOTOR_LEFT)
                              : encoder_single_step(drive_sign[BOARD_MOTOR_LEFT]);
    enc_count[BOARD_MOTOR_LEFT] += d;
}

ISR(INT1_vect)
{
    if (!enc_edge_ok(BOARD_MOTOR_RIGHT)) {
        return;
    }
    int8_t d = enc_quadrature ? enc_quad_delta(BOARD_MOTOR_RIGHT)
                              : encoder_single_step(drive_sign[BOARD_MOTOR_RIGHT]);
    enc_count[BOARD_MOTOR_RIGHT] += d;
}

/* channel B of either wheel changed (the pin-change interrupt does not say which) */
ISR(PCINT2_vect)
{
    enc_quad_update(BOARD_MOTOR_LEFT);
    enc_quad_update(BOARD_MOTOR_RIGHT);
}

void board_encoder_quadrature(bool quadrature)
{
    uint8_t s = board_irq_save();
    enc_quadrature = quadrature;
    enc_state[BOARD_MOTOR_LEFT] = enc_read(BOARD_MOTOR_LEFT);
    enc_state[BOARD_MOTOR_RIGHT] = enc_read(BOARD_MOTOR_RIGHT);
    if (enc_quadrature) {
        ENC_PCMSK |= _BV(PCINT20) | _BV(PCINT21);
        PCIFR = _BV(PCIF2);
        PCICR |= _BV(ENC_PCIE);
    } else {
        PCICR &= (uint8_t)~_BV(ENC_PCIE);
        ENC_PCMSK &= (uint8_t)~(_BV(PCINT20) | _BV(PCINT21));
    }
    board_irq_restore(s);
}

void board_encoder_filter(uint16_t min_edge_us)
{
    uint8_t s = board_irq_save();
    enc_min_subs = encoder_edge_min_subs(min_edge_us);
    board_irq_restore(s);
}

uint16_t board_encoder_glitches(uint8_t motor)
{
    uint8_t s = board_irq_save();
    uint16_t n = enc_glitches[motor];
    board_irq_restore(s);
    return n;
}

int32_t board_encoder_count(uint8_t motor)
{
    uint8_t s = board_irq_save();
    int32_t c = enc_count[motor];
    board_irq_restore(s);
    return c;
}

static void encoders_init(void)
{
    uint8_t pins = _BV(ENC_LEFT_A_BIT) | _BV(ENC_RIGHT_A_BIT) | _BV(ENC_LEFT_B_BIT) |
                   _BV(ENC_RIGHT_B_BIT);
    ENC_DDR &= (uint8_t)~pins;
    ENC_PORT |= pins; /* pull-ups: hall sensors are open collector */
    /* INT0/INT1 on any logical change: both edges of channel A are ticks */
    EICRA = _BV(ISC00) | _BV(ISC10);
    EIFR = _BV(INTF0) | _BV(INTF1);
    EIMSK = _BV(INT0) | _BV(INT1);
}

/* ---- UART -------------------------------------------------------------------------------- */

#define RX_RING_SIZE 64u /* power of two */
static uint8_t rx_ring[RX_RING_SIZE];
static volatile uint8_t rx_head; /* ISR writes */
static volatile uint8_t rx_tail; /* main loop writes */
static volatile uint16_t rx_overruns;

/* The receive interrupt runs once per byte, every 160 cycles at 1 Mbaud, and the main loop
 * decodes in what is left: in C it took 65 cycles, as avr-gcc saves r0, r1 and every register
 * it uses. Written out it saves four and SREG and keeps the overrun flag in SREG's T bit.
 * The byte goes to rx_ring[head] before the full test: that slot is the ring's free one, which
 * the main loop never reads, so a full ring only drops it. Then head is published (the byte is
 * stored first), or the loss counted (saturating, as counter_bump) when the ring is full or
 * the UART itself lost a byte (DOR0, read before UDR0 as the data sheet asks). */
ISR(USART_RX_vect, ISR_NAKED)
{
    __asm__ __volatile__(
        "push r24\n\t"
        "in   r24, __SREG__\n\t"
        "push r24\n\t"
        "push r25\n\t"
        "push r30\n\t"
        "push r31\n\t"
        "lds  r25, %[ucsra]\n\t"
        "bst  r25, %[dor]\n\t"          /* T: the UART lost a byte */
        "lds  r25, %[udr]\n\t"
        "lds  r24, %[head]\n\t"
        "mov  r30, r24\n\t"
        "ldi  r31, 0\n\t"
        "subi r30, lo8(-(%[ring]))\n\t"
        "sbci r31, hi8(-(%[ring]))\n\t"
        "st   Z, r25\n\t"
        "inc  r24\n\t"
        "andi r24, %[mask]\n\t"
        "lds  r25, %[tail]\n\t"
        "cp   r24, r25\n\t"
        "breq 1f\n\t"                   /* full: the byte is lost */
        "sts  %[head], r24\n\t"
        "brtc 2f\n"
        "1:\n\t"
        "lds  r24, %[ovr]\n\t"
        "lds  r25, %[ovr]+1\n\t"
        "adiw r24, 1\n\t"
        "breq 2f\n\t"                   /* was 0xFFFF: stays */
        "sts  %[ovr]+1, r25\n\t"
        "sts  %[ovr], r24\n"
        "2:\n\t"
        "pop  r31\n\t"
        "pop  r30\n\t"
        "pop  r25\n\t"
        "pop  r24\n\t"
        "out  __SREG__, r24\n\t"
        "pop  r24\n\t"
        "reti"
        :
        : [ucsra] "n"(_SFR_MEM_ADDR(UCSR0A)), [udr] "n"(_SFR_MEM_ADDR(UDR0)), [dor] "n"(DOR0),
          [head] "i"(&rx_head), [tail] "i"(&rx_tail), [ring] "i"(rx_ring),
          [mask] "n"(RX_RING_SIZE - 1u), [ovr] "i"(&rx_overruns)
        : "memory");
}

bool board_uart_getc(uint8_t *byte)
{
    uint8_t tail = rx_tail;
    if (tail == rx_head) {
        return false;
    }
    *byte = rx_ring[tail];
    board_barrier(); /* read before the ISR may overwrite the slot */
    rx_tail = (uint8_t)((tail + 1u) & (RX_RING_SIZE - 1u));
    return true;
}

uint16_t board_uart_rx_overruns(void)
{
    uint8_t s = board_irq_save();
    uint16_t n = rx_overruns;
    board_irq_restore(s);
    return n;
}

ISR(USART_UDRE_vect)
{
    uint8_t b;
    if (txq_next(&b)) {
        UDR0 = b;
    } else {
        UCSR0B &= (uint8_t)~_BV(UDRIE0);
    }
}

void board_uart_kick(void)
{
    uint8_t s = board_irq_save();
    UCSR0B |= _BV(UDRIE0);
    board_irq_restore(s);
}

_Static_assert(FW_UART_BAUD == 115200UL || F_CPU % (8UL * FW_UART_BAUD) == 0,
               "the offered baud rates other than 115200 are exact at F_CPU");

static void uart_init(void)
{
    /* U2X0 first: the baud rate is taken when UBRR0 is written */
    UCSR0A = _BV(U2X0);
    UBRR0 = UART_UBRR;
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00); /* 8N1 */
    UCSR0B = _BV(RXCIE0) | _BV(RXEN0) | _BV(TXEN0);
}

/* ---- EEPROM, watchdog, LED --------------------------------------------------------------- */

bool board_eeprom_ready(void)
{
    return eeprom_is_ready();
}

uint8_t board_eeprom_read(uint16_t addr)
{
    return eeprom_read_byte((const uint8_t *)(uintptr_t)addr);
}

void board_eeprom_write(uint16_t addr, uint8_t value)
{
    eeprom_write_byte((uint8_t *)(uintptr_t)addr, value);
}

void board_watchdog_kick(void)
{
    wdt_reset();
}

void board_led_set(bool on)
{
    if (on) {
        LED_PORT |= _BV(LED_BIT);
    } else {
        LED_PORT &= (uint8_t)~_BV(LED_BIT);
    }
}

/* ---- init ---------------------------------------------------------------------------------- */

void board_init(void)
{
    cli();
    boot_info_init();
    motors_init();
    encoders_init();
    LED_DDR |= _BV(LED_BIT);
    /* Timer2 CTC at 1 kHz: clk / 128, compare at 124 */
    TCCR2A = _BV(WGM21);
    TCCR2B = _BV(CS22) | _BV(CS20);
    OCR2A = TICK_OCR;
    TIMSK2 = _BV(OCIE2A);
    uart_init();
    wdt_enable(WDTO_250MS);
    sei();
}
