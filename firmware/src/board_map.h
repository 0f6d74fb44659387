/* board_map.h: Arduino UNO (ATmega328P, 16 MHz) pins, ports and timers of curlnav.
 * The only place that names a pin; included by board_avr.c alone. */
#ifndef BOARD_MAP_H
#define BOARD_MAP_H

#include <avr/io.h>

#include "fw_config.h"

/* Motor PWM on Timer1, fast PWM mode 14 with ICR1 as top: 16 MHz / 800 = 20 kHz. */
#define PWM_TOP 799u
#define PWM_LEFT_OCR OCR1A  /* D9  = PB1 = OC1A */
#define PWM_RIGHT_OCR OCR1B /* D10 = PB2 = OC1B */
#define PWM_DDR DDRB
#define PWM_LEFT_BIT PB1
#define PWM_RIGHT_BIT PB2

/* H-bridge direction inputs: forward IN1 high IN2 low, reverse IN1 low IN2 high. */
#define LEFT_IN1_PORT PORTD /* D7 = PD7 */
#define LEFT_IN1_DDR DDRD
#define LEFT_IN1_BIT PD7
#define LEFT_IN2_PORT PORTB /* D8 = PB0 */
#define LEFT_IN2_DDR DDRB
#define LEFT_IN2_BIT PB0
#define RIGHT_IN1_PORT PORTB /* D11 = PB3 */
#define RIGHT_IN1_DDR DDRB
#define RIGHT_IN1_BIT PB3
#define RIGHT_IN2_PORT PORTB /* D12 = PB4 */
#define RIGHT_IN2_DDR DDRB
#define RIGHT_IN2_BIT PB4

#if CURLNAV_DRIVER == CURLNAV_DRIVER_TB6612
/* TB6612FNG standby (active low): driven high once the pins are in a safe state. */
#define STBY_PORT PORTD /* D6 = PD6 */
#define STBY_DDR DDRD
#define STBY_BIT PD6
#elif CURLNAV_DRIVER != CURLNAV_DRIVER_L298N
#error "CURLNAV_DRIVER must be CURLNAV_DRIVER_L298N or CURLNAV_DRIVER_TB6612"
#endif

/* Encoders: channel A on INT0/INT1 (both edges), channel B on PCINT20/21 (quadrature). */
#define ENC_PIN PIND
#define ENC_PORT PORTD
#define ENC_DDR DDRD
#define ENC_LEFT_A_BIT PD2  /* D2, INT0 */
#define ENC_RIGHT_A_BIT PD3 /* D3, INT1 */
#define ENC_LEFT_B_BIT PD4  /* D4, PCINT20 */
#define ENC_RIGHT_B_BIT PD5 /* D5, PCINT21 */
#define ENC_PCMSK PCMSK2
#define ENC_PCIE PCIE2

/* Status LED: D13 = PB5. */
#define LED_PORT PORTB
#define LED_DDR DDRB
#define LED_BIT PB5

/* Control tick: Timer2 CTC, 16 MHz / 128 / 125 = 1 kHz. */
#define TICK_OCR (125u - 1u)

/* UART0, 8N1 with U2X, chosen at build time (-DFW_UART_BAUD=...):
 * 115200 (default): 16 MHz / (8 * (16 + 1)) = 117647 baud, +2.1 %: fine against the UNO's own
 *   USB chip (the same clock, the same error), too much against a CH340 or a Jetson UART;
 * 250000, 500000, 1000000: 16 MHz / (8 * (UBRR + 1)) exactly (UBRR 7, 3, 1). */
#ifndef FW_UART_BAUD
#define FW_UART_BAUD 115200UL
#endif
#if FW_UART_BAUD == 115200UL
#define UART_UBRR 16u
#elif FW_UART_BAUD == 250000UL || FW_UART_BAUD == 500000UL || FW_UART_BAUD == 1000000UL
#define UART_UBRR ((uint16_t)(F_CPU / (8UL * FW_UART_BAUD) - 1UL))
#else
#error "FW_UART_BAUD must be 115200, 250000, 500000 or 1000000"
#endif

#endif
