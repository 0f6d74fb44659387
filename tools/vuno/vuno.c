/* vuno.c: the virtual UNO. Runs an ATmega328P firmware ELF in libsimavr at 16 MHz, bridges
 * UART0 to a pty, drives the motor/encoder plant from the Timer1 and port registers, and takes
 * commands on stdin (one reply line each on stdout). The protocol is in tools/vuno/README.md. */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <inttypes.h>
#include <math.h>
#include <poll.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include <gelf.h>
#include <libelf.h>

#include <sim_avr.h>
#include <sim_elf.h>
#include <sim_io.h>
#include <sim_irq.h>
#include <sim_time.h>
#include <sim_cycle_timers.h>
#include <avr_uart.h>
#include <avr_ioport.h>
#include <avr_extint.h>
#include <avr_eeprom.h>
#include <avr_watchdog.h>

#include "plant.h"

#define VUNO_VERSION "1.0"
#define F_CPU_HZ 16000000u

/* ATmega328P data-space addresses (datasheet, register summary). */
#define R_PINB   0x23
#define R_DDRB   0x24
#define R_PORTB  0x25
#define R_PIND   0x29
#define R_DDRD   0x2A
#define R_PORTD  0x2B
#define R_MCUSR  0x54
#define R_TCCR2B 0xB1
#define R_TIMSK2 0x70
#define R_TCCR1A 0x80
#define R_TCCR1B 0x81
#define R_ICR1L  0x86
#define R_ICR1H  0x87
#define R_OCR1AL 0x88
#define R_OCR1AH 0x89
#define R_OCR1BL 0x8A
#define R_OCR1BH 0x8B
#define R_UCSR0A 0xC0
#define R_UCSR0B 0xC1
#define R_UBRR0L 0xC4
#define R_UBRR0H 0xC5
#define BIT_U2X0  1
#define BIT_RXEN0 4

/* Board pin map (contract): encoders on PD2/PD3 (A) and PD4/PD5 (B); bridge pins below. */
#define ENC_A_LEFT_PD  2
#define ENC_A_RIGHT_PD 3
#define ENC_B_LEFT_PD  4
#define ENC_B_RIGHT_PD 5

#define MCUSR_PORF  0x01
#define MCUSR_EXTRF 0x02
#define MCUSR_BORF  0x04
#define MCUSR_WDRF  0x08

/* The plant integrates every 25 us: fine enough that an encoder never needs two quadrature
 * steps per tick below 40 k steps/s, coarse enough to cost nothing next to the CPU. */
#define PLANT_TICK_CYCLES 400
#define LATENCY_WINDOW_CYCLES (10u * F_CPU_HZ / 1000u)
#define LATENCY_MAX_SAMPLES 65536
#define QUEUE_SIZE (1u << 20)
/* host->firmware delimiters whose arrival times are kept: minutes of 10 Hz DRIVEs */
#define RXD_RING 8192

/* Faults on one direction of the line, and their bookkeeping by frame: a frame is damaged when
 * any of its bytes (its delimiter included) was corrupted or dropped. */
struct line_faults {
	double corrupt_rate, drop_rate;
	int corrupt_any;           /* 0: data bytes only, never into 0x00, so boundaries hold */
	uint64_t corrupted, dropped, frames, frames_damaged;
	int frame_damaged;
};

struct byteq {
	uint8_t *buf;
	size_t head, tail;    /* head: next to read; tail: next to write */
};

static size_t q_len(const struct byteq *q) { return q->tail - q->head; }
static int q_push(struct byteq *q, uint8_t b)
{
	if (q_len(q) >= QUEUE_SIZE)
		return -1;
	q->buf[q->tail++ % QUEUE_SIZE] = b;
	return 0;
}
static uint8_t q_pop(struct byteq *q) { return q->buf[q->head++ % QUEUE_SIZE]; }

static struct {
	avr_t *avr;
	avr_run_t base_run;
	FILE *ctl;                 /* the reply channel (the original stdout) */
	int pty_master, pty_slave;
	char pty_name[128];
	struct plant plant;
	uint8_t *eeprom;
	uint32_t eeprom_size;

	/* UART bridge */
	struct byteq rxq, txq;     /* host->firmware bytes waiting for the wire; firmware->host bytes */
	int xoff;
	uint64_t host_bytes_in, rx_fed, rx_lost_disabled, rx_xoff_stalls, rx_queue_overflow;
	uint64_t tx_bytes, tx_frames, tx_queue_overflow;
	uint64_t tx_delivered;     /* bytes put on the pty after the faults: what the host will read */

	/* faults: rx = host->firmware, tx = firmware->host */
	struct line_faults rxf, txf;
	avr_cycle_count_t silence_until;
	uint64_t rng;
	uint64_t rx_silenced;

	/* edge storm on a hall channel A: the pin shows the plant's level XOR phase, toggled every
	 * period cycles (hz edges per second) until end */
	struct {
		int active, phase;
		double hz;
		avr_cycle_count_t start, end;
		uint64_t edges, scheduled;
	} storm[2];

	/* the firmware's millisecond counter set at every boot (--time-ms), before main runs */
	int time_ms_set;
	uint32_t time_ms, time_ms_addr, main_pc;

	/* MCU events */
	uint64_t wdt_resets, ext_resets, simavr_errors;

	/* latency: frame end on the wire -> both OCR1A and OCR1B changed */
	int lat_open;
	avr_cycle_count_t lat_frame_end, lat_change[2];
	int lat_changed[2];
	uint16_t lat_snap[2];
	uint32_t *lat_samples;     /* frame end -> the second of OCR1A/OCR1B changed */
	uint32_t *lat_first;       /* frame end -> the first one changed */
	uint64_t lat_count, lat_unchanged;
	uint16_t ocr_last[2];

	/* each 0x00 the UART received from the host: the host's CLOCK_MONOTONIC and the cycle */
	double *rxd_wall;
	avr_cycle_count_t *rxd_cycle;
	uint64_t rxd_count;
	/* the line in wall time, for real-time mode: when each read from the pty came in, by the
	 * count of host bytes queued once it was in, and when the line is next free */
	struct { uint64_t end; double wall; } rx_reads[256];
	unsigned rx_reads_head, rx_reads_tail;
	uint64_t rx_queued, rx_popped;
	double rx_line_free;

	/* ISR and main-loop accounting */
	avr_cycle_count_t isr_start[64];
	uint64_t isr_count[64], isr_total[64], isr_max[64];
	int isr_depth;
	avr_cycle_count_t isr_union_start;
	uint64_t isr_union_total, sleep_total;
	int (*wdt_ioctl)(struct avr_io_t *io, uint32_t ctl, void *param);
	avr_cycle_count_t load_window_start, last_wdr;
	uint64_t last_wdr_isr, last_wdr_sleep, wdr_count, pass_min, pass_sum, load_isr0, load_sleep0;

	/* run control */
	int realtime;
	double realtime_speed;
	double rt_wall0;
	avr_cycle_count_t rt_cycle0;
	double wall_in_run;
	uint64_t cycles_in_run;
} V;

static double wall_now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static uint64_t rng_next(void)
{
	/* xorshift64*: deterministic for a given --seed, so fault runs repeat exactly */
	V.rng ^= V.rng >> 12;
	V.rng ^= V.rng << 25;
	V.rng ^= V.rng >> 27;
	return V.rng * 2685821657736338717ull;
}
static double rng_unit(void) { return (rng_next() >> 11) * (1.0 / 9007199254740992.0); }

static void logmsg(const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	fprintf(stderr, "vuno: ");
	vfprintf(stderr, fmt, ap);
	fputc('\n', stderr);
	va_end(ap);
}

static void simavr_logger(avr_t *avr, const int level, const char *fmt, va_list ap)
{
	(void)avr;
	if (level > LOG_WARNING)
		return;
	if (level <= LOG_ERROR)
		V.simavr_errors++;
	fprintf(stderr, "simavr: ");
	vfprintf(stderr, fmt, ap);
}

static void reply(const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	vfprintf(V.ctl, fmt, ap);
	va_end(ap);
	fputc('\n', V.ctl);
	fflush(V.ctl);
}

static uint16_t reg16(uint16_t lo) { return V.avr->data[lo] | (V.avr->data[lo + 1] << 8); }
static int bit_level(uint16_t ddr, uint16_t port, int bit)
{
	/* an input pin is taken as low: the bridge inputs have pull-downs */
	return (V.avr->data[ddr] >> bit) & (V.avr->data[port] >> bit) & 1;
}

/* ---- Timer1 and bridge pins -> plant inputs ---- */

