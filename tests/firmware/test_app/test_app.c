/* test_app.c: the whole firmware logic through its byte stream: frames in over the fake UART,
 * PWM out on the fake motors, replies and telemetry decoded from the transmit queue. Also
 * runs the shared protocol vectors through the firmware's receive path. */
#include <unity.h> /* first, as in every suite: PlatformIO finds the framework by it */

#include "app_harness.h"

#include "settings.h"
#include "vectors.h"

/* These tests follow frames to the PWM registers, so they turn the slew limit off (a step in
 * one millisecond, 1000 permille); test_ramp tests the limit itself. */
void setUp(void)
{
    ah_setup();
    ah_no_ramp();
}

void tearDown(void) {}

static void expect_nack(uint8_t msg_id, uint16_t seq, uint8_t error)
{
    size_t n = ah_collect();
    const fw_reply_t *r = ah_find(n, CNP_MSG_NACK);
    TEST_ASSERT_NOT_NULL(r);
    cnp_nack_t m;
    TEST_ASSERT_TRUE(cnp_nack_unpack(r->payload, r->len, &m));
    TEST_ASSERT_EQUAL_INT(msg_id, m.msg_id);
    TEST_ASSERT_EQUAL_INT(seq, m.seq);
    TEST_ASSERT_EQUAL_INT(error, m.error);
}

static void expect_ack(uint8_t msg_id, uint16_t seq)
{
    size_t n = ah_collect();
    const fw_reply_t *r = ah_find(n, CNP_MSG_ACK);
    TEST_ASSERT_NOT_NULL(r);
    cnp_ack_t m;
    TEST_ASSERT_TRUE(cnp_ack_unpack(r->payload, r->len, &m));
    TEST_ASSERT_EQUAL_INT(msg_id, m.msg_id);
    TEST_ASSERT_EQUAL_INT(seq, m.seq);
}

/* ---- boot, DRIVE, latest-wins, TTL ---------------------------------------------------- */

static void test_boot_motors_off_and_telemetry_says_waiting(void)
{
    fake_board_reset(false); /* as it boots: no SET_CONFIG yet */
    app_init();
    ah_run_ms(100);
    TEST_ASSERT_EQUAL_INT(0, fake_motor[0].permille);
    TEST_ASSERT_EQUAL_INT(0, fake_motor[1].permille);
    size_t n = ah_collect();
    /* default period 20 ms: 5 telemetry frames in 100 ms, or the newest of them */
    TEST_ASSERT_TRUE(n >= 1);
    const fw_reply_t *r = ah_find(n, CNP_MSG_TELEMETRY);
    TEST_ASSERT_NOT_NULL(r);
    cnp_telemetry_t t;
    TEST_ASSERT_TRUE(cnp_telemetry_unpack(r->payload, r->len, &t));
    TEST_ASSERT_EQUAL_INT(100, t.time_ms);
    TEST_ASSERT_EQUAL_INT(CNP_STATUS_WAITING_FIRST_COMMAND | CNP_STATUS_CALIBRATION_DEFAULTS |
                                  CNP_STATUS_CONFIG_DEFAULTS, t.flags);
}

static void test_drive_applied_before_any_tick(void)
{
    ah_drive(16384, -8192, 0);
    ah_settle(); /* the clock has not moved */
    TEST_ASSERT_EQUAL_INT(500, fake_motor[0].permille);
    TEST_ASSERT_EQUAL_INT(-250, fake_motor[1].permille);
    TEST_ASSERT_EQUAL_INT(CMD_DRIVE, app_slot()->kind);
}

static void test_stale_and_invalid_drives_dropped_and_counted(void)
{
    ah_seq = 100;
    ah_drive(16384, 16384, 0);
    ah_settle();
    ah_seq = 99; /* older */
    ah_drive(-32767, -32767, 0);
    ah_seq = 100; /* equal */
    ah_drive(-32767, -32767, 0);
    ah_seq = 101;
    ah_drive(-32768, 0, 0); /* -32768 is not a ratio */
    ah_settle();
    TEST_ASSERT_EQUAL_INT(500, fake_motor[0].permille);
    const app_counters_t *c = app_counters();
    TEST_ASSERT_EQUAL_INT(2, c->stale_drives_dropped);
    TEST_ASSERT_EQUAL_INT(1, c->invalid_commands);
    /* an invalid frame does not consume the sequence: 101 is still newer */
    ah_seq = 101;
    ah_drive(0, 32767, 0);
    ah_settle();
    TEST_ASSERT_EQUAL_INT(1000, fake_motor[1].permille);
    cnp_status_t s = ah_status();
    TEST_ASSERT_EQUAL_INT(2, s.stale_drives_dropped);
    TEST_ASSERT_EQUAL_INT(1, s.invalid_commands);
}

