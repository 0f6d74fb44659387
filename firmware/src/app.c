/* app.c: frame dispatch, the 1 kHz control tick, telemetry and STATUS. The receive path is
 * drained between every other piece of work so a DRIVE reaches the PWM registers quickly. */
#include "app.h"

#include "board.h"
#include "counters.h"
#include "fw_config.h"
#include "proto/cnp_frame.h"
#include "txq.h"

#define CAPABILITIES                                                                         \
    (CNP_CAPABILITY_RAW_PWM | CNP_CAPABILITY_QUADRATURE | CNP_CAPABILITY_CLOSED_LOOP |         \
     CNP_CAPABILITY_EEPROM | (CURLNAV_DRIVER == CURLNAV_DRIVER_TB6612 ? CNP_CAPABILITY_TB6612 : 0))

_Static_assert(BOARD_RESET_UNKNOWN == CNP_RESET_CAUSE_UNKNOWN, "board and protocol agree");

static cnp_decoder_t decoder;
static cmdslot_t slot;
static settings_t settings;
static control_t control;
static app_counters_t counters;

static uint16_t tx_seq;
static uint32_t last_ms;
static uint16_t passes_since_tick; /* main-loop passes since the millisecond clock moved */
static uint32_t next_speed_ms;
static uint32_t next_telemetry_ms;
static uint16_t save_seq; /* sequence of the SAVE_CALIBRATION awaiting its ACK */
static bool telemetry_due;
static uint32_t telemetry_due_ms;

/* ---- replies ------------------------------------------------------------------------- */

static void send(uint8_t msg_id, const uint8_t *payload, uint8_t len)
{
    uint8_t frame[CNP_MAX_FRAME];
    size_t n = cnp_frame_encode(msg_id, tx_seq++, payload, len, frame, sizeof frame);
    if (n != 0) {
        txq_put_frame(frame, (uint8_t)n);
    }
}

static void send_ack(uint8_t msg_id, uint16_t seq)
{
    cnp_ack_t m = {.msg_id = msg_id, .seq = seq};
    uint8_t p[CNP_ACK_LEN];
    send(CNP_MSG_ACK, p, cnp_ack_pack(&m, p));
}

static void send_nack(uint8_t msg_id, uint16_t seq, uint8_t error)
{
    cnp_nack_t m = {.msg_id = msg_id, .seq = seq, .error = error};
    uint8_t p[CNP_NACK_LEN];
    send(CNP_MSG_NACK, p, cnp_nack_pack(&m, p));
}

/* A refused configuration command: counted, and answered with the reason. */
static void refuse(uint8_t msg_id, uint16_t seq, uint8_t error)
{
    counter_bump(&counters.invalid_commands);
    send_nack(msg_id, seq, error);
}

uint16_t app_status_flags(void)
{
    uint16_t f = 0;
    if (slot.kind == CMD_EXPIRED) {
        f |= CNP_STATUS_FAILSAFE_STOPPED;
    }
    if (settings.calib_defaults) {
        f |= CNP_STATUS_CALIBRATION_DEFAULTS;
    }
    if (settings.config_defaults) {
        f |= CNP_STATUS_CONFIG_DEFAULTS;
    }
    if (slot.kind == CMD_WAITING) {
        f |= CNP_STATUS_WAITING_FIRST_COMMAND;
    }
    if (slot.kind == CMD_RAW_PWM) {
        f |= CNP_STATUS_RAW_PWM;
    }
    if (settings.config.control_mode == CNP_CONTROL_MODE_CLOSED_LOOP) {
        f |= CNP_STATUS_CLOSED_LOOP;
    }
    if (control.runaway) {
        f |= CNP_STATUS_RUNAWAY;
    }
    return f;
}

static void send_telemetry(uint32_t now)
{
    cnp_telemetry_t t = {
        .time_ms = now,
        .left_ticks = control_count(&settings, BOARD_MOTOR_LEFT),
        .right_ticks = control_count(&settings, BOARD_MOTOR_RIGHT),
        .left_speed_tps = control.speed[BOARD_MOTOR_LEFT].tps,
        .right_speed_tps = control.speed[BOARD_MOTOR_RIGHT].tps,
        .left_pwm = control.applied[BOARD_MOTOR_LEFT],
        .right_pwm = control.applied[BOARD_MOTOR_RIGHT],
        .command_seq = slot.seq,
        .flags = app_status_flags(),
    };
    uint8_t p[CNP_TELEMETRY_LEN];
    uint8_t len = cnp_telemetry_pack(&t, p);
    uint8_t *out = txq_telemetry_begin();
    size_t n = cnp_frame_encode(CNP_MSG_TELEMETRY, tx_seq++, p, len, out, TXQ_TELEMETRY_MAX);
    txq_telemetry_commit((uint8_t)n);
}