static double timer1_duty(int ch)
{
	uint8_t a = V.avr->data[R_TCCR1A], b = V.avr->data[R_TCCR1B];
	int wgm = ((b >> 3) & 3) << 2 | (a & 3);
	int cs = b & 7;
	int com = ch == 0 ? (a >> 6) & 3 : (a >> 4) & 3;
	int pin = ch == 0 ? 1 : 2;
	if (!((V.avr->data[R_DDRB] >> pin) & 1))
		return 0.0;
	int fast = (wgm == 5 || wgm == 6 || wgm == 7 || wgm == 14 || wgm == 15);
	int phase = (wgm == 1 || wgm == 2 || wgm == 3 || wgm == 8 || wgm == 9 || wgm == 10 || wgm == 11);
	if (com < 2 || !(fast || phase))
		return bit_level(R_DDRB, R_PORTB, pin) ? 1.0 : 0.0;  /* plain port pin */
	if (cs == 0)
		return 0.0;
	unsigned top;
	switch (wgm) {
	case 1: case 5: top = 0xFF; break;
	case 2: case 6: top = 0x1FF; break;
	case 3: case 7: top = 0x3FF; break;
	case 8: case 10: case 14: top = reg16(R_ICR1L); break;
	default: top = reg16(R_OCR1AL); break;
	}
	unsigned ocr = reg16(ch == 0 ? R_OCR1AL : R_OCR1BL);
	double d;
	if (top == 0)
		d = 0.0;
	else if (fast)
		d = ocr >= top ? 1.0 : (ocr + 1.0) / (top + 1.0);  /* fast PWM: BOTTOM..OCR high */
	else
		d = ocr >= top ? 1.0 : (double)ocr / top;
	return com == 3 ? 1.0 - d : d;
}

static void read_inputs(struct plant_input in[2])
{
	in[0].duty = timer1_duty(0);
	in[1].duty = timer1_duty(1);
	in[0].in1 = bit_level(R_DDRD, R_PORTD, 7);
	in[0].in2 = bit_level(R_DDRB, R_PORTB, 0);
	in[1].in1 = bit_level(R_DDRB, R_PORTB, 3);
	in[1].in2 = bit_level(R_DDRB, R_PORTB, 4);
	in[0].standby_ok = in[1].standby_ok = bit_level(R_DDRD, R_PORTD, 6);
}

/* ---- encoder pins ---- */

static uint8_t enc_mask(void)
{
	uint8_t m = (1 << ENC_A_LEFT_PD) | (1 << ENC_A_RIGHT_PD);
	if (V.plant.quadrature)
		m |= (1 << ENC_B_LEFT_PD) | (1 << ENC_B_RIGHT_PD);
	return m;
}

static uint8_t enc_levels(void)
{
	uint8_t v = 0;
	for (int i = 0; i < 2; i++) {
		int a, b;
		plant_encoder_levels(&V.plant, i, &a, &b);
		if (a ^ V.storm[i].phase)
			v |= 1 << (i ? ENC_A_RIGHT_PD : ENC_A_LEFT_PD);
		if (b && V.plant.quadrature)
			v |= 1 << (i ? ENC_B_RIGHT_PD : ENC_B_LEFT_PD);
	}
	return v;
}

/* simavr re-drives every externally pulled input on each PORTD write: keep its idea of the
 * external level equal to the encoder output so PORT writes never make an edge. */
static void enc_publish_external(void)
{
	avr_ioport_external_t ext = {.name = 'D', .mask = enc_mask(), .value = enc_levels()};
	avr_ioctl(V.avr, AVR_IOCTL_IOPORT_SET_EXTERNAL('D'), &ext);
}

static void enc_set_pin(int pd_bit, int level)
{
	avr_raise_irq(avr_io_getirq(V.avr, AVR_IOCTL_IOPORT_GETIRQ('D'), pd_bit), level);
}

/* After a reset the PIN register is zeroed behind the (filtered) pin IRQs: restore it. */
static void enc_restore_pins(void)
{
	uint8_t m = enc_mask(), v = enc_levels();
	V.avr->data[R_PIND] = (V.avr->data[R_PIND] & ~m) | v;
	enc_publish_external();
}

/* ---- latency window ---- */

static void lat_close(void)
{
	if (!V.lat_open)
		return;
	V.lat_open = 0;
	if (!V.lat_changed[0] && !V.lat_changed[1]) {
		V.lat_unchanged++;
		return;
	}
	avr_cycle_count_t last = 0, first = UINT64_MAX;
	for (int i = 0; i < 2; i++) {
		if (!V.lat_changed[i])
			continue;
		if (V.lat_change[i] > last)
			last = V.lat_change[i];
		if (V.lat_change[i] < first)
			first = V.lat_change[i];
	}
	V.lat_samples[V.lat_count % LATENCY_MAX_SAMPLES] = (uint32_t)(last - V.lat_frame_end);
	V.lat_first[V.lat_count % LATENCY_MAX_SAMPLES] = (uint32_t)(first - V.lat_frame_end);
	V.lat_count++;
}

static void lat_frame_end(avr_cycle_count_t end)
{
	lat_close();
	V.lat_open = 1;
	V.lat_frame_end = end;
	V.lat_changed[0] = V.lat_changed[1] = 0;
	V.lat_snap[0] = reg16(R_OCR1AL);
	V.lat_snap[1] = reg16(R_OCR1BL);
}

static void ocr_written(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	(void)value;
	int ch = (int)(intptr_t)param;
	uint16_t v = reg16(ch == 0 ? R_OCR1AL : R_OCR1BL);
	V.ocr_last[ch] = v;
	if (V.lat_open && !V.lat_changed[ch] && v != V.lat_snap[ch] && V.avr->cycle >= V.lat_frame_end) {
		V.lat_changed[ch] = 1;
		V.lat_change[ch] = V.avr->cycle;
		if (V.lat_changed[0] && V.lat_changed[1])
			lat_close();
	}
}

/* ---- cycle timers ---- */

static avr_cycle_count_t plant_tick(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)param;
	struct plant_input in[2];
	read_inputs(in);
	plant_step(&V.plant, in, (double)PLANT_TICK_CYCLES / F_CPU_HZ);
	int any = 0;
	int a[2], b[2], ch[2];
	for (int i = 0; i < 2; i++) {
		ch[i] = plant_encoder_advance(&V.plant, i, &a[i], &b[i]);
		any |= ch[i];
	}
	if (any) {
		enc_publish_external();
		for (int i = 0; i < 2; i++) {
			if (ch[i] & 1)
				enc_set_pin(i ? ENC_A_RIGHT_PD : ENC_A_LEFT_PD, a[i] ^ V.storm[i].phase);
			if (ch[i] & 2)
				enc_set_pin(i ? ENC_B_RIGHT_PD : ENC_B_LEFT_PD, b[i]);
		}
	}
	if (V.lat_open && avr->cycle > V.lat_frame_end + LATENCY_WINDOW_CYCLES)
		lat_close();
	return when + PLANT_TICK_CYCLES;
}

/* One edge of an edge storm on a wheel's channel A: noise on the hall line, on top of the
 * plant's own edges. The edges come at the exact times start + k / hz; the storm ends with the
 * pin back at the plant's level (one last edge if it is left toggled). */
static avr_cycle_count_t storm_tick(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)avr;
	int i = (int)(intptr_t)param;
	if (!V.storm[i].active)
		return 0;
	int ending = when >= V.storm[i].end;
	if (ending && !V.storm[i].phase) {
		V.storm[i].active = 0;
		return 0;
	}
	V.storm[i].phase ^= 1;
	V.storm[i].edges++;
	int a, b;
	plant_encoder_levels(&V.plant, i, &a, &b);
	enc_publish_external();
	enc_set_pin(i ? ENC_A_RIGHT_PD : ENC_A_LEFT_PD, a ^ V.storm[i].phase);
	if (ending) {
		V.storm[i].active = 0;
		return 0;
	}
	V.storm[i].scheduled++;
	avr_cycle_count_t next = V.storm[i].start +
			(avr_cycle_count_t)llround(V.storm[i].scheduled * (double)F_CPU_HZ / V.storm[i].hz);
	return next > when ? next : when + 1;
}

static void storm_start(int i, double hz, double ms)
{
	V.storm[i].active = 1;
	V.storm[i].hz = hz;
	V.storm[i].start = V.avr->cycle;
	V.storm[i].end = V.avr->cycle + (avr_cycle_count_t)llround(ms * (F_CPU_HZ / 1000.0));
	V.storm[i].scheduled = 1;
	avr_cycle_timer_cancel(V.avr, storm_tick, (void *)(intptr_t)i);
	avr_cycle_timer_register(V.avr, (avr_cycle_count_t)llround(F_CPU_HZ / hz), storm_tick, (void *)(intptr_t)i);
}

static void storm_stop(void)
{
	for (int i = 0; i < 2; i++) {
		if (V.storm[i].active) {
			V.storm[i].end = V.avr->cycle;  /* the next edge puts the pin back and ends it */
			if (!V.storm[i].phase) {
				V.storm[i].active = 0;
				avr_cycle_timer_cancel(V.avr, storm_tick, (void *)(intptr_t)i);
			}
		}
	}
}

/* simavr's own rule: 11 bit times per byte (it counts a parity bit even when off). */
static avr_cycle_count_t uart_cycles_per_byte(void)
{
	uint32_t ubrr = V.avr->data[R_UBRR0L] | ((V.avr->data[R_UBRR0H] & 0x0F) << 8);
	uint32_t per_bit = (ubrr + 1) * 8 * (((V.avr->data[R_UCSR0A] >> BIT_U2X0) & 1) ? 1 : 2);
	return (avr_cycle_count_t)per_bit * 11;
}