static void test_sequence_wrap_through_the_link(void)
{
    ah_seq = 65535;
    ah_drive(3277, 3277, 0);
    ah_drive(6554, 6554, 0); /* seq 0 */
    ah_settle();
    TEST_ASSERT_EQUAL_INT(0, app_slot()->seq);
    TEST_ASSERT_EQUAL_INT(200, fake_motor[0].permille);
    TEST_ASSERT_EQUAL_INT(0, app_counters()->stale_drives_dropped);
}

static void test_ttl_failsafe_stops_and_reports(void)
{
    ah_drive(16384, 16384, 100);
    ah_settle();
    ah_run_ms(99);
    TEST_ASSERT_EQUAL_INT(500, fake_motor[0].permille);
    ah_run_ms(1);
    TEST_ASSERT_EQUAL_INT(0, fake_motor[0].permille);
    TEST_ASSERT_TRUE(fake_motor[0].brake); /* default stop mode: brake */
    TEST_ASSERT_EQUAL_INT(CMD_EXPIRED, app_slot()->kind);
    TEST_ASSERT_EQUAL_INT(1, app_counters()->ttl_expiries);
    ah_run_ms(20);
    size_t n = ah_collect();
    const fw_reply_t *r = ah_find(n, CNP_MSG_TELEMETRY);
    TEST_ASSERT_NOT_NULL(r);
    cnp_telemetry_t t;
    cnp_telemetry_unpack(r->payload, r->len, &t);
    TEST_ASSERT_TRUE(t.flags & CNP_STATUS_FAILSAFE_STOPPED);
    TEST_ASSERT_FALSE(t.flags & CNP_STATUS_WAITING_FIRST_COMMAND);
    TEST_ASSERT_EQUAL_INT(0, t.left_pwm);
    TEST_ASSERT_EQUAL_INT(1, ah_status().ttl_expiries);
}

static void test_default_ttl_applies_for_zero(void)
{
    ah_drive(16384, 16384, 0);
    ah_settle();
    ah_run_ms(199);
    TEST_ASSERT_EQUAL_INT(500, fake_motor[0].permille);
    ah_run_ms(1);
    TEST_ASSERT_EQUAL_INT(0, fake_motor[0].permille);
}

static void test_raw_pwm_and_stop(void)
{
    cnp_raw_pwm_t m = {.left = 733, .right = -1000, .ttl_ms = 0};
    uint8_t p[CNP_RAW_PWM_LEN];
    ah_send(CNP_MSG_RAW_PWM, p, cnp_raw_pwm_pack(&m, p));
    ah_settle();
    TEST_ASSERT_EQUAL_INT(733, fake_motor[0].permille);
    TEST_ASSERT_EQUAL_INT(-1000, fake_motor[1].permille);
    TEST_ASSERT_TRUE(app_status_flags() & CNP_STATUS_RAW_PWM);
    m.left = 1001; /* out of range */
    ah_send(CNP_MSG_RAW_PWM, p, cnp_raw_pwm_pack(&m, p));
    ah_settle();
    TEST_ASSERT_EQUAL_INT(733, fake_motor[0].permille);
    TEST_ASSERT_EQUAL_INT(1, app_counters()->invalid_commands);
    ah_seq = 3; /* an older sequence: STOP still obeyed */
    ah_send(CNP_MSG_STOP, NULL, 0);
    ah_settle();
    TEST_ASSERT_EQUAL_INT(0, fake_motor[0].permille);
    TEST_ASSERT_EQUAL_INT(0, fake_motor[1].permille);
    TEST_ASSERT_EQUAL_INT(CMD_STOPPED, app_slot()->kind);
    TEST_ASSERT_EQUAL_INT(3, app_slot()->seq);
    ah_run_ms(1000); /* a stop is not a failsafe and does not expire */
    TEST_ASSERT_FALSE(app_status_flags() & CNP_STATUS_FAILSAFE_STOPPED);
    TEST_ASSERT_EQUAL_INT(0, app_counters()->ttl_expiries);
}

/* ---- telemetry ----------------------------------------------------------------------- */

