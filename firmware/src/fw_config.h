/* fw_config.h: build-time options of the curlnav firmware (H-bridge, versions, loop timing).
 * Hardware-free: included by the logic and by the board layer alike. */
#ifndef FW_CONFIG_H
#define FW_CONFIG_H

/* H-bridge, chosen at build time (-DCURLNAV_DRIVER=CURLNAV_DRIVER_TB6612 for the TB6612FNG). */
#define CURLNAV_DRIVER_L298N  1
#define CURLNAV_DRIVER_TB6612 2
#ifndef CURLNAV_DRIVER
#define CURLNAV_DRIVER CURLNAV_DRIVER_L298N
#endif

#define FW_VERSION_MAJOR 1
#define FW_VERSION_MINOR 0
#define FW_VERSION_PATCH 0
/* Identifies the exact build; the Makefile passes a hash of the sources. */
#ifndef FW_BUILD_ID
#define FW_BUILD_ID 0UL
#endif

/* Control tick: Timer2 CTC at 1 kHz. */
#define FW_TICK_HZ 1000u
/* Speed estimate: counts sampled every FW_SPEED_STEP_MS, speed over FW_SPEED_STEPS samples. */
#define FW_SPEED_STEP_MS 10u
#define FW_SPEED_STEPS 4u
/* Telemetry waits at most this long for a frame that is arriving to finish. */
#define FW_TELEMETRY_DEFER_MS 3u
/* Hard ceiling of any command's time-to-live, whatever CONFIG.max_ttl_ms says: at 2 m/s a
 * host that dies right after a frame still lets the robot roll at most 4 m. The protocol's
 * range of max_ttl_ms and default_ttl_ms ends here too. */
#define FW_TTL_HARD_MAX_MS 2000u
/* Default CONFIG.max_ttl_ms: 1 m of travel at 2 m/s, 0.5 m at 1 m/s, and still above the
 * host's default TTL (300 ms) with room for a late control cycle. */
#define FW_TTL_DEFAULT_MAX_MS 500u

/* The watchdog is fed only while the 1 kHz tick runs: once this many main-loop passes go by
 * without the millisecond clock moving, the loop stops feeding it and it resets the MCU
 * (a dead tick freezes the clock, so no time-to-live would ever expire). A pass takes at
 * least about 100 cycles, so the limit is reached within about 7 ms of the tick stopping, and
 * at most a few thousand, so a running tick (1 ms = 16000 cycles) never comes near it. */
#define FW_TICK_STALL_PASSES 1000u

/* Closed-loop runaway: the output saturated while the measured speed has the other sign for
 * this long means positive feedback (an encoder whose A/B phase disagrees with its motor).
 * Longer than a reversal at full output takes to pass through zero (tau ln 2, 140 ms for a
 * wheel with a 200 ms time constant), short enough to stop a wheel before it gets far. */
#define FW_RUNAWAY_MS 250u

/* Default CONFIG.ramp_pwm_per_ms: 0 -> full PWM in 100 ms, two of the wheel's driven time
 * constants (50 ms in the virtual UNO's plant). A full reversal applied at once drives the
 * supply voltage against a back-EMF of about 0.9 of it: about 1.9x stall current through an
 * L298N, which has no current limit. Braking at zero and rising at this rate keeps the peak at
 * the brake current of a wheel at full speed (0.90x stall; 20 permille/ms would give 1.06x).
 * `python tools/vuno/reversal_current.py` prints the peak for each rate. */
#define FW_RAMP_DEFAULT_PWM_PER_MS 10u

/* Default CONFIG.max_speed_tps: the ticks/s a ratio of 1.0 means in closed loop (50 rev/s of
 * a 20-tick hall encoder on the motor shaft, the default ticks_per_rev). */
#define FW_DEFAULT_TICKS_PER_REV 20u
#define FW_DEFAULT_MAX_SPEED_TPS 1000u

/* Hall glitch filter, CONFIG.min_edge_us: a channel A edge closer than this to the previous
 * accepted edge of the same wheel is no tick. At max_speed_tps the edges of A come
 * 1 / max_speed_tps apart on average (1000 us by default); a hall sensor's duty cycle may be
 * as uneven as 25/75, which halves the shorter gap, and a wheel driven open loop may turn up to
 * twice as fast as max_speed_tps: a quarter of the mean gap (250 us) still passes every real
 * edge, while ringing and noise bursts, which come microseconds apart, are rejected. Timed by
 * the millisecond clock and the Timer2 count, so in steps of FW_EDGE_SUB_US. */
#define FW_EDGE_MIN_DEFAULT_US (1000000ul / (4ul * FW_DEFAULT_MAX_SPEED_TPS))
#define FW_EDGE_MIN_MAX_US 20000u
/* This many glitches on a wheel within one millisecond is a storm, not an edge's ringing: the
 * wheel's interrupt waits for the next tick (board_avr.c), so a storm cannot starve the CPU. */
#define FW_EDGE_BURST 8u
/* Timer2 counts per millisecond (16 MHz / 128) and microseconds per count */
#define FW_EDGE_SUBS_PER_MS 125u
#define FW_EDGE_SUB_US 8u

/* Commands below this magnitude (Q15, about 0.5 % of full speed) are treated as zero. */
#define FW_ZERO_THRESHOLD_Q15 164

#endif