/* Pass one byte through the faults; returns 0 if it is lost, else puts what arrives in *out. */
static int line_fault(struct line_faults *f, uint8_t orig, uint8_t *out)
{
	int kept = 1;
	*out = orig;
	if (f->drop_rate > 0.0 && rng_unit() < f->drop_rate) {
		f->dropped++;
		f->frame_damaged = 1;
		kept = 0;
	} else if (f->corrupt_rate > 0.0 && (f->corrupt_any || orig != 0) && rng_unit() < f->corrupt_rate) {
		uint8_t mask;
		do
			mask = (uint8_t)(rng_next() >> 56);
		while (mask == 0 || (!f->corrupt_any && mask == orig));
		*out = orig ^ mask;
		f->corrupted++;
		f->frame_damaged = 1;
	}
	if (orig == 0) {
		f->frames++;
		if (f->frame_damaged)
			f->frames_damaged++;
		f->frame_damaged = 0;
	}
	return kept;
}

/* One byte leaves the queue for the line: in real time, the wall time its stop bit ends on a
 * line of this baud rate that took it when the host's write came in (a real UART's pace, which
 * an emulator catching up on the clock would otherwise beat). */
static double line_byte_end(avr_cycle_count_t period)
{
	uint64_t idx = V.rx_popped++;
	while (V.rx_reads_head != V.rx_reads_tail && V.rx_reads[V.rx_reads_head % 256].end <= idx)
		V.rx_reads_head++;
	if (!V.realtime)
		return 0.0;
	double came = V.rx_reads_head != V.rx_reads_tail ? V.rx_reads[V.rx_reads_head % 256].wall : 0.0;
	if (came > V.rx_line_free)
		V.rx_line_free = came;
	V.rx_line_free += period / (F_CPU_HZ * V.realtime_speed);
	return V.rx_line_free;
}

/* A frame's end on the host's clock. In real time the latest of: the paced wall time of the
 * delimiter's stop bit's end (inside a 1 ms slice the emulator runs ahead of the clock), that
 * end on a real line (`line_byte_end`), and the moment the harness handed it to the UART (an
 * emulator behind the clock). In lockstep only the last, which says no more than when the
 * step ran. With the cycle of that end. */
static void rxd_record(avr_cycle_count_t end, double line_end)
{
	double t = wall_now();
	if (V.realtime) {
		double paced = V.rt_wall0 + (end - V.rt_cycle0) / (F_CPU_HZ * V.realtime_speed);
		if (paced > t)
			t = paced;
		if (line_end > t)
			t = line_end;
	}
	V.rxd_wall[V.rxd_count % RXD_RING] = t;
	V.rxd_cycle[V.rxd_count % RXD_RING] = end;
	V.rxd_count++;
}

static avr_cycle_count_t feed_tick(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)param;
	avr_cycle_count_t period = uart_cycles_per_byte();
	if (!q_len(&V.rxq))
		return when + period;
	if (V.xoff) {
		V.rx_xoff_stalls++;
		return when + period;
	}
	uint8_t orig = q_pop(&V.rxq), b = orig;
	double line_end = line_byte_end(period);
	int fed;
	if (avr->cycle < V.silence_until) {
		V.rx_silenced++;
		fed = 0;
	} else {
		fed = line_fault(&V.rxf, orig, &b);
	}
	if (fed) {
		if (!((avr->data[R_UCSR0B] >> BIT_RXEN0) & 1)) {
			V.rx_lost_disabled++;
		} else {
			avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT), b);
			V.rx_fed++;
			if (b == 0) {
				lat_frame_end(when + period);   /* the stop bit of the delimiter ends here */
				rxd_record(when + period, line_end);
			}
		}
	}
	return when + period;
}

static void arm_timers(void)
{
	avr_cycle_timer_register(V.avr, PLANT_TICK_CYCLES, plant_tick, NULL);
	avr_cycle_timer_register(V.avr, uart_cycles_per_byte(), feed_tick, NULL);
}

/* ---- UART IRQs ---- */

static void uart_out(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	(void)param;
	uint8_t b;
	V.tx_bytes++;
	if ((uint8_t)value == 0)
		V.tx_frames++;
	if (!line_fault(&V.txf, (uint8_t)value, &b))
		return;
	if (q_push(&V.txq, b) < 0)
		V.tx_queue_overflow++;
	else
		V.tx_delivered++;
}

static void uart_xon(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	(void)value;
	(void)param;
	V.xoff = 0;
}

static void uart_xoff(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	(void)param;
	V.xoff = value ? 1 : 0;
}

/* ---- ISR, sleep and main-loop accounting ---- */

static void isr_running(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	int v = (int)(intptr_t)param & 63;
	avr_cycle_count_t now = V.avr->cycle;
	if (value) {
		V.isr_start[v] = now;
		if (V.isr_depth++ == 0)
			V.isr_union_start = now;
	} else {
		uint64_t d = now - V.isr_start[v];
		V.isr_count[v]++;
		V.isr_total[v] += d;
		if (d > V.isr_max[v])
			V.isr_max[v] = d;
		if (V.isr_depth > 0 && --V.isr_depth == 0)
			V.isr_union_total += now - V.isr_union_start;
	}
}

static void quiet_sleep(avr_t *avr, avr_cycle_count_t how_long)
{
	/* simavr would usleep() here; lockstep wants no wall time, real-time mode paces itself */
	(void)avr;
	V.sleep_total += how_long + 1;
}

static void load_reset(void)
{
	V.load_window_start = V.avr->cycle;
	V.last_wdr = V.avr->cycle;
	V.last_wdr_isr = V.load_isr0 = V.isr_union_total;
	V.last_wdr_sleep = V.load_sleep0 = V.sleep_total;
	V.wdr_count = 0;
	V.pass_min = UINT64_MAX;
	V.pass_sum = 0;
}

/* Each wdr marks one main-loop pass: the firmware kicks the watchdog once per loop. */
static int watchdog_ioctl_hook(struct avr_io_t *io, uint32_t ctl, void *param)
{
	if (ctl == AVR_IOCTL_WATCHDOG_RESET) {
		avr_cycle_count_t now = V.avr->cycle;
		uint64_t span = now - V.last_wdr;
		uint64_t other = (V.isr_union_total - V.last_wdr_isr) + (V.sleep_total - V.last_wdr_sleep);
		uint64_t pass = span > other ? span - other : 0;
		if (V.wdr_count > 0) {
			if (pass < V.pass_min)
				V.pass_min = pass;
			V.pass_sum += pass;
		}
		V.wdr_count++;
		V.last_wdr = now;
		V.last_wdr_isr = V.isr_union_total;
		V.last_wdr_sleep = V.sleep_total;
	}
	return V.wdt_ioctl(io, ctl, param);
}

static void hook_watchdog(void)
{
	for (avr_io_t *io = V.avr->io_port; io; io = io->next) {
		if (io->kind && !strcmp(io->kind, "watchdog") && io->ioctl != watchdog_ioctl_hook) {
			V.wdt_ioctl = io->ioctl;
			io->ioctl = watchdog_ioctl_hook;
		}
	}
}

static void hook_interrupts(void)
{
	avr_int_table_t *t = &V.avr->interrupts;
	for (int i = 0; i < t->vector_count; i++) {
		avr_int_vector_t *vec = t->vector[i];
		avr_irq_register_notify(&vec->irq[AVR_INT_IRQ_RUNNING], isr_running,
				(void *)(intptr_t)vec->vector);
	}
}

/* ---- resets ---- */

static int mcu_dead(void) { return V.avr->state == cpu_Done || V.avr->state == cpu_Crashed; }

/* --time-ms: run the C start-up (which clears .bss, the counter with it) up to main, then
 * set the counter, so the firmware's first look at its clock already sees the value. */
static void boot_set_time_ms(void)
{
	avr_cycle_count_t limit = V.avr->cycle + F_CPU_HZ / 10;
	while (V.avr->pc != V.main_pc && V.avr->cycle < limit && !mcu_dead())
		V.avr->run(V.avr);
	if (V.avr->pc != V.main_pc) {
		logmsg("--time-ms: the firmware did not reach main within 100 ms; its clock is not set");
		return;
	}
	for (int k = 0; k < 4; k++)
		V.avr->data[V.time_ms_addr + k] = (uint8_t)(V.time_ms >> (8 * k));
}

static void after_reset(uint8_t cause)
{
	V.avr->data[R_MCUSR] |= cause;
	V.xoff = 0;
	V.isr_depth = 0;
	V.lat_open = 0;
	V.ocr_last[0] = V.ocr_last[1] = 0;
	avr_extint_set_strict_lvl_trig(V.avr, 0, 0);
	avr_extint_set_strict_lvl_trig(V.avr, 1, 0);
	enc_restore_pins();
	arm_timers();
	for (int i = 0; i < 2; i++) {
		/* a reset clears simavr's cycle timers: a storm goes on through it */
		if (V.storm[i].active) {
			avr_cycle_timer_cancel(V.avr, storm_tick, (void *)(intptr_t)i);
			avr_cycle_count_t next = V.storm[i].start +
					(avr_cycle_count_t)llround(V.storm[i].scheduled * (double)F_CPU_HZ / V.storm[i].hz);
			avr_cycle_timer_register(V.avr, next > V.avr->cycle ? next - V.avr->cycle : 1, storm_tick,
					(void *)(intptr_t)i);
		}
	}
	if (V.time_ms_set)
		boot_set_time_ms();
	load_reset();
}