static void test_telemetry_packing(void)
{
    ah_seq = 4242;
    ah_drive(-16384, 32767, 1000);
    ah_settle();
    fake_encoder[0] = -123456;
    fake_encoder[1] = 2000000000;
    ah_run_ms(20);
    size_t n = ah_collect();
    const fw_reply_t *r = ah_find(n, CNP_MSG_TELEMETRY);
    TEST_ASSERT_NOT_NULL(r);
    TEST_ASSERT_EQUAL_INT(CNP_TELEMETRY_LEN, r->len);
    cnp_telemetry_t t;
    TEST_ASSERT_TRUE(cnp_telemetry_unpack(r->payload, r->len, &t));
    TEST_ASSERT_EQUAL_INT(20, t.time_ms);
    TEST_ASSERT_EQUAL_INT(-123456, t.left_ticks);
    TEST_ASSERT_EQUAL_INT(2000000000, t.right_ticks);
    TEST_ASSERT_EQUAL_INT(-500, t.left_pwm);
    TEST_ASSERT_EQUAL_INT(1000, t.right_pwm);
    TEST_ASSERT_EQUAL_INT(4242, t.command_seq);
    TEST_ASSERT_EQUAL_INT(CNP_STATUS_CALIBRATION_DEFAULTS, t.flags); /* setUp set the config */
    /* the speed estimate: the counts jumped once, within the 40 ms window */
    TEST_ASSERT_EQUAL_INT(-INT16_MAX, t.left_speed_tps);
    /* byte layout is the protocol's: time_ms little-endian first */
    TEST_ASSERT_EQUAL_INT(20, r->payload[0]);
    TEST_ASSERT_EQUAL_INT(0, r->payload[1]);
}

static void test_telemetry_period_and_off(void)
{
    cnp_set_config_t c = {.telemetry_period_ms = 0, .default_ttl_ms = 200, .stop_mode = 0,
                          .encoder_mode = 0, .control_mode = 0, .ticks_per_rev = 20,
                          .max_speed_tps = 1000, .kp = 128, .ki = 256,
                          .max_ttl_ms = 500, .ramp_pwm_per_ms = 1000};
    uint8_t p[CNP_SET_CONFIG_LEN];
    ah_send(CNP_MSG_SET_CONFIG, p, cnp_set_config_pack(&c, p));
    ah_settle();
    ah_collect();
    ah_run_ms(500);
    TEST_ASSERT_EQUAL_INT(0, ah_collect());
    c.telemetry_period_ms = 50;
    ah_send(CNP_MSG_SET_CONFIG, p, cnp_set_config_pack(&c, p));
    ah_settle();
    ah_collect();
    /* drained every ms, like a UART that keeps up: one telemetry frame per 50 ms */
    unsigned frames = 0;
    for (int i = 0; i < 500; i++) {
        ah_run_ms(1);
        size_t n = ah_collect();
        for (size_t k = 0; k < n; k++) {
            frames += ah_replies[k].msg_id == CNP_MSG_TELEMETRY;
        }
    }
    TEST_ASSERT_EQUAL_INT(10, frames);
}

/* telemetry waits for a frame that is arriving, so the DRIVE behind it is not delayed, but
 * never longer than FW_TELEMETRY_DEFER_MS */
static void test_telemetry_defers_to_an_arriving_frame(void)
{
    ah_run_ms(19);
    ah_collect();
    uint8_t f[CNP_MAX_FRAME];
    cnp_drive_t m = {.left = 16384, .right = 16384, .ttl_ms = 0};
    uint8_t p[CNP_DRIVE_LEN];
    size_t n = cnp_frame_encode(CNP_MSG_DRIVE, ah_seq++, p, cnp_drive_pack(&m, p), f, sizeof f);
    fake_rx_push(f, 5); /* the first bytes of a DRIVE, then telemetry falls due */
    ah_run_ms(1);
    TEST_ASSERT_NULL(ah_find(ah_collect(), CNP_MSG_TELEMETRY));
    fake_rx_push(f + 5, n - 5); /* the rest: DRIVE first, telemetry right after */
    ah_settle();
    TEST_ASSERT_EQUAL_INT(500, fake_motor[0].permille);
    TEST_ASSERT_NOT_NULL(ah_find(ah_collect(), CNP_MSG_TELEMETRY));

    /* a frame that never ends (a stuck line) holds telemetry back by at most the limit */
    ah_run_ms(19);
    ah_collect();
    fake_rx_push(f, 5);
    ah_run_ms(FW_TELEMETRY_DEFER_MS);
    TEST_ASSERT_NULL(ah_find(ah_collect(), CNP_MSG_TELEMETRY));
    ah_run_ms(1);
    TEST_ASSERT_NOT_NULL(ah_find(ah_collect(), CNP_MSG_TELEMETRY));
}