static void send_status(void)
{
    cnp_status_t m = {
        .crc_errors = counters.crc_errors,
        .framing_errors = counters.framing_errors,
        .rx_overruns = board_uart_rx_overruns(),
        .stale_drives_dropped = counters.stale_drives_dropped,
        .invalid_commands = counters.invalid_commands,
        .ttl_expiries = counters.ttl_expiries,
        .tx_dropped = txq_dropped(),
        .reset_cause = board_reset_cause(),
        .resets = settings.resets,
        .ttl_clamped = counters.ttl_clamped,
        .runaway_faults = counters.runaway_faults,
        .fault_refused = counters.fault_refused,
        .brown_out_mv = board_bod_mv(),
        .left_edge_glitches = board_encoder_glitches(BOARD_MOTOR_LEFT),
        .right_edge_glitches = board_encoder_glitches(BOARD_MOTOR_RIGHT),
    };
    uint8_t p[CNP_STATUS_LEN];
    send(CNP_MSG_STATUS, p, cnp_status_pack(&m, p));
}

static void send_calibration(uint8_t branch)
{
    const calib_branch_t *b = &settings.calib[branch];
    cnp_calibration_t m = {
        .branch = branch, .c0 = b->c[0], .c1 = b->c[1], .c2 = b->c[2], .c3 = b->c[3],
        .deadband_pwm = b->deadband_pwm,
    };
    uint8_t p[CNP_CALIBRATION_LEN];
    send(CNP_MSG_CALIBRATION, p, cnp_calibration_pack(&m, p));
}

/* ---- commands ------------------------------------------------------------------------ */

static void on_motion(uint8_t id, uint16_t seq, const uint8_t *p, uint8_t len)
{
    int16_t left, right;
    uint16_t ttl;
    cmd_kind_t kind;
    if (id == CNP_MSG_DRIVE) {
        cnp_drive_t m;
        if (!cnp_drive_unpack(p, len, &m) || !cnp_drive_valid(&m)) {
            counter_bump(&counters.invalid_commands);
            return;
        }
        kind = CMD_DRIVE;
        left = m.left;
        right = m.right;
        ttl = m.ttl_ms;
    } else {
        cnp_raw_pwm_t m;
        if (!cnp_raw_pwm_unpack(p, len, &m) || !cnp_raw_pwm_valid(&m)) {
            counter_bump(&counters.invalid_commands);
            return;
        }
        kind = CMD_RAW_PWM;
        left = m.left;
        right = m.right;
        ttl = m.ttl_ms;
    }
    if (control.runaway) {
        counter_bump(&counters.fault_refused); /* motors stay off until STOP or HELLO */
        return;
    }
    /* the ceiling: one frame from a host that then dies must not run the motors for long */
    bool clamped = ttl > settings.config.max_ttl_ms;
    if (clamped) {
        ttl = settings.config.max_ttl_ms;
    }
    if (!cmdslot_offer(&slot, kind, seq, left, right, ttl, settings.config.default_ttl_ms,
                       board_millis())) {
        counter_bump(&counters.stale_drives_dropped);
        return;
    }
    control_apply(&control, &slot, &settings);
    if (clamped) {
        counter_bump(&counters.ttl_clamped);
    }
}