static void mcu_reset(uint8_t cause)
{
	avr_reset(V.avr);
	V.ext_resets++;
	after_reset(cause);
}

static const char *state_name(int s)
{
	switch (s) {
	case cpu_Limbo: return "limbo";
	case cpu_Stopped: return "stopped";
	case cpu_Running: return "running";
	case cpu_Sleeping: return "sleeping";
	case cpu_Step: return "step";
	case cpu_StepDone: return "stepdone";
	case cpu_Done: return "done";
	case cpu_Crashed: return "crashed";
	default: return "unknown";
	}
}


/* Run n cycles of the MCU. Returns 0, or -1 if the firmware stopped or crashed. */
static int run_cycles(avr_cycle_count_t n)
{
	avr_cycle_count_t target = V.avr->cycle + n;
	double t0 = wall_now();
	avr_cycle_count_t c0 = V.avr->cycle;
	int rc = 0;
	while (V.avr->cycle < target) {
		if (mcu_dead()) {
			rc = -1;
			break;
		}
		if (V.avr->run != V.base_run) {
			/* the watchdog fired: simavr resets on this call and sets WDRF */
			V.avr->run(V.avr);
			V.wdt_resets++;
			logmsg("watchdog reset at cycle %" PRIu64, (uint64_t)V.avr->cycle);
			after_reset(0);
			continue;
		}
		V.avr->run(V.avr);
	}
	V.wall_in_run += wall_now() - t0;
	V.cycles_in_run += V.avr->cycle - c0;
	return rc;
}

/* ---- pty ---- */

static int pty_open(void)
{
	V.pty_master = posix_openpt(O_RDWR | O_NOCTTY);
	if (V.pty_master < 0 || grantpt(V.pty_master) < 0 || unlockpt(V.pty_master) < 0)
		return -1;
	const char *name = ptsname(V.pty_master);
	if (!name)
		return -1;
	snprintf(V.pty_name, sizeof V.pty_name, "%s", name);
	/* keep the slave open ourselves: a client closing it must not hang the line up */
	V.pty_slave = open(V.pty_name, O_RDWR | O_NOCTTY);
	if (V.pty_slave < 0)
		return -1;
	struct termios tio;
	if (tcgetattr(V.pty_slave, &tio) < 0)
		return -1;
	cfmakeraw(&tio);
	cfsetispeed(&tio, B115200);
	cfsetospeed(&tio, B115200);
	if (tcsetattr(V.pty_slave, TCSANOW, &tio) < 0)
		return -1;
	fcntl(V.pty_master, F_SETFL, fcntl(V.pty_master, F_GETFL) | O_NONBLOCK);
	return 0;
}

static void pty_read_host(void)
{
	uint8_t buf[4096];
	for (;;) {
		ssize_t n = read(V.pty_master, buf, sizeof buf);
		if (n <= 0)
			return;
		for (ssize_t i = 0; i < n; i++) {
			if (q_push(&V.rxq, buf[i]) < 0)
				V.rx_queue_overflow++;
			else
				V.rx_queued++;
		}
		V.host_bytes_in += (uint64_t)n;
		/* a full ring adds to its newest read: those bytes then count as come earlier, which
		 * only ever loosens the line's pace */
		if (V.rx_reads_tail - V.rx_reads_head == 256) {
			V.rx_reads[(V.rx_reads_tail - 1) % 256].end = V.rx_queued;
		} else {
			V.rx_reads[V.rx_reads_tail % 256].end = V.rx_queued;
			V.rx_reads[V.rx_reads_tail % 256].wall = wall_now();
			V.rx_reads_tail++;
		}
	}
}

static void pty_flush_tx(void)
{
	while (q_len(&V.txq)) {
		size_t start = V.txq.head % QUEUE_SIZE;
		size_t n = q_len(&V.txq);
		if (n > QUEUE_SIZE - start)
			n = QUEUE_SIZE - start;
		ssize_t w = write(V.pty_master, V.txq.buf + start, n);
		if (w <= 0)
			return;
		V.txq.head += (size_t)w;
	}
}

/* Wait until the host has written `total` bytes in all (they may still be in the pty). */
static int pty_sync(uint64_t total)
{
	double deadline = wall_now() + 5.0;
	pty_read_host();
	while (V.host_bytes_in < total) {
		struct pollfd p = {.fd = V.pty_master, .events = POLLIN};
		if (wall_now() > deadline)
			return -1;
		poll(&p, 1, 10);
		pty_read_host();
	}
	return 0;
}

/* ---- parameters ---- */

struct param {
	const char *name;
	double *value;
};

static struct param params[] = {
	{"supply_v", &V.plant.supply_v},
	{"wheel_radius", &V.plant.wheel_radius_m},
	{"gamma_coast", &V.plant.gamma_coast},
	{"gamma_brake", &V.plant.gamma_brake},
	{"left.gain_fwd", &V.plant.m[0].fwd.gain_rps_per_v},
	{"left.gain_rev", &V.plant.m[0].rev.gain_rps_per_v},
	{"left.deadband_fwd", &V.plant.m[0].fwd.deadband_v},
	{"left.deadband_rev", &V.plant.m[0].rev.deadband_v},
	{"left.gamma", &V.plant.m[0].gamma},
	{"left.load", &V.plant.m[0].load_rps2},
	{"left.invert", &V.plant.m[0].invert},
	{"right.gain_fwd", &V.plant.m[1].fwd.gain_rps_per_v},
	{"right.gain_rev", &V.plant.m[1].rev.gain_rps_per_v},
	{"right.deadband_fwd", &V.plant.m[1].fwd.deadband_v},
	{"right.deadband_rev", &V.plant.m[1].rev.deadband_v},
	{"right.gamma", &V.plant.m[1].gamma},
	{"right.load", &V.plant.m[1].load_rps2},
	{"right.invert", &V.plant.m[1].invert},
};
#define NPARAMS (sizeof params / sizeof params[0])

static void set_ppr(uint32_t ppr)
{
	/* re-base the encoders on the new resolution without emitting a burst of edges */
	V.plant.ppr = ppr;
	for (int i = 0; i < 2; i++) {
		struct plant_motor *m = &V.plant.m[i];
		m->quarter_true = (int64_t)floor(m->pos * ppr * 4.0);
		m->quarter_out = m->quarter_true;
	}
	enc_restore_pins();
}

static int cmd_set(const char *name, const char *value)
{
	char *end;
	double d = strtod(value, &end);
	int numeric = end != value && *end == 0;
	if (!strcmp(name, "bridge")) {
		if (!strcmp(value, "l298n"))
			V.plant.bridge = PLANT_L298N;
		else if (!strcmp(value, "tb6612"))
			V.plant.bridge = PLANT_TB6612;
		else
			return reply("error set bridge: '%s' is not l298n or tb6612", value), -1;
		return reply("ok bridge=%s", value), 0;
	}
	if (!numeric)
		return reply("error set %s: '%s' is not a number", name, value), -1;
	if (!strcmp(name, "ppr")) {
		if (d < 1 || d > 100000 || d != floor(d))
			return reply("error set ppr: %s is not a whole number in 1..100000", value), -1;
		set_ppr((uint32_t)d);
		return reply("ok ppr=%u", V.plant.ppr), 0;
	}
	if (!strcmp(name, "quadrature")) {
		if (d != 0 && d != 1)
			return reply("error set quadrature: %s is not 0 or 1", value), -1;
		V.plant.quadrature = (int)d;
		enc_restore_pins();
		return reply("ok quadrature=%d", V.plant.quadrature), 0;
	}
	if (!strcmp(name, "seed")) {
		V.rng = (uint64_t)d ? (uint64_t)d : 0x9E3779B97F4A7C15ull;
		return reply("ok seed=%.0f", d), 0;
	}
	for (size_t i = 0; i < NPARAMS; i++) {
		if (!strcmp(params[i].name, name)) {
			int is_gamma = strstr(name, "gamma") != NULL;
			if (d < 0 || !isfinite(d) || (is_gamma && d <= 0))
				return reply("error set %s: %s is out of range (must be %s)", name, value,
						is_gamma ? "> 0" : ">= 0"), -1;
			*params[i].value = d;
			return reply("ok %s=%g", name, d), 0;
		}
	}
	return reply("error set: unknown parameter '%s' (see 'get params')", name), -1;
}

static void cmd_get_params(void)
{
	char buf[2048];
	int n = snprintf(buf, sizeof buf, "ok bridge=%s ppr=%u quadrature=%d",
			V.plant.bridge == PLANT_TB6612 ? "tb6612" : "l298n", V.plant.ppr, V.plant.quadrature);
	for (size_t i = 0; i < NPARAMS && n < (int)sizeof buf; i++)
		n += snprintf(buf + n, sizeof buf - n, " %s=%g", params[i].name, *params[i].value);
	reply("%s", buf);
}