/* ---- HELLO, errors, NACKs ------------------------------------------------------------ */

static void test_hello_reply_and_bad_version(void)
{
    fake_reset_cause = CNP_RESET_CAUSE_WATCHDOG;
    uint8_t v = 1;
    ah_send(CNP_MSG_HELLO, &v, 1);
    ah_settle();
    size_t n = ah_collect();
    const fw_reply_t *r = ah_find(n, CNP_MSG_HELLO_REPLY);
    TEST_ASSERT_NOT_NULL(r);
    cnp_hello_reply_t h;
    TEST_ASSERT_TRUE(cnp_hello_reply_unpack(r->payload, r->len, &h));
    TEST_ASSERT_EQUAL_INT(1, h.protocol_version);
    TEST_ASSERT_EQUAL_INT(FW_VERSION_MAJOR, h.fw_major);
    TEST_ASSERT_EQUAL_INT(CNP_RESET_CAUSE_WATCHDOG, h.reset_cause);
    TEST_ASSERT_TRUE(h.capabilities & CNP_CAPABILITY_RAW_PWM);
    TEST_ASSERT_TRUE(h.capabilities & CNP_CAPABILITY_EEPROM);

    v = 2;
    uint16_t seq = ah_seq;
    ah_send(CNP_MSG_HELLO, &v, 1);
    ah_settle();
    expect_nack(CNP_MSG_HELLO, seq, CNP_NACK_ERROR_UNSUPPORTED_VERSION);
}

static void test_hello_restarts_the_sequence(void)
{
    ah_seq = 30000;
    ah_drive(3277, 3277, 0);
    ah_settle();
    ah_seq = 5; /* the host restarted: a fresh HELLO lets its low numbers through */
    uint8_t v = 1;
    ah_send(CNP_MSG_HELLO, &v, 1);
    ah_drive(6554, 6554, 0);
    ah_settle();
    TEST_ASSERT_EQUAL_INT(200, fake_motor[0].permille);
}

static void test_unknown_and_bad_length_nacked(void)
{
    uint16_t seq = ah_seq;
    ah_send(0x3E, NULL, 0);
    ah_settle();
    expect_nack(0x3E, seq, CNP_NACK_ERROR_UNKNOWN_MESSAGE);
    seq = ah_seq;
    ah_send(CNP_MSG_TELEMETRY, NULL, 0); /* a firmware->host id sent to the firmware */
    ah_settle();
    expect_nack(CNP_MSG_TELEMETRY, seq, CNP_NACK_ERROR_UNKNOWN_MESSAGE);
    uint8_t junk[3] = {1, 2, 3};
    seq = ah_seq;
    ah_send(CNP_MSG_SET_CONFIG, junk, 3);
    ah_settle();
    expect_nack(CNP_MSG_SET_CONFIG, seq, CNP_NACK_ERROR_BAD_LENGTH);
    seq = ah_seq;
    ah_send(CNP_MSG_GET_STATUS, junk, 1);
    ah_settle();
    expect_nack(CNP_MSG_GET_STATUS, seq, CNP_NACK_ERROR_BAD_LENGTH);
    TEST_ASSERT_EQUAL_INT(4, app_counters()->invalid_commands);
}

static void test_corrupt_frames_counted(void)
{
    uint8_t f[CNP_MAX_FRAME];
    cnp_drive_t m = {.left = 16384, .right = 16384, .ttl_ms = 0};
    uint8_t p[CNP_DRIVE_LEN];
    size_t n = cnp_frame_encode(CNP_MSG_DRIVE, 7, p, cnp_drive_pack(&m, p), f, sizeof f);
    f[3] ^= 0x10; /* one flipped bit: CRC error, nothing applied */
    fake_rx_push(f, n);
    uint8_t garbage[80];
    memset(garbage, 0x11, sizeof garbage); /* longer than any frame */
    fake_rx_push(garbage, sizeof garbage);
    uint8_t zero = 0;
    fake_rx_push(&zero, 1);
    uint8_t truncated[] = {0x02, 0x01, 0x00}; /* one byte of body */
    fake_rx_push(truncated, sizeof truncated);
    ah_settle();
    TEST_ASSERT_EQUAL_INT(0, fake_motor[0].permille);
    cnp_status_t s = ah_status();
    TEST_ASSERT_EQUAL_INT(1, s.crc_errors);
    TEST_ASSERT_EQUAL_INT(2, s.framing_errors);
    /* the stream resynchronises: the next good frame works */
    ah_drive(16384, 16384, 0);
    ah_settle();
    TEST_ASSERT_EQUAL_INT(500, fake_motor[0].permille);
}