static void on_set_config(uint16_t seq, const uint8_t *p, uint8_t len)
{
    cnp_set_config_t m;
    if (!cnp_set_config_unpack(p, len, &m)) {
        refuse(CNP_MSG_SET_CONFIG, seq, CNP_NACK_ERROR_BAD_LENGTH);
        return;
    }
    if (!cnp_set_config_valid(&m) || m.default_ttl_ms > m.max_ttl_ms) {
        refuse(CNP_MSG_SET_CONFIG, seq, CNP_NACK_ERROR_OUT_OF_RANGE);
        return;
    }
    cnp_config_t *c = &settings.config;
    bool period_changed = m.telemetry_period_ms != c->telemetry_period_ms;
    bool counts_changed = m.encoder_mode != c->encoder_mode || m.encoder_polarity != c->encoder_polarity;
    if (m.control_mode != c->control_mode) {
        control_reset(&control);
    }
    c->telemetry_period_ms = m.telemetry_period_ms;
    c->default_ttl_ms = m.default_ttl_ms;
    c->stop_mode = m.stop_mode;
    c->encoder_mode = m.encoder_mode;
    c->control_mode = m.control_mode;
    c->ticks_per_rev = m.ticks_per_rev;
    c->max_speed_tps = m.max_speed_tps;
    c->kp = m.kp;
    c->ki = m.ki;
    c->max_ttl_ms = m.max_ttl_ms;
    c->encoder_polarity = m.encoder_polarity;
    c->ramp_pwm_per_ms = m.ramp_pwm_per_ms;
    c->min_edge_us = m.min_edge_us;
    settings.config_defaults = false;
    board_encoder_quadrature(c->encoder_mode == CNP_ENCODER_MODE_QUADRATURE);
    board_encoder_filter(c->min_edge_us);
    if (counts_changed) {
        control_reseed(&control, &settings); /* no speed spike from the old sign */
    }
    if (period_changed) {
        telemetry_due = false;
        next_telemetry_ms = last_ms + c->telemetry_period_ms;
    }
    control_apply(&control, &slot, &settings);
    send_ack(CNP_MSG_SET_CONFIG, seq);
}

static void on_set_calibration(uint16_t seq, const uint8_t *p, uint8_t len)
{
    cnp_set_calibration_t m;
    if (!cnp_set_calibration_unpack(p, len, &m)) {
        refuse(CNP_MSG_SET_CALIBRATION, seq, CNP_NACK_ERROR_BAD_LENGTH);
        return;
    }
    if (!cnp_set_calibration_valid(&m)) {
        refuse(CNP_MSG_SET_CALIBRATION, seq, CNP_NACK_ERROR_OUT_OF_RANGE);
        return;
    }
    calib_branch_t *b = &settings.calib[m.branch];
    b->c[0] = m.c0;
    b->c[1] = m.c1;
    b->c[2] = m.c2;
    b->c[3] = m.c3;
    b->deadband_pwm = m.deadband_pwm;
    settings.calib_defaults = false;
    control_forget(&control);
    control_apply(&control, &slot, &settings);
    send_ack(CNP_MSG_SET_CALIBRATION, seq);
}

/* Not inlined into the receive loop: its many live registers would make every pass of the
 * main loop save and restore them, frame or not, and the pass length is what a DRIVE's last
 * byte may have to wait for. */