/* ---- reports ---- */

static void cmd_get_wheels(void)
{
	char buf[1024];
	int n = snprintf(buf, sizeof buf, "ok t_ms=%.3f", V.avr->cycle * 1000.0 / F_CPU_HZ);
	for (int i = 0; i < 2; i++) {
		const struct plant_motor *m = &V.plant.m[i];
		const char *s = i ? "right" : "left";
		n += snprintf(buf + n, sizeof buf - n,
				" %s_rps=%.6f %s_mps=%.6f %s_rev=%.6f %s_edges_a=%" PRIu64 " %s_edges_b=%" PRIu64
				" %s_count_x4=%" PRId64 " %s_drive=%s %s_volts=%.4f",
				s, m->omega, s, m->omega * 2.0 * M_PI * V.plant.wheel_radius_m, s, m->pos,
				s, m->edges_a, s, m->edges_b, s, m->count_x4, s, plant_drive_name(m->drive),
				s, m->volts);
	}
	reply("%s", buf);
}

static void cmd_get_pwm(void)
{
	struct plant_input in[2];
	read_inputs(in);
	const char *dir[2];
	for (int i = 0; i < 2; i++) {
		if (in[i].in1 && !in[i].in2)
			dir[i] = "fwd";
		else if (!in[i].in1 && in[i].in2)
			dir[i] = "rev";
		else if (in[i].in1)
			dir[i] = "brake";
		else
			dir[i] = "coast";
	}
	reply("ok tccr1a=0x%02x tccr1b=0x%02x icr1=%u ocr1a=%u ocr1b=%u"
			" left_duty_permille=%.1f right_duty_permille=%.1f"
			" left_in1=%d left_in2=%d right_in1=%d right_in2=%d stby=%d left_dir=%s right_dir=%s"
			" portb=0x%02x ddrb=0x%02x portd=0x%02x ddrd=0x%02x",
			V.avr->data[R_TCCR1A], V.avr->data[R_TCCR1B], reg16(R_ICR1L), reg16(R_OCR1AL),
			reg16(R_OCR1BL), in[0].duty * 1000.0, in[1].duty * 1000.0, in[0].in1, in[0].in2,
			in[1].in1, in[1].in2, in[0].standby_ok, dir[0], dir[1], V.avr->data[R_PORTB],
			V.avr->data[R_DDRB], V.avr->data[R_PORTD], V.avr->data[R_DDRD]);
}

static void cmd_get_eeprom(unsigned off, unsigned len)
{
	if (off >= V.eeprom_size || len == 0 || len > V.eeprom_size - off) {
		reply("error get eeprom: range %u+%u is outside 0..%u", off, len, V.eeprom_size);
		return;
	}
	char *hex = malloc(len * 2 + 1);
	for (unsigned i = 0; i < len; i++)
		sprintf(hex + 2 * i, "%02x", V.eeprom[off + i]);
	reply("ok offset=%u len=%u data=%s", off, len, hex);
	free(hex);
}

static int cmp_u32(const void *a, const void *b)
{
	uint32_t x = *(const uint32_t *)a, y = *(const uint32_t *)b;
	return x < y ? -1 : x > y;
}

struct sample_stats {
	uint32_t min, median, p99, max;
	double mean;
};

static struct sample_stats stats_of(const uint32_t *samples, uint64_t n)
{
	uint32_t *s = malloc(n * sizeof *s);
	memcpy(s, samples, n * sizeof *s);
	qsort(s, n, sizeof *s, cmp_u32);
	double sum = 0;
	for (uint64_t i = 0; i < n; i++)
		sum += s[i];
	struct sample_stats r = {
		.min = s[0],
		.median = n % 2 ? s[n / 2] : (s[n / 2 - 1] + s[n / 2]) / 2,
		.p99 = s[(n * 99) / 100 < n ? (n * 99) / 100 : n - 1],
		.max = s[n - 1],
		.mean = sum / n,
	};
	free(s);
	return r;
}

/* Delimiter times from index `since` on (as many as the ring still holds): `first` is the
 * index of the first one listed, so a reader sees any it was too slow to fetch. */
static void cmd_get_rx_delims(uint64_t since)
{
	if (since > V.rxd_count) {
		reply("error get rx-delims: since=%" PRIu64 " is past the %" PRIu64 " delimiters received",
				since, V.rxd_count);
		return;
	}
	uint64_t first = V.rxd_count > RXD_RING && since < V.rxd_count - RXD_RING
			? V.rxd_count - RXD_RING : since;
	uint64_t n = V.rxd_count - first;
	size_t cap = 128 + n * 48, used = 0;
	char *buf = malloc(cap);
	if (!buf) {
		reply("error get rx-delims: out of memory for %" PRIu64 " times", n);
		return;
	}
	used += snprintf(buf + used, cap - used, "ok total=%" PRIu64 " first=%" PRIu64 " count=%" PRIu64
			" realtime=%d wall_s=", V.rxd_count, first, n, V.realtime);
	for (uint64_t i = first; i < V.rxd_count; i++)
		used += snprintf(buf + used, cap - used, "%s%.6f", i > first ? "," : "",
				V.rxd_wall[i % RXD_RING]);
	used += snprintf(buf + used, cap - used, " cycles=");
	for (uint64_t i = first; i < V.rxd_count; i++)
		used += snprintf(buf + used, cap - used, "%s%" PRIu64, i > first ? "," : "",
				(uint64_t)V.rxd_cycle[i % RXD_RING]);
	reply("%s", buf);
	free(buf);
}

static void cmd_get_latency(void)
{
	uint64_t n = V.lat_count < LATENCY_MAX_SAMPLES ? V.lat_count : LATENCY_MAX_SAMPLES;
	if (n == 0) {
		reply("ok n=0 unchanged=%" PRIu64, V.lat_unchanged);
		return;
	}
	struct sample_stats both = stats_of(V.lat_samples, n), first = stats_of(V.lat_first, n);
	reply("ok n=%" PRIu64 " unchanged=%" PRIu64 " min=%u median=%u mean=%.1f p99=%u max=%u"
			" first_median=%u first_max=%u",
			n, V.lat_unchanged, both.min, both.median, both.mean, both.p99, both.max,
			first.median, first.max);
}

static const char *vector_name(int v)
{
	static const char *names[26] = {"RESET", "INT0", "INT1", "PCINT0", "PCINT1", "PCINT2", "WDT",
		"TIMER2_COMPA", "TIMER2_COMPB", "TIMER2_OVF", "TIMER1_CAPT", "TIMER1_COMPA",
		"TIMER1_COMPB", "TIMER1_OVF", "TIMER0_COMPA", "TIMER0_COMPB", "TIMER0_OVF", "SPI_STC",
		"USART_RX", "USART_UDRE", "USART_TX", "ADC", "EE_READY", "ANALOG_COMP", "TWI", "SPM_READY"};
	return v >= 0 && v < 26 ? names[v] : "?";
}

static void cmd_get_isr(void)
{
	char buf[4096];
	int n = snprintf(buf, sizeof buf, "ok total_cycles=%" PRIu64, V.isr_union_total);
	for (int v = 1; v < 64 && n < (int)sizeof buf - 100; v++)
		if (V.isr_count[v])
			n += snprintf(buf + n, sizeof buf - n, " %s=%" PRIu64 "/%.1f/%" PRIu64, vector_name(v),
					V.isr_count[v], (double)V.isr_total[v] / V.isr_count[v], V.isr_max[v]);
	reply("%s", buf);
}

static void cmd_get_load(void)
{
	uint64_t window = V.avr->cycle - V.load_window_start;
	uint64_t isr = V.isr_union_total - V.load_isr0, sleep = V.sleep_total - V.load_sleep0;
	uint64_t passes = V.wdr_count > 1 ? V.wdr_count - 1 : 0;
	uint64_t pmin = passes ? V.pass_min : 0;
	double idle = window ? ((double)sleep + (double)passes * pmin) / window : 0.0;
	reply("ok window_cycles=%" PRIu64 " wdr=%" PRIu64 " min_pass=%" PRIu64 " mean_pass=%.1f"
			" isr_fraction=%.5f sleep_fraction=%.5f idle_fraction=%.5f",
			window, V.wdr_count, pmin, passes ? (double)V.pass_sum / passes : 0.0,
			window ? (double)isr / window : 0.0, window ? (double)sleep / window : 0.0,
			idle > 1.0 ? 1.0 : idle);
}