/* a noisy line: 200 000 random bytes (zeros included, so many would-be frames end) never
 * move a motor, never crash (ASan/UBSan), and the next good frame still works */
static void test_random_bytes_never_move_the_motors(void)
{
    uint32_t x = 0x12345678u;
    for (int chunk = 0; chunk < 200; chunk++) {
        uint8_t noise[1000];
        for (size_t i = 0; i < sizeof noise; i++) {
            x = x * 1664525u + 1013904223u;
            noise[i] = (x >> 24) < 24 ? 0 : (uint8_t)(x >> 16);
        }
        fake_rx_push(noise, sizeof noise);
        ah_settle();
        ah_run_ms(1);
        ah_collect();
        TEST_ASSERT_EQUAL_INT(0, fake_motor[0].permille);
        TEST_ASSERT_EQUAL_INT(0, fake_motor[1].permille);
    }
    TEST_ASSERT_EQUAL_INT(CMD_WAITING, app_slot()->kind);
    const app_counters_t *c = app_counters();
    TEST_ASSERT_TRUE(c->crc_errors + c->framing_errors > 1000);
    uint8_t zero = 0;
    fake_rx_push(&zero, 1); /* end whatever partial frame the noise left */
    ah_drive(16384, 16384, 0);
    ah_settle();
    TEST_ASSERT_EQUAL_INT(500, fake_motor[0].permille);
}

/* ---- configuration and calibration over the link ------------------------------------- */

static void test_set_config_refuses_out_of_range_whole(void)
{
    cnp_set_config_t c = {.telemetry_period_ms = 5, /* below 10 */
                          .default_ttl_ms = 300, .stop_mode = 0, .encoder_mode = 1,
                          .control_mode = 0, .ticks_per_rev = 20, .max_speed_tps = 1000,
                          .kp = 1, .ki = 1, .max_ttl_ms = 500, .ramp_pwm_per_ms = 1000};
    uint8_t p[CNP_SET_CONFIG_LEN];
    uint16_t seq = ah_seq;
    ah_send(CNP_MSG_SET_CONFIG, p, cnp_set_config_pack(&c, p));
    ah_settle();
    expect_nack(CNP_MSG_SET_CONFIG, seq, CNP_NACK_ERROR_OUT_OF_RANGE);
    TEST_ASSERT_EQUAL_INT(200, app_settings()->config.default_ttl_ms); /* nothing changed */
    TEST_ASSERT_EQUAL_INT(0, app_settings()->config.encoder_mode);

    c.telemetry_period_ms = 100;
    seq = ah_seq;
    ah_send(CNP_MSG_SET_CONFIG, p, cnp_set_config_pack(&c, p));
    ah_settle();
    expect_ack(CNP_MSG_SET_CONFIG, seq);
    TEST_ASSERT_EQUAL_INT(300, app_settings()->config.default_ttl_ms);
    TEST_ASSERT_EQUAL_INT(1, fake_encoder_mode);
    TEST_ASSERT_FALSE(app_status_flags() & CNP_STATUS_CONFIG_DEFAULTS);

    ah_send(CNP_MSG_GET_CONFIG, NULL, 0);
    ah_settle();
    size_t n = ah_collect();
    const fw_reply_t *r = ah_find(n, CNP_MSG_CONFIG);
    TEST_ASSERT_NOT_NULL(r);
    cnp_config_t got;
    TEST_ASSERT_TRUE(cnp_config_unpack(r->payload, r->len, &got));
    TEST_ASSERT_EQUAL_INT(100, got.telemetry_period_ms);
    TEST_ASSERT_EQUAL_INT(1, got.encoder_mode);
}

static void set_branch(uint8_t branch, int32_t c0, int32_t c1, uint16_t deadband)
{
    cnp_set_calibration_t m = {.branch = branch, .c0 = c0, .c1 = c1, .c2 = 0, .c3 = 0,
                               .deadband_pwm = deadband};
    uint8_t p[CNP_SET_CALIBRATION_LEN];
    ah_send(CNP_MSG_SET_CALIBRATION, p, cnp_set_calibration_pack(&m, p));
}

/* The calibration of a DRIVE is worked out while the end of its frame arrives: a frame that
 * then fails its CRC, or ends early, moves nothing, and a change of calibration is in use
 * at once even for the ratios worked out under the old one. */
