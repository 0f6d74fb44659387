/* app_harness.h: drive the whole firmware logic through the fake board's byte stream (frames
 * in, PWM and replies out) for the safety suites. Static inline: each suite uses a part. */
#ifndef APP_HARNESS_H
#define APP_HARNESS_H

#include "fwtest.h"

#include "app.h"
#include "fake_board.h"
#include "fw_config.h"
#include "txq.h"

static uint16_t ah_seq; /* sequence of the next host frame */
static fw_reply_t ah_replies[64];

static inline void ah_send(uint8_t id, const uint8_t *payload, uint8_t len)
{
    static const uint8_t none[1] = {0};
    uint8_t f[CNP_MAX_FRAME];
    size_t n = cnp_frame_encode(id, ah_seq++, payload ? payload : none, len, f, sizeof f);
    TEST_ASSERT_TRUE(n > 0);
    fake_rx_push(f, n);
}

static inline void ah_drive(int16_t left, int16_t right, uint16_t ttl)
{
    cnp_drive_t m = {.left = left, .right = right, .ttl_ms = ttl};
    uint8_t p[CNP_DRIVE_LEN];
    ah_send(CNP_MSG_DRIVE, p, cnp_drive_pack(&m, p));
}

static inline void ah_raw(int16_t left, int16_t right, uint16_t ttl)
{
    cnp_raw_pwm_t m = {.left = left, .right = right, .ttl_ms = ttl};
    uint8_t p[CNP_RAW_PWM_LEN];
    ah_send(CNP_MSG_RAW_PWM, p, cnp_raw_pwm_pack(&m, p));
}

static inline void ah_stop(void) { ah_send(CNP_MSG_STOP, NULL, 0); }

static inline void ah_hello(void)
{
    cnp_hello_t m = {.protocol_version = CNP_PROTOCOL_VERSION};
    uint8_t p[CNP_HELLO_LEN];
    ah_send(CNP_MSG_HELLO, p, cnp_hello_pack(&m, p));
}

/* the main loop until the RX queue is empty, the clock standing still */
static inline void ah_settle(void)
{
    for (int i = 0; i < 4 || fake_rx_pending() > 0; i++) {
        app_poll();
    }
}

/* the clock forward one millisecond at a time */
static inline void ah_run_ms(unsigned ms)
{
    for (unsigned i = 0; i < ms; i++) {
        fake_millis++;
        app_poll();
    }
}

static inline size_t ah_collect(void)
{
    uint8_t bytes[4096];
    size_t n = fake_tx_drain(bytes, sizeof bytes);
    return fw_parse_replies(bytes, n, ah_replies, 64);
}

/* the last reply with this id among the n collected, or NULL */
static inline const fw_reply_t *ah_find(size_t n, uint8_t id)
{
    const fw_reply_t *r = NULL;
    for (size_t i = 0; i < n; i++) {
        if (ah_replies[i].msg_id == id) {
            r = &ah_replies[i];
        }
    }
    return r;
}

static inline void ah_setup(void)
{
    fake_board_reset(false);
    ah_seq = 1;
    app_init();
    ah_collect();
}

static inline cnp_status_t ah_status(void)
{
    ah_send(CNP_MSG_GET_STATUS, NULL, 0);
    ah_settle();
    const fw_reply_t *r = ah_find(ah_collect(), CNP_MSG_STATUS);
    TEST_ASSERT_NOT_NULL(r);
    cnp_status_t s;
    TEST_ASSERT_TRUE(cnp_status_unpack(r->payload, r->len, &s));
    return s;
}

/* the configuration in force as a SET_CONFIG, to change a field of */
static inline cnp_set_config_t ah_config(void)
{
    const cnp_config_t *c = &app_settings()->config;
    uint8_t p[CNP_CONFIG_LEN];
    cnp_config_pack(c, p);
    cnp_set_config_t m;
    TEST_ASSERT_TRUE(cnp_set_config_unpack(p, CNP_SET_CONFIG_LEN, &m));
    return m;
}

/* send a SET_CONFIG; returns the reply's id (ACK or NACK) and the NACK's error in *error */
static inline uint8_t ah_set_config(const cnp_set_config_t *m, uint8_t *error)
{
    uint8_t p[CNP_SET_CONFIG_LEN];
    ah_send(CNP_MSG_SET_CONFIG, p, cnp_set_config_pack(m, p));
    ah_settle();
    size_t n = ah_collect();
    const fw_reply_t *nack = ah_find(n, CNP_MSG_NACK);
    if (nack != NULL) {
        cnp_nack_t k;
        TEST_ASSERT_TRUE(cnp_nack_unpack(nack->payload, nack->len, &k));
        *error = k.error;
        return CNP_MSG_NACK;
    }
    TEST_ASSERT_NOT_NULL(ah_find(n, CNP_MSG_ACK));
    *error = 0;
    return CNP_MSG_ACK;
}

#endif