static void cmd_get_faults(void)
{
	const struct line_faults *r = &V.rxf, *t = &V.txf;
	reply("ok corrupt_rate=%g corrupt_any=%d drop_rate=%g silence_left_ms=%.3f host_bytes=%" PRIu64
			" fed=%" PRIu64 " corrupted=%" PRIu64 " dropped=%" PRIu64 " silenced=%" PRIu64
			" lost_rx_disabled=%" PRIu64 " frames=%" PRIu64 " frames_damaged=%" PRIu64
			" queued=%zu tx_corrupt_rate=%g tx_corrupt_any=%d tx_drop_rate=%g tx_corrupted=%" PRIu64
			" tx_dropped=%" PRIu64 " tx_frames=%" PRIu64 " tx_frames_damaged=%" PRIu64
			" storm_left=%d storm_left_edges=%" PRIu64 " storm_right=%d storm_right_edges=%" PRIu64,
			r->corrupt_rate, r->corrupt_any, r->drop_rate,
			V.silence_until > V.avr->cycle ? (V.silence_until - V.avr->cycle) * 1000.0 / F_CPU_HZ : 0.0,
			V.host_bytes_in, V.rx_fed, r->corrupted, r->dropped, V.rx_silenced,
			V.rx_lost_disabled, r->frames, r->frames_damaged, q_len(&V.rxq),
			t->corrupt_rate, t->corrupt_any, t->drop_rate, t->corrupted, t->dropped, t->frames,
			t->frames_damaged, V.storm[0].active, V.storm[0].edges, V.storm[1].active, V.storm[1].edges);
}

static void cmd_get_status(void)
{
	reply("ok state=%s pc=0x%04x cycles=%" PRIu64 " t_ms=%.3f mcusr=0x%02x wdt_resets=%" PRIu64
			" resets=%" PRIu64 " simavr_errors=%" PRIu64 " xoff_stalls=%" PRIu64
			" rx_queue_overflow=%" PRIu64 " tx_bytes=%" PRIu64 " tx_frames=%" PRIu64
			" tx_queue_overflow=%" PRIu64 " realtime=%d",
			state_name(V.avr->state), (unsigned)V.avr->pc, (uint64_t)V.avr->cycle,
			V.avr->cycle * 1000.0 / F_CPU_HZ, V.avr->data[R_MCUSR], V.wdt_resets, V.ext_resets,
			V.simavr_errors, V.rx_xoff_stalls, V.rx_queue_overflow, V.tx_bytes, V.tx_frames,
			V.tx_queue_overflow, V.realtime);
}

static int parse_u64(const char *s, uint64_t *out)
{
	char *end;
	if (!s || !*s)
		return -1;
	errno = 0;
	unsigned long long v = strtoull(s, &end, 10);
	if (errno || *end || s[0] == '-')
		return -1;
	*out = v;
	return 0;
}

static int parse_rate(const char *s, double *out)
{
	char *end;
	if (!s)
		return -1;
	double d = strtod(s, &end);
	if (end == s || *end || !(d >= 0.0 && d <= 1.0))
		return -1;
	*out = d;
	return 0;
}

static void do_step(avr_cycle_count_t cycles, const char *sync_arg)
{
	if (V.realtime) {
		reply("error step: running in real time; send 'pause' first");
		return;
	}
	if (sync_arg) {
		uint64_t want;
		if (parse_u64(sync_arg, &want) < 0) {
			reply("error step: host byte count '%s' is not a whole number", sync_arg);
			return;
		}
		if (pty_sync(want) < 0) {
			reply("error step: only %" PRIu64 " of %" PRIu64 " host bytes arrived on the pty",
					V.host_bytes_in, want);
			return;
		}
	} else {
		pty_read_host();
	}
	if (run_cycles(cycles) < 0) {
		pty_flush_tx();
		reply("error mcu %s at pc=0x%04x cycle=%" PRIu64 " (reset it to go on) tx=%" PRIu64,
				state_name(V.avr->state), (unsigned)V.avr->pc, (uint64_t)V.avr->cycle, V.tx_delivered);
		return;
	}
	pty_flush_tx();
	reply("ok t_ms=%.3f cycles=%" PRIu64 " tx=%" PRIu64, V.avr->cycle * 1000.0 / F_CPU_HZ,
			(uint64_t)V.avr->cycle, V.tx_delivered);
}

static void cmd_help(void)
{
	reply("ok commands: step <ms> [host_bytes] | step-cycles <n> [host_bytes] | sync <host_bytes> |"
			" run-realtime [speed] | pause | cycles | get wheels|pwm|eeprom [off len]|faults|status|"
			"latency|isr|load|params | get rx-delims [since] | set <param> <value> | fault corrupt <rate> [any] |"
			" fault drop <rate> | fault corrupt-tx|drop-tx <rate> | fault silence <ms> | fault timer2-stop |"
			" fault edge-storm <left|right> <hz> <ms> | fault clear | reset [external|power|brownout] |"
			" eeprom corrupt [offset [count]] | eeprom erase | stats reset | quit");
}