static void test_look_ahead_changes_nothing_it_should_not(void)
{
    ah_drive(8192, 8192, 0);
    ah_settle();
    TEST_ASSERT_EQUAL_INT(250, fake_motor[0].permille);

    uint8_t f[CNP_MAX_FRAME];
    cnp_drive_t m = {.left = 32767, .right = 32767, .ttl_ms = 0};
    uint8_t p[CNP_DRIVE_LEN];
    size_t n = cnp_frame_encode(CNP_MSG_DRIVE, ah_seq++, p, cnp_drive_pack(&m, p), f, sizeof f);
    f[n - 2] ^= 0x01; /* the CRC's high byte: the ratios decode, the check fails */
    fake_rx_push(f, n);
    n = cnp_frame_encode(CNP_MSG_DRIVE, ah_seq++, p, cnp_drive_pack(&m, p), f, sizeof f);
    f[n - 3] = 0; /* ends before its CRC is complete */
    fake_rx_push(f, n - 2);
    uint8_t zero = 0;
    fake_rx_push(&zero, 1);
    ah_settle();
    TEST_ASSERT_EQUAL_INT(250, fake_motor[0].permille);
    TEST_ASSERT_EQUAL_INT(250, fake_motor[1].permille);
    TEST_ASSERT_EQUAL_INT(8192, app_slot()->left);
    cnp_status_t st = ah_status();
    TEST_ASSERT_EQUAL_INT(2, st.crc_errors + st.framing_errors);

    ah_drive(8192, 8192, 0); /* the same ratios as in force, worked out ahead again */
    ah_settle();
    set_branch(0, 100 << 16, 800 << 16, 0); /* left forward: 100 + 800 u */
    ah_settle();
    TEST_ASSERT_EQUAL_INT(300, fake_motor[0].permille); /* the new calibration, at once */
    TEST_ASSERT_EQUAL_INT(250, fake_motor[1].permille);
    ah_drive(8192, 8192, 0);
    ah_settle();
    TEST_ASSERT_EQUAL_INT(300, fake_motor[0].permille);
}

static void test_calibration_set_get_save_reboot(void)
{
    uint16_t seq = ah_seq;
    set_branch(2, 100 << 16, 800 << 16, 120); /* right forward */
    ah_settle();
    expect_ack(CNP_MSG_SET_CALIBRATION, seq);
    seq = ah_seq;
    set_branch(4, 0, 0, 0); /* no such branch */
    ah_settle();
    expect_nack(CNP_MSG_SET_CALIBRATION, seq, CNP_NACK_ERROR_OUT_OF_RANGE);
    seq = ah_seq;
    set_branch(1, 0, 0, 1001); /* dead band beyond full PWM */
    ah_settle();
    expect_nack(CNP_MSG_SET_CALIBRATION, seq, CNP_NACK_ERROR_OUT_OF_RANGE);

    /* in use at once: right forward at u = 0.5 is 100 + 400 = 500, small u gets the edge */
    ah_drive(16384, 16384, 0);
    ah_settle();
    TEST_ASSERT_EQUAL_INT(500, fake_motor[1].permille);
    ah_drive(200, 200, 0);
    ah_settle();
    TEST_ASSERT_EQUAL_INT(120, fake_motor[1].permille);
    TEST_ASSERT_EQUAL_INT(6, fake_motor[0].permille); /* left: defaults, no dead band */

    uint8_t b = 2;
    ah_send(CNP_MSG_GET_CALIBRATION, &b, 1);
    ah_settle();
    size_t n = ah_collect();
    const fw_reply_t *r = ah_find(n, CNP_MSG_CALIBRATION);
    TEST_ASSERT_NOT_NULL(r);
    cnp_calibration_t cal;
    TEST_ASSERT_TRUE(cnp_calibration_unpack(r->payload, r->len, &cal));
    TEST_ASSERT_EQUAL_INT(100 << 16, cal.c0);
    TEST_ASSERT_EQUAL_INT(800 << 16, cal.c1);
    TEST_ASSERT_EQUAL_INT(120, cal.deadband_pwm);

    /* SAVE: acknowledged only once the EEPROM holds it */
    fake_eeprom_busy_polls = 3;
    seq = ah_seq;
    ah_send(CNP_MSG_SAVE_CALIBRATION, NULL, 0);
    ah_settle();
    TEST_ASSERT_NULL(ah_find(ah_collect(), CNP_MSG_ACK));
    uint16_t busy_seq = ah_seq;
    ah_send(CNP_MSG_SAVE_CALIBRATION, NULL, 0);
    ah_settle();
    expect_nack(CNP_MSG_SAVE_CALIBRATION, busy_seq, CNP_NACK_ERROR_BUSY);
    bool acked = false;
    for (int i = 0; i < 2000 && !acked; i++) {
        ah_run_ms(1);
        n = ah_collect();
        const fw_reply_t *a = ah_find(n, CNP_MSG_ACK);
        if (a) {
            cnp_ack_t m;
            cnp_ack_unpack(a->payload, a->len, &m);
            TEST_ASSERT_EQUAL_INT(CNP_MSG_SAVE_CALIBRATION, m.msg_id);
            TEST_ASSERT_EQUAL_INT(seq, m.seq);
            acked = true;
        }
    }
    TEST_ASSERT_TRUE(acked);
    TEST_ASSERT_FALSE(app_status_flags() & CNP_STATUS_CALIBRATION_DEFAULTS);

    /* reboot: restored from EEPROM, not defaults; the reset counter moved on */
    fake_board_reset(true);
    app_init();
    TEST_ASSERT_FALSE(app_status_flags() & CNP_STATUS_CALIBRATION_DEFAULTS);
    TEST_ASSERT_FALSE(app_status_flags() & CNP_STATUS_CONFIG_DEFAULTS);
    TEST_ASSERT_EQUAL_INT(120, app_settings()->calib[2].deadband_pwm);
    TEST_ASSERT_EQUAL_INT(2, app_settings()->resets);
    TEST_ASSERT_EQUAL_INT(2, ah_status().resets);
}