static __attribute__((noinline)) void on_frame(uint8_t id, uint16_t seq, const uint8_t *p,
                                               uint8_t len)
{
    switch (id) {
    case CNP_MSG_DRIVE:
    case CNP_MSG_RAW_PWM:
        on_motion(id, seq, p, len);
        return;
    case CNP_MSG_STOP:
        if (len != CNP_STOP_LEN) {
            counter_bump(&counters.invalid_commands);
            return;
        }
        cmdslot_stop(&slot, seq);
        control_clear_fault(&control);
        control_apply(&control, &slot, &settings);
        return;
    case CNP_MSG_HELLO: {
        cnp_hello_t m;
        if (!cnp_hello_unpack(p, len, &m)) {
            refuse(id, seq, CNP_NACK_ERROR_BAD_LENGTH);
            return;
        }
        if (m.protocol_version != CNP_PROTOCOL_VERSION) {
            refuse(id, seq, CNP_NACK_ERROR_UNSUPPORTED_VERSION);
            return;
        }
        cmdslot_resync(&slot); /* a new session may start its sequence anywhere */
        control_clear_fault(&control);
        cnp_hello_reply_t r = {
            .protocol_version = CNP_PROTOCOL_VERSION,
            .fw_major = FW_VERSION_MAJOR,
            .fw_minor = FW_VERSION_MINOR,
            .fw_patch = FW_VERSION_PATCH,
            .build_id = FW_BUILD_ID,
            .capabilities = CAPABILITIES,
            .reset_cause = board_reset_cause(),
        };
        uint8_t out[CNP_HELLO_REPLY_LEN];
        send(CNP_MSG_HELLO_REPLY, out, cnp_hello_reply_pack(&r, out));
        return;
    }
    case CNP_MSG_SET_CALIBRATION:
        on_set_calibration(seq, p, len);
        return;
    case CNP_MSG_GET_CALIBRATION: {
        cnp_get_calibration_t m;
        if (!cnp_get_calibration_unpack(p, len, &m)) {
            refuse(id, seq, CNP_NACK_ERROR_BAD_LENGTH);
        } else if (!cnp_get_calibration_valid(&m)) {
            refuse(id, seq, CNP_NACK_ERROR_OUT_OF_RANGE);
        } else {
            send_calibration(m.branch);
        }
        return;
    }
    case CNP_MSG_SAVE_CALIBRATION:
        if (len != CNP_SAVE_CALIBRATION_LEN) {
            refuse(id, seq, CNP_NACK_ERROR_BAD_LENGTH);
        } else if (!settings_save_start(&settings)) {
            refuse(id, seq, CNP_NACK_ERROR_BUSY);
        } else {
            save_seq = seq; /* ACK or NACK once the EEPROM is written and read back */
        }
        return;
    case CNP_MSG_SET_CONFIG:
        on_set_config(seq, p, len);
        return;
    case CNP_MSG_GET_CONFIG:
    case CNP_MSG_GET_STATUS:
        if (len != 0) {
            refuse(id, seq, CNP_NACK_ERROR_BAD_LENGTH);
        } else if (id == CNP_MSG_GET_STATUS) {
            send_status();
        } else {
            uint8_t out[CNP_CONFIG_LEN];
            send(CNP_MSG_CONFIG, out, cnp_config_pack(&settings.config, out));
        }
        return;
    default:
        /* firmware->host ids and undefined ids alike */
        refuse(id, seq, CNP_NACK_ERROR_UNKNOWN_MESSAGE);
        return;
    }
}

/* Once a DRIVE's ratios are in (header + left + right: 8 body bytes), their calibration is
 * worked out while the ttl, the CRC and the delimiter arrive (at least 5 bytes, about 7000
 * cycles at 115200 baud), so the delimiter finds it done. A frame that then fails a check
 * only wasted the work: control_apply uses it only for the command in force. */
static __attribute__((noinline)) void look_ahead(void)
{
    const uint8_t *b;
    if (cnp_decoder_partial(&decoder, &b) != CNP_HEADER_LEN + 4 || b[0] != CNP_PROTOCOL_VERSION ||
        b[1] != CNP_MSG_DRIVE) {
        return;
    }
    /* DRIVE payload: left, right (i16, little-endian), ttl_ms */
    int16_t left = (int16_t)(uint16_t)(b[4] | (uint16_t)b[5] << 8);
    int16_t right = (int16_t)(uint16_t)(b[6] | (uint16_t)b[7] << 8);
    control_prepare(&control, &settings, left, right);
}

/* One call per received byte: the loop that drains the ring stays light (see on_frame). */
static __attribute__((noinline)) void on_byte(uint8_t byte)
{
    switch (cnp_decoder_feed(&decoder, byte)) {
    case CNP_DEC_NONE:
        look_ahead();
        return;
    case CNP_DEC_FRAME:
        on_frame(decoder.msg_id, decoder.seq, decoder.payload, decoder.payload_len);
        return;
    case CNP_DEC_ERR_CRC:
        counter_bump(&counters.crc_errors);
        return;
    case CNP_DEC_ERR_VERSION:
        refuse(decoder.msg_id, decoder.seq, CNP_NACK_ERROR_UNSUPPORTED_VERSION);
        return;
    case CNP_DEC_ERR_OVERSIZE:
    case CNP_DEC_ERR_COBS:
    case CNP_DEC_ERR_TRUNCATED:
    default:
        counter_bump(&counters.framing_errors);
        return;
    }
}

/* Most bytes of a frame are data bytes inside a COBS run: they are decoded here, inline, and
 * only code bytes and the delimiter take the call. At 1 Mbaud a byte arrives every 160 cycles,
 * and a receive path slower than that falls further behind with every byte of a frame, so at
 * its delimiter a DRIVE would still wait for the bytes before it. */