/* Handle one command line; returns 1 to quit. */
static int handle(char *line)
{
	char *argv[8];
	int argc = 0;
	for (char *tok = strtok(line, " \t\r\n"); tok && argc < 8; tok = strtok(NULL, " \t\r\n"))
		argv[argc++] = tok;
	if (argc == 0)
		return reply("error empty command (try 'help')"), 0;
	const char *c = argv[0];
	uint64_t u;
	double d;

	if (!strcmp(c, "quit") || !strcmp(c, "exit")) {
		reply("ok bye");
		return 1;
	} else if (!strcmp(c, "help")) {
		cmd_help();
	} else if (!strcmp(c, "step") || !strcmp(c, "step-cycles")) {
		int ms = !strcmp(c, "step");
		char *end;
		double amount = argc > 1 ? strtod(argv[1], &end) : -1;
		if (argc < 2 || *end || !(amount > 0) || amount > (ms ? 3.6e6 : 1e13))
			reply("error %s: expected a positive %s, got '%s'", c, ms ? "number of ms" : "cycle count",
					argc > 1 ? argv[1] : "");
		else
			do_step(ms ? (avr_cycle_count_t)llround(amount * (F_CPU_HZ / 1000.0))
					: (avr_cycle_count_t)amount, argc > 2 ? argv[2] : NULL);
	} else if (!strcmp(c, "sync")) {
		if (argc < 2 || parse_u64(argv[1], &u) < 0)
			reply("error sync: expected the host's total byte count");
		else if (pty_sync(u) < 0)
			reply("error sync: only %" PRIu64 " of %" PRIu64 " host bytes arrived", V.host_bytes_in, u);
		else
			reply("ok host_bytes=%" PRIu64, V.host_bytes_in);
	} else if (!strcmp(c, "run-realtime")) {
		double speed = 1.0;
		char *end;
		if (argc > 1 && ((speed = strtod(argv[1], &end)), *end || !(speed > 0 && speed <= 100)))
			reply("error run-realtime: speed '%s' is not in (0, 100]", argv[1]);
		else if (mcu_dead())
			reply("error mcu %s: reset it first", state_name(V.avr->state));
		else {
			V.realtime = 1;
			V.realtime_speed = speed;
			V.rt_wall0 = wall_now();
			V.rx_line_free = 0.0;
			V.rt_cycle0 = V.avr->cycle;
			reply("ok realtime speed=%g", speed);
		}
	} else if (!strcmp(c, "pause")) {
		V.realtime = 0;
		reply("ok t_ms=%.3f cycles=%" PRIu64 " tx=%" PRIu64, V.avr->cycle * 1000.0 / F_CPU_HZ,
				(uint64_t)V.avr->cycle, V.tx_delivered);
	} else if (!strcmp(c, "cycles")) {
		reply("ok cycles=%" PRIu64 " t_ms=%.3f run_wall_s=%.4f speed=%.3f", (uint64_t)V.avr->cycle,
				V.avr->cycle * 1000.0 / F_CPU_HZ, V.wall_in_run,
				V.wall_in_run > 0 ? (V.cycles_in_run / (double)F_CPU_HZ) / V.wall_in_run : 0.0);
	} else if (!strcmp(c, "get") && argc >= 2) {
		const char *what = argv[1];
		if (!strcmp(what, "wheels"))
			cmd_get_wheels();
		else if (!strcmp(what, "pwm"))
			cmd_get_pwm();
		else if (!strcmp(what, "eeprom")) {
			uint64_t off = 0, len = V.eeprom_size;
			if (argc >= 3 && parse_u64(argv[2], &off) < 0)
				reply("error get eeprom: offset '%s' is not a whole number", argv[2]);
			else if (argc >= 4 && parse_u64(argv[3], &len) < 0)
				reply("error get eeprom: length '%s' is not a whole number", argv[3]);
			else {
				if (argc == 3)
					len = off < V.eeprom_size ? V.eeprom_size - off : 0;
				cmd_get_eeprom((unsigned)(off > 0xFFFF ? 0xFFFF : off), (unsigned)(len > 0xFFFF ? 0xFFFF : len));
			}
		} else if (!strcmp(what, "faults"))
			cmd_get_faults();
		else if (!strcmp(what, "status"))
			cmd_get_status();
		else if (!strcmp(what, "latency"))
			cmd_get_latency();
		else if (!strcmp(what, "isr"))
			cmd_get_isr();
		else if (!strcmp(what, "load"))
			cmd_get_load();
		else if (!strcmp(what, "params"))
			cmd_get_params();
		else if (!strcmp(what, "rx-delims")) {
			uint64_t since = 0;
			if (argc >= 3 && parse_u64(argv[2], &since) < 0)
				reply("error get rx-delims: since '%s' is not a whole number", argv[2]);
			else
				cmd_get_rx_delims(since);
		} else
			reply("error get: unknown item '%s' (wheels, pwm, eeprom, faults, status, latency, isr,"
					" load, params, rx-delims)", what);
	} else if (!strcmp(c, "set")) {
		if (argc != 3)
			reply("error set: expected 'set <param> <value>'");
		else
			cmd_set(argv[1], argv[2]);
	} else if (!strcmp(c, "fault") && argc >= 2) {
		const char *f = argv[1];
		int tx = !strcmp(f, "corrupt-tx") || !strcmp(f, "drop-tx");
		struct line_faults *lf = tx ? &V.txf : &V.rxf;
		if (!strcmp(f, "corrupt") || !strcmp(f, "corrupt-tx")) {
			if (argc < 3 || parse_rate(argv[2], &d) < 0)
				reply("error fault %s: rate '%s' is not in 0..1", f, argc > 2 ? argv[2] : "");
			else if (argc > 3 && strcmp(argv[3], "any"))
				reply("error fault %s: mode '%s' is not 'any'", f, argv[3]);
			else {
				lf->corrupt_rate = d;
				lf->corrupt_any = argc > 3;
				reply("ok %s_rate=%g any=%d", f, d, lf->corrupt_any);
			}
		} else if (!strcmp(f, "drop") || !strcmp(f, "drop-tx")) {
			if (argc < 3 || parse_rate(argv[2], &d) < 0)
				reply("error fault %s: rate '%s' is not in 0..1", f, argc > 2 ? argv[2] : "");
			else {
				lf->drop_rate = d;
				reply("ok %s_rate=%g", f, d);
			}
		} else if (!strcmp(f, "silence")) {
			char *end;
			double ms = argc > 2 ? strtod(argv[2], &end) : -1;
			if (argc < 3 || *end || !(ms >= 0) || ms > 3.6e6)
				reply("error fault silence: '%s' is not a duration in ms", argc > 2 ? argv[2] : "");
			else {
				V.silence_until = V.avr->cycle + (avr_cycle_count_t)llround(ms * (F_CPU_HZ / 1000.0));
				reply("ok silence_ms=%g", ms);
			}
		} else if (!strcmp(f, "timer2-stop")) {
			/* the 1 kHz tick dies (a stray write, a lost interrupt enable): Timer2's clock
			 * select and its interrupt enables are cleared through simavr's I/O path, as a
			 * write by the firmware would be (simavr 1.6 keeps a running Timer2 counting
			 * when only its clock select is cleared). The firmware sets both up again when
			 * it boots. */
			avr_core_watch_write(V.avr, R_TCCR2B, V.avr->data[R_TCCR2B] & (uint8_t)~0x07u);
			avr_core_watch_write(V.avr, R_TIMSK2, 0);
			reply("ok timer2=stopped tccr2b=0x%02x timsk2=0x%02x", V.avr->data[R_TCCR2B],
					V.avr->data[R_TIMSK2]);
		} else if (!strcmp(f, "edge-storm")) {
			/* noise on a hall line: channel A toggled at hz edges per second for ms */
			char *end = NULL;
			int w = argc > 2 ? (!strcmp(argv[2], "left") ? 0 : !strcmp(argv[2], "right") ? 1 : -1) : -1;
			double hz = argc > 3 ? strtod(argv[3], &end) : -1;
			int hz_ok = argc > 3 && !*end && hz >= 1 && hz <= 100000;
			double ms = argc > 4 ? strtod(argv[4], &end) : -1;
			int ms_ok = argc > 4 && !*end && ms > 0 && ms <= 3.6e6;
			if (w < 0)
				reply("error fault edge-storm: wheel '%s' is not left or right", argc > 2 ? argv[2] : "");
			else if (!hz_ok)
				reply("error fault edge-storm: rate '%s' is not in 1..100000 edges/s (simavr's external"
						" interrupts are exact up to about 100 kHz)", argc > 3 ? argv[3] : "");
			else if (!ms_ok)
				reply("error fault edge-storm: '%s' is not a duration in ms", argc > 4 ? argv[4] : "");
			else {
				storm_start(w, hz, ms);
				reply("ok edge_storm=%s hz=%g ms=%g", w ? "right" : "left", hz, ms);
			}
		} else if (!strcmp(f, "clear")) {
			V.rxf.corrupt_rate = V.rxf.drop_rate = V.txf.corrupt_rate = V.txf.drop_rate = 0.0;
			V.rxf.corrupt_any = V.txf.corrupt_any = 0;
			V.silence_until = 0;
			storm_stop();
			reply("ok faults cleared");
		} else
			reply("error fault: unknown fault '%s' (corrupt, drop, corrupt-tx, drop-tx, silence,"
					" timer2-stop, edge-storm, clear)", f);
	} else if (!strcmp(c, "reset")) {
		const char *kind = argc > 1 ? argv[1] : "external";
		uint8_t cause = !strcmp(kind, "external") ? MCUSR_EXTRF
				: !strcmp(kind, "power") ? MCUSR_PORF
				: !strcmp(kind, "brownout") ? MCUSR_BORF : 0;
		if (!cause)
			reply("error reset: kind '%s' is not external, power or brownout", kind);
		else {
			mcu_reset(cause);
			reply("ok reset=%s mcusr=0x%02x", kind, V.avr->data[R_MCUSR]);
		}
	} else if (!strcmp(c, "eeprom") && argc >= 2) {
		if (!strcmp(argv[1], "erase")) {
			memset(V.eeprom, 0xFF, V.eeprom_size);
			reply("ok erased=%u", V.eeprom_size);
		} else if (!strcmp(argv[1], "corrupt")) {
			uint64_t off = 0, count = 1;
			if ((argc > 2 && parse_u64(argv[2], &off) < 0) || (argc > 3 && parse_u64(argv[3], &count) < 0)
					|| off >= V.eeprom_size || count == 0 || count > V.eeprom_size - off)
				reply("error eeprom corrupt: expected 'eeprom corrupt [offset [count]]' inside 0..%u",
						V.eeprom_size);
			else {
				for (uint64_t i = 0; i < count; i++)
					V.eeprom[off + i] ^= 0xA5;  /* any value changes, never a no-op */
				reply("ok corrupted offset=%" PRIu64 " count=%" PRIu64, off, count);
			}
		} else
			reply("error eeprom: unknown action '%s' (corrupt, erase)", argv[1]);
	} else if (!strcmp(c, "stats") && argc >= 2 && !strcmp(argv[1], "reset")) {
		memset(V.isr_count, 0, sizeof V.isr_count);
		memset(V.isr_total, 0, sizeof V.isr_total);
		memset(V.isr_max, 0, sizeof V.isr_max);
		V.lat_count = V.lat_unchanged = 0;
		V.lat_open = 0;
		load_reset();
		V.wall_in_run = 0;
		V.cycles_in_run = 0;
		reply("ok stats reset");
	} else {
		reply("error unknown command '%s' (try 'help')", c);
	}
	return 0;
}

/* The value of the ELF symbol `name`, or of its link-time-optimised copy `name.lto_priv.N`
 * (a static variable keeps its name with a suffix). 0 if found, -1 if not. */
static int elf_symbol(const char *path, const char *name, uint32_t *value)
{
	int rc = -1;
	size_t len = strlen(name);
	if (elf_version(EV_CURRENT) == EV_NONE)
		return -1;
	int fd = open(path, O_RDONLY);
	if (fd < 0)
		return -1;
	Elf *e = elf_begin(fd, ELF_C_READ, NULL);
	for (Elf_Scn *scn = NULL; e && rc < 0 && (scn = elf_nextscn(e, scn));) {
		GElf_Shdr sh;
		if (!gelf_getshdr(scn, &sh) || sh.sh_type != SHT_SYMTAB || !sh.sh_entsize)
			continue;
		Elf_Data *data = elf_getdata(scn, NULL);
		for (size_t k = 0; data && k < sh.sh_size / sh.sh_entsize; k++) {
			GElf_Sym sym;
			const char *n;
			if (!gelf_getsym(data, (int)k, &sym) || !(n = elf_strptr(e, sh.sh_link, sym.st_name)))
				continue;
			if (!strncmp(n, name, len) && (n[len] == 0 || n[len] == '.')) {
				*value = (uint32_t)sym.st_value;
				rc = 0;
				break;
			}
		}
	}
	if (e)
		elf_end(e);
	close(fd);
	return rc;
}

static void usage(void)
{
	fprintf(stderr,
			"usage: vuno [--seed N] [--ppr N] [--quadrature] [--bridge l298n|tb6612]\n"
			"            [--eeprom FILE] [--time-ms N] FIRMWARE.elf\n"
			"Runs FIRMWARE.elf as an ATmega328P at 16 MHz; prints 'ready pty=PATH ...' and then\n"
			"reads commands on stdin (see tools/vuno/README.md).\n");
}