static void test_save_failure_nacked(void)
{
    ah_run_ms(50); /* let the boot counter write finish */
    ah_collect();
    fake_eeprom_stuck_addr = 30;
    uint16_t seq = ah_seq;
    ah_send(CNP_MSG_SAVE_CALIBRATION, NULL, 0);
    ah_settle();
    bool nacked = false;
    for (int i = 0; i < 2000 && !nacked; i++) {
        ah_run_ms(1);
        size_t n = ah_collect();
        const fw_reply_t *r = ah_find(n, CNP_MSG_NACK);
        if (r) {
            cnp_nack_t m;
            cnp_nack_unpack(r->payload, r->len, &m);
            TEST_ASSERT_EQUAL_INT(seq, m.seq);
            TEST_ASSERT_EQUAL_INT(CNP_NACK_ERROR_EEPROM_WRITE_FAILED, m.error);
            nacked = true;
        }
    }
    TEST_ASSERT_TRUE(nacked);
}

/* closed loop: a simulated wheel that turns at 2 ticks/s per permille; the PI brings the
 * measured speed to ratio * max_speed_tps even though the calibration is off by a lot */
static void test_closed_loop_reaches_target_speed(void)
{
    cnp_set_config_t c = {.telemetry_period_ms = 0, .default_ttl_ms = 2000, .stop_mode = 1,
                          .encoder_mode = 0, .control_mode = 1, .ticks_per_rev = 20,
                          .max_speed_tps = 1000, .kp = 64, .ki = 256, .max_ttl_ms = 2000, .ramp_pwm_per_ms = 1000};
    uint8_t p[CNP_SET_CONFIG_LEN];
    ah_send(CNP_MSG_SET_CONFIG, p, cnp_set_config_pack(&c, p));
    ah_settle();
    ah_drive(16384, 16384, 0); /* target 500 ticks/s; identity calibration gives 500 permille */
    ah_settle();
    int64_t acc[2] = {0, 0};
    for (int ms = 0; ms < 3000; ms++) {
        for (int m = 0; m < 2; m++) {
            /* ticks per ms = 2 * pwm / 1000 (left) and 1 * pwm / 1000 (right, a weaker motor) */
            acc[m] += (int64_t)fake_motor[m].permille * (m == 0 ? 2 : 1);
            fake_encoder[m] = (int32_t)(acc[m] / 1000);
        }
        if (ms % 1000 == 999) {
            ah_drive(16384, 16384, 0); /* keep the command alive */
        }
        ah_run_ms(1);
    }
    const control_t *ctl = app_control();
    TEST_ASSERT_INT_WITHIN(25, 500, ctl->speed[0].tps);
    TEST_ASSERT_INT_WITHIN(25, 500, ctl->speed[1].tps);
    TEST_ASSERT_INT_WITHIN(20, 250, fake_motor[0].permille);
    TEST_ASSERT_INT_WITHIN(30, 500, fake_motor[1].permille);
    TEST_ASSERT_TRUE(app_status_flags() & CNP_STATUS_CLOSED_LOOP);
}