static void service_rx(void)
{
    uint8_t b;
    while (board_uart_getc(&b)) {
        if (!cnp_decoder_feed_data(&decoder, b)) {
            on_byte(b);
        } else if (decoder.body_len == CNP_HEADER_LEN + 4) {
            look_ahead();
        }
    }
}

/* ---- the loop ------------------------------------------------------------------------ */

void app_init(void)
{
    board_init();
    txq_init();
    cnp_decoder_init(&decoder);
    settings_load(&settings);
    board_encoder_quadrature(settings.config.encoder_mode == CNP_ENCODER_MODE_QUADRATURE);
    board_encoder_filter(settings.config.min_edge_us);
    cmdslot_init(&slot);
    control_init(&control);
    control_reseed(&control, &settings); /* the counts with the stored polarity */
    control_apply(&control, &slot, &settings); /* motors off until the first command */
    counters = (app_counters_t){0};
    tx_seq = 0;
    passes_since_tick = 0;
    last_ms = board_millis();
    next_speed_ms = last_ms + FW_SPEED_STEP_MS;
    next_telemetry_ms = last_ms + settings.config.telemetry_period_ms;
    telemetry_due = false;
}

/* a is at or after b on the wrapping millisecond clock */
static bool due(uint32_t now, uint32_t at)
{
    return (int32_t)(now - at) >= 0;
}

static __attribute__((noinline)) void telemetry_now(uint32_t now)
{
    telemetry_due = false;
    send_telemetry(now);
    service_rx();
}

/* Encoding a telemetry frame takes about 2000 cycles that the receive path cannot preempt.
 * While a frame is arriving it waits (at most FW_TELEMETRY_DEFER_MS), so that a DRIVE whose
 * last byte lands meanwhile is not held up behind it. The tests are inline and the encoding
 * is not, so that a pass of the main loop with nothing due stays short. */
static inline void service_telemetry(uint32_t now)
{
    if (!telemetry_due) {
        return;
    }
    if (decoder.len != 0 && !due(now, telemetry_due_ms + FW_TELEMETRY_DEFER_MS)) {
        return;
    }
    telemetry_now(now);
}

void app_poll(void)
{
    /* fed once a pass (the virtual UNO counts passes by it), but only while the tick runs */
    if (passes_since_tick < FW_TICK_STALL_PASSES) {
        passes_since_tick++;
        board_watchdog_kick();
    }
    service_rx();

    uint32_t now = board_millis();
    service_telemetry(now);
    if (now == last_ms) {
        return;
    }
    last_ms = now;
    passes_since_tick = 0;

    if (cmdslot_tick(&slot, now)) {
        counter_bump(&counters.ttl_expiries);
        control_apply(&control, &slot, &settings);
    } else {
        control_ramp_tick(&control, &settings);
    }
    board_led_set(cmdslot_active(&slot));
    service_rx();

    if (due(now, next_speed_ms)) {
        next_speed_ms += FW_SPEED_STEP_MS;
        if (due(now, next_speed_ms)) {
            next_speed_ms = now + FW_SPEED_STEP_MS; /* fell behind: no burst of catch-up steps */
        }
        if (control_speed_step(&control, &slot, &settings)) {
            counter_bump(&counters.runaway_faults);
        }
        service_rx();
    }

    uint16_t period = settings.config.telemetry_period_ms;
    if (period != 0 && due(now, next_telemetry_ms)) {
        telemetry_due_ms = next_telemetry_ms;
        telemetry_due = true;
        next_telemetry_ms += period;
        if (due(now, next_telemetry_ms)) {
            next_telemetry_ms = now + period;
        }
        service_telemetry(now);
    }

    switch (settings_poll()) {
    case SETTINGS_SAVE_OK:
        settings.calib_defaults = false;
        settings.config_defaults = false;
        send_ack(CNP_MSG_SAVE_CALIBRATION, save_seq);
        break;
    case SETTINGS_SAVE_FAILED:
        send_nack(CNP_MSG_SAVE_CALIBRATION, save_seq, CNP_NACK_ERROR_EEPROM_WRITE_FAILED);
        break;
    default:
        break;
    }
}

const cmdslot_t *app_slot(void) { return &slot; }
const settings_t *app_settings(void) { return &settings; }
const control_t *app_control(void) { return &control; }
const app_counters_t *app_counters(void) { return &counters; }