int main(int argc, char **argv)
{
	const char *elf = NULL, *eeprom_file = NULL;
	uint64_t seed = 1;
	struct plant *pl = &V.plant;
	plant_defaults(pl);
	for (int i = 1; i < argc; i++) {
		const char *a = argv[i];
		if (!strcmp(a, "--seed") && i + 1 < argc) {
			if (parse_u64(argv[++i], &seed) < 0)
				return fprintf(stderr, "vuno: --seed '%s' is not a whole number\n", argv[i]), 2;
		} else if (!strcmp(a, "--ppr") && i + 1 < argc) {
			uint64_t p;
			if (parse_u64(argv[++i], &p) < 0 || p < 1 || p > 100000)
				return fprintf(stderr, "vuno: --ppr '%s' is not in 1..100000\n", argv[i]), 2;
			pl->ppr = (uint32_t)p;
		} else if (!strcmp(a, "--quadrature")) {
			pl->quadrature = 1;
		} else if (!strcmp(a, "--bridge") && i + 1 < argc) {
			const char *b = argv[++i];
			if (!strcmp(b, "l298n"))
				pl->bridge = PLANT_L298N;
			else if (!strcmp(b, "tb6612"))
				pl->bridge = PLANT_TB6612;
			else
				return fprintf(stderr, "vuno: --bridge '%s' is not l298n or tb6612\n", b), 2;
		} else if (!strcmp(a, "--eeprom") && i + 1 < argc) {
			eeprom_file = argv[++i];
		} else if (!strcmp(a, "--time-ms") && i + 1 < argc) {
			uint64_t t;
			if (parse_u64(argv[++i], &t) < 0 || t > UINT32_MAX)
				return fprintf(stderr, "vuno: --time-ms '%s' is not in 0..4294967295\n", argv[i]), 2;
			V.time_ms_set = 1;
			V.time_ms = (uint32_t)t;
		} else if (!strcmp(a, "-h") || !strcmp(a, "--help")) {
			usage();
			return 0;
		} else if (a[0] == '-') {
			fprintf(stderr, "vuno: unknown option '%s'\n", a);
			usage();
			return 2;
		} else if (!elf) {
			elf = a;
		} else {
			fprintf(stderr, "vuno: more than one firmware given ('%s', '%s')\n", elf, a);
			return 2;
		}
	}
	if (!elf) {
		usage();
		return 2;
	}
	V.rng = seed ? seed : 0x9E3779B97F4A7C15ull;

	/* replies get the real stdout; anything libsimavr prints goes to stderr */
	int ctl_fd = dup(1);
	dup2(2, 1);
	V.ctl = fdopen(ctl_fd, "w");
	if (!V.ctl)
		return perror("vuno: stdout"), 1;

	if (access(elf, R_OK) != 0)
		return fprintf(stderr, "vuno: cannot read firmware '%s': %s\n", elf, strerror(errno)), 1;
	avr_global_logger_set(simavr_logger);
	elf_firmware_t fw;
	memset(&fw, 0, sizeof fw);
	if (elf_read_firmware(elf, &fw) != 0)
		return fprintf(stderr, "vuno: '%s' is not a loadable AVR ELF\n", elf), 1;
	if (V.time_ms_set) {
		/* the firmware's millisecond counter (board_avr.c) and where the C start-up ends */
		uint32_t addr;
		if (elf_symbol(elf, "millis", &addr) < 0 || addr < 0x800100 || addr > 0x8008FC)
			return fprintf(stderr, "vuno: --time-ms: '%s' has no millisecond counter 'millis' in RAM\n", elf), 2;
		if (elf_symbol(elf, "main", &V.main_pc) < 0)
			return fprintf(stderr, "vuno: --time-ms: '%s' has no symbol 'main'\n", elf), 2;
		V.time_ms_addr = addr - 0x800000;
	}
	V.avr = avr_make_mcu_by_name("atmega328p");
	if (!V.avr)
		return fprintf(stderr, "vuno: libsimavr has no atmega328p\n"), 1;
	avr_init(V.avr);
	avr_load_firmware(V.avr, &fw);
	V.avr->frequency = F_CPU_HZ;
	V.avr->sleep = quiet_sleep;
	V.avr->log = LOG_WARNING;
	V.base_run = V.avr->run;

	avr_eeprom_desc_t ee = {.ee = NULL, .offset = 0, .size = 0};
	avr_ioctl(V.avr, AVR_IOCTL_EEPROM_GET, &ee);
	V.eeprom = ee.ee;
	V.eeprom_size = V.avr->e2end + 1;
	if (!V.eeprom)
		return fprintf(stderr, "vuno: no EEPROM in the simulated MCU\n"), 1;
	if (eeprom_file) {
		/* a missing file is a board fresh from the factory: erased, written back on quit */
		FILE *f = fopen(eeprom_file, "rb");
		if (f) {
			size_t n = fread(V.eeprom, 1, V.eeprom_size, f);
			fclose(f);
			logmsg("loaded %zu EEPROM bytes from %s", n, eeprom_file);
		} else if (errno != ENOENT) {
			return fprintf(stderr, "vuno: --eeprom '%s': %s\n", eeprom_file, strerror(errno)), 1;
		}
	}

	V.rxq.buf = malloc(QUEUE_SIZE);
	V.txq.buf = malloc(QUEUE_SIZE);
	V.lat_samples = calloc(LATENCY_MAX_SAMPLES, sizeof *V.lat_samples);
	V.lat_first = calloc(LATENCY_MAX_SAMPLES, sizeof *V.lat_first);
	V.rxd_wall = calloc(RXD_RING, sizeof *V.rxd_wall);
	V.rxd_cycle = calloc(RXD_RING, sizeof *V.rxd_cycle);
	if (!V.rxq.buf || !V.txq.buf || !V.lat_samples || !V.lat_first || !V.rxd_wall || !V.rxd_cycle)
		return fprintf(stderr, "vuno: out of memory\n"), 1;

	/* UART0: no console echo, no usleep when the firmware polls */
	uint32_t flags = 0;
	avr_ioctl(V.avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
	flags &= ~(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
	avr_ioctl(V.avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
	avr_irq_register_notify(avr_io_getirq(V.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), uart_out, NULL);
	avr_irq_register_notify(avr_io_getirq(V.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON), uart_xon, NULL);
	avr_irq_register_notify(avr_io_getirq(V.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF), uart_xoff, NULL);

	avr_irq_register_notify(avr_iomem_getirq(V.avr, R_OCR1AL, "ocr1a", AVR_IOMEM_IRQ_ALL), ocr_written, (void *)0);
	avr_irq_register_notify(avr_iomem_getirq(V.avr, R_OCR1BL, "ocr1b", AVR_IOMEM_IRQ_ALL), ocr_written, (void *)1);
	hook_interrupts();
	hook_watchdog();

	if (pty_open() < 0)
		return fprintf(stderr, "vuno: cannot create a pty: %s\n", strerror(errno)), 1;

	after_reset(0);   /* avr_init already set PORF */
	reply("ready pty=%s mcu=atmega328p freq=%u version=%s", V.pty_name, F_CPU_HZ, VUNO_VERSION);

	char line[4096];
	size_t used = 0;
	int quit = 0;
	while (!quit) {
		pty_flush_tx();
		int timeout = -1;
		if (V.realtime) {
			double due = V.rt_wall0 + (V.avr->cycle - V.rt_cycle0) / (F_CPU_HZ * V.realtime_speed);
			double wait = due - wall_now();
			timeout = wait > 0 ? (int)ceil(wait * 1000.0) : 0;   /* never spin while ahead */
		}
		struct pollfd p[2] = {
			{.fd = 0, .events = POLLIN},
			{.fd = V.pty_master, .events = POLLIN | (q_len(&V.txq) ? POLLOUT : 0)},
		};
		int r = poll(p, 2, timeout);
		if (r < 0 && errno != EINTR)
			break;
		if (p[1].revents & POLLIN)
			pty_read_host();
		if (p[0].revents & (POLLIN | POLLHUP)) {
			ssize_t n = read(0, line + used, sizeof line - 1 - used);
			if (n <= 0)
				break;   /* the controller went away: stop, never linger */
			used += (size_t)n;
			char *nl;
			while (!quit && (nl = memchr(line, '\n', used))) {
				*nl = 0;
				quit = handle(line);
				size_t rest = used - (size_t)(nl + 1 - line);
				memmove(line, nl + 1, rest);
				used = rest;
			}
			if (used == sizeof line - 1) {
				reply("error command line longer than %zu bytes", sizeof line - 1);
				used = 0;
			}
		}
		if (V.realtime) {
			double due = V.rt_wall0 + (V.avr->cycle - V.rt_cycle0) / (F_CPU_HZ * V.realtime_speed);
			if (wall_now() >= due) {
				pty_read_host();
				if (run_cycles(F_CPU_HZ / 1000) < 0) {
					logmsg("mcu %s at pc=0x%04x: real-time run stopped", state_name(V.avr->state),
							(unsigned)V.avr->pc);
					V.realtime = 0;
				}
			}
		}
	}
	pty_flush_tx();
	if (eeprom_file) {
		FILE *f = fopen(eeprom_file, "wb");
		if (!f || fwrite(V.eeprom, 1, V.eeprom_size, f) != V.eeprom_size) {
			fprintf(stderr, "vuno: cannot save EEPROM to '%s': %s\n", eeprom_file, strerror(errno));
			if (f)
				fclose(f);
			return 1;
		}
		fclose(f);
	}
	return 0;
}