/* ---- the shared protocol vectors through the firmware -------------------------------- */

static void test_stream_vectors(void)
{
    for (size_t i = 0; i < sizeof vec_streams / sizeof vec_streams[0]; i++) {
        const vec_stream_t *v = &vec_streams[i];
        fake_board_reset(false);
        app_init();
        ah_collect();
        fake_rx_push(v->bytes, v->len);
        ah_settle();
        const app_counters_t *c = app_counters();
        /* the firmware counts every verdict of the frame layer and the message layer */
        if (c->crc_errors != v->count[VEC_CRC]) {
            FW_FAIL("stream %s: crc_errors %u, want %u", v->name, c->crc_errors, v->count[VEC_CRC]);
        }
        unsigned framing = v->count[VEC_OVERSIZE] + v->count[VEC_COBS] + v->count[VEC_TRUNCATED];
        if (c->framing_errors != framing) {
            FW_FAIL("stream %s: framing_errors %u, want %u", v->name, c->framing_errors, framing);
        }
        /* version, unknown id and bad length are refused (a bad-length DRIVE silently, the rest
         * with a NACK), and so is a good frame with a firmware->host id */
        unsigned refused = v->count[VEC_VERSION] + v->count[VEC_UNKNOWN_ID] +
                           v->count[VEC_BAD_LENGTH] + v->count[VEC_FW_TO_HOST_FRAME];
        if (c->invalid_commands != refused) {
            FW_FAIL("stream %s: invalid_commands %u, want %u", v->name, c->invalid_commands, refused);
        }
    }
}

static void test_message_vectors(void)
{
    for (size_t i = 0; i < sizeof vec_messages / sizeof vec_messages[0]; i++) {
        const vec_message_t *v = &vec_messages[i];
        fake_board_reset(false);
        app_init();
        ah_collect();
        fake_rx_push(v->frame, v->len);
        ah_settle();
        const app_counters_t *c = app_counters();
        TEST_ASSERT_EQUAL_INT(0, c->crc_errors + c->framing_errors);
        bool refused = c->invalid_commands > 0;
        /* a HELLO with another version is a good frame but refused; so is every invalid one */
        bool want_refused = !v->valid || (strcmp(v->message, "HELLO") == 0 &&
                                          v->protocol_version != CNP_PROTOCOL_VERSION);
        if (refused != want_refused) {
            FW_FAIL("message %s (%s): refused %d, want %d", v->name, v->message, refused, want_refused);
        }
        if (v->valid && (strcmp(v->message, "DRIVE") == 0 || strcmp(v->message, "RAW_PWM") == 0)) {
            TEST_ASSERT_EQUAL_INT(v->left, app_slot()->left);
            TEST_ASSERT_EQUAL_INT(v->right, app_slot()->right);
            TEST_ASSERT_EQUAL_INT(v->seq, app_slot()->seq);
        }
    }
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_boot_motors_off_and_telemetry_says_waiting);
    RUN_TEST(test_drive_applied_before_any_tick);
    RUN_TEST(test_stale_and_invalid_drives_dropped_and_counted);
    RUN_TEST(test_sequence_wrap_through_the_link);
    RUN_TEST(test_ttl_failsafe_stops_and_reports);
    RUN_TEST(test_default_ttl_applies_for_zero);
    RUN_TEST(test_raw_pwm_and_stop);
    RUN_TEST(test_telemetry_packing);
    RUN_TEST(test_telemetry_period_and_off);
    RUN_TEST(test_telemetry_defers_to_an_arriving_frame);
    RUN_TEST(test_hello_reply_and_bad_version);
    RUN_TEST(test_hello_restarts_the_sequence);
    RUN_TEST(test_unknown_and_bad_length_nacked);
    RUN_TEST(test_corrupt_frames_counted);
    RUN_TEST(test_random_bytes_never_move_the_motors);
    RUN_TEST(test_set_config_refuses_out_of_range_whole);
    RUN_TEST(test_look_ahead_changes_nothing_it_should_not);
    RUN_TEST(test_calibration_set_get_save_reboot);
    RUN_TEST(test_save_failure_nacked);
    RUN_TEST(test_closed_loop_reaches_target_speed);
    RUN_TEST(test_stream_vectors);
    RUN_TEST(test_message_vectors);
    return UNITY_END();
}
