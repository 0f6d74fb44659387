/* test_cnp.c: native Unity tests of the firmware's protocol codec (firmware/src/proto).
 * The shared vectors come from protocol/vectors (messages.json, streams.json) via the generated cnp_vectors.h. */
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <unity.h>

#include "cnp_frame.h"
#include "cnp_vectors.h"

void setUp(void) {}
void tearDown(void) {}

/* A failure with a formatted message (Unity's TEST_FAIL_MESSAGE takes a fixed string). */
#define CNP_FAIL(...)                                                                          \
    do {                                                                                       \
        char cnp_fail_msg_[192];                                                               \
        snprintf(cnp_fail_msg_, sizeof cnp_fail_msg_, __VA_ARGS__);                            \
        TEST_FAIL_MESSAGE(cnp_fail_msg_);                                                      \
    } while (0)

/* len bytes equal; zero bytes are trivially equal (Unity refuses to compare nothing). */
#define CNP_ASSERT_BYTES(expected, actual, len)                                                \
    do {                                                                                       \
        size_t cnp_len_ = (len);                                                               \
        if (cnp_len_ > 0) {                                                                    \
            TEST_ASSERT_EQUAL_MEMORY((expected), (actual), cnp_len_);                          \
        }                                                                                      \
    } while (0)

/* Deterministic pseudo-random bytes (xorshift32) so a failure reproduces. */
static uint32_t rng_state = 0x12345678u;
static uint32_t rng_next(void)
{
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 17;
    rng_state ^= rng_state << 5;
    return rng_state;
}

/* The textbook bit-at-a-time CRC-16/IBM-3740, to check the table-free byte step against. */
static uint16_t crc16_bitwise(const uint8_t *p, size_t n)
{
    uint16_t crc = 0xFFFF;
    while (n--) {
        crc ^= (uint16_t)(*p++ << 8);
        for (int i = 0; i < 8; i++)
            crc = (uint16_t)((crc & 0x8000) ? (crc << 1) ^ 0x1021 : crc << 1);
    }
    return crc;
}

/* What the stream decoder reports for one event, in the vectors' vocabulary. */
static const char *event_kind(cnp_dec_status_t st, const cnp_decoder_t *d)
{
    switch (st) {
    case CNP_DEC_FRAME: {
        int8_t len = cnp_msg_len(d->msg_id);
        if (len < 0)
            return "unknown_id";
        return len == d->payload_len ? "frame" : "bad_length";
    }
    case CNP_DEC_ERR_OVERSIZE: return "oversize";
    case CNP_DEC_ERR_COBS: return "cobs";
    case CNP_DEC_ERR_TRUNCATED: return "truncated";
    case CNP_DEC_ERR_CRC: return "crc";
    case CNP_DEC_ERR_VERSION: return "version";
    default: return NULL;
    }
}

static void test_crc_check_value(void)
{
    const char *check = CRC_CHECK_INPUT;
    TEST_ASSERT_EQUAL_INT(CRC_CHECK_VALUE, cnp_crc16((const uint8_t *)check, strlen(check)));
    TEST_ASSERT_EQUAL_INT(CNP_CRC16_INIT, cnp_crc16(NULL, 0));
}

static void test_crc_matches_bitwise_reference(void)
{
    uint8_t buf[64];
    for (int round = 0; round < 2000; round++) {
        size_t n = rng_next() % sizeof buf;
        for (size_t i = 0; i < n; i++)
            buf[i] = (uint8_t)rng_next();
        TEST_ASSERT_EQUAL_INT(crc16_bitwise(buf, n), cnp_crc16(buf, n));
    }
}

static void test_cobs_round_trip(void)
{
    uint8_t in[CNP_COBS_MAX_INPUT], enc[CNP_COBS_MAX_INPUT + 1], dec[CNP_COBS_MAX_INPUT];
    for (int round = 0; round < 3000; round++) {
        size_t n = rng_next() % (sizeof in + 1);
        uint32_t zero_odds = rng_next() % 4; /* from no zeros to mostly zeros */
        for (size_t i = 0; i < n; i++)
            in[i] = (rng_next() % 4 < zero_odds) ? 0 : (uint8_t)(rng_next() % 255 + 1);
        size_t m = cnp_cobs_encode(in, n, enc, sizeof enc);
        TEST_ASSERT_EQUAL_INT(n + 1, m);
        TEST_ASSERT_NULL(memchr(enc, 0, m));
        TEST_ASSERT_EQUAL_INT((int)n, cnp_cobs_decode(enc, m, dec, sizeof dec));
        CNP_ASSERT_BYTES(in, dec, n);
    }
}

static void test_cobs_limits(void)
{
    uint8_t in[CNP_COBS_MAX_INPUT + 1], out[CNP_COBS_MAX_INPUT + 2];
    memset(in, 0x55, sizeof in);
    /* 254 non-zero bytes: a single 0xFF run with nothing after it. */
    TEST_ASSERT_EQUAL_INT(255, cnp_cobs_encode(in, 254, out, sizeof out));
    TEST_ASSERT_EQUAL_INT(0xFF, out[0]);
    TEST_ASSERT_EQUAL_INT(0, cnp_cobs_encode(in, 255, out, sizeof out));
    TEST_ASSERT_EQUAL_INT(0, cnp_cobs_encode(in, 10, out, 10));
    /* Decoder refusals: code past the end, embedded zero, result too large for the buffer. */
    const uint8_t past_end[] = {0x05, 0x11, 0x22};
    const uint8_t embedded_zero[] = {0x03, 0x11, 0x00};
    const uint8_t fine[] = {0x03, 0x11, 0x22, 0x02, 0x33};
    uint8_t dec[8];
    TEST_ASSERT_EQUAL_INT(-1, cnp_cobs_decode(past_end, sizeof past_end, dec, sizeof dec));
    TEST_ASSERT_EQUAL_INT(-1, cnp_cobs_decode(embedded_zero, sizeof embedded_zero, dec, sizeof dec));
    TEST_ASSERT_EQUAL_INT(4, cnp_cobs_decode(fine, sizeof fine, dec, sizeof dec));
    CNP_ASSERT_BYTES(((const uint8_t[]){0x11, 0x22, 0x00, 0x33}), dec, 4);
    TEST_ASSERT_EQUAL_INT(-1, cnp_cobs_decode(fine, sizeof fine, dec, 3));
}

static void test_message_vectors_pack_and_encode(void)
{
    for (size_t i = 0; i < MSG_VECTOR_COUNT; i++) {
        const msg_vector_t *v = &MSG_VECTORS[i];
        uint8_t payload[CNP_MAX_PAYLOAD], frame[CNP_MAX_FRAME];
        uint8_t n = v->pack(payload);
        if (n != v->payload_len || memcmp(payload, v->payload, n) != 0)
            CNP_FAIL("vector %s: packed payload differs", v->name);
        size_t f = cnp_frame_encode(v->msg_id, v->seq, payload, n, frame, sizeof frame);
        if (f != v->frame_len || memcmp(frame, v->frame, f) != 0)
            CNP_FAIL("vector %s: encoded frame differs", v->name);
        if (v->check_valid() != v->valid)
            CNP_FAIL("vector %s: valid() says %d, vector says %d", v->name, !v->valid, v->valid);
    }
}

static void test_message_vectors_decode(void)
{
    cnp_decoder_t d;
    cnp_decoder_init(&d);
    /* One decoder for all vectors in a row: it must come back clean after every frame. */
    for (size_t i = 0; i < MSG_VECTOR_COUNT; i++) {
        const msg_vector_t *v = &MSG_VECTORS[i];
        size_t frames = 0;
        for (size_t k = 0; k < v->frame_len; k++) {
            cnp_dec_status_t st = cnp_decoder_feed(&d, v->frame[k]);
            if (st == CNP_DEC_NONE)
                continue;
            if (st != CNP_DEC_FRAME || k != v->frame_len - 1)
                CNP_FAIL("vector %s: status %d at byte %zu", v->name, st, k);
            frames++;
            TEST_ASSERT_EQUAL_INT(CNP_PROTOCOL_VERSION, d.version);
            TEST_ASSERT_EQUAL_INT(v->msg_id, d.msg_id);
            TEST_ASSERT_EQUAL_INT(v->seq, d.seq);
            TEST_ASSERT_EQUAL_INT(v->payload_len, d.payload_len);
            CNP_ASSERT_BYTES(v->payload, d.payload, v->payload_len);
            if (!v->unpack_matches(d.payload, d.payload_len))
                CNP_FAIL("vector %s: unpacked fields differ", v->name);
            bool valid = !v->valid;
            TEST_ASSERT_TRUE(vec_unpack_any(d.msg_id, d.payload, d.payload_len, &valid));
            TEST_ASSERT_EQUAL_INT(v->valid, valid);
            if (v->payload_len > 0 && v->unpack_matches(d.payload, (uint8_t)(d.payload_len - 1)))
                CNP_FAIL("vector %s: unpack accepted a short payload", v->name);
            if (v->unpack_matches(d.payload, (uint8_t)(d.payload_len + 1)))
                CNP_FAIL("vector %s: unpack accepted a long payload", v->name);
        }
        TEST_ASSERT_EQUAL_INT(1, frames);
    }
}

static void test_stream_vectors(void)
{
    for (size_t i = 0; i < STREAM_VECTOR_COUNT; i++) {
        const stream_vector_t *v = &STREAM_VECTORS[i];
        cnp_decoder_t d;
        size_t seen = 0;
        cnp_decoder_init(&d);
        for (size_t k = 0; k < v->stream_len; k++) {
            cnp_dec_status_t st = cnp_decoder_feed(&d, v->stream[k]);
            const char *kind = event_kind(st, &d);
            if (!kind)
                continue;
            if (seen >= v->event_count)
                CNP_FAIL("stream %s: unexpected extra event %s", v->name, kind);
            const stream_event_t *e = &v->events[seen++];
            if (strcmp(kind, e->kind) != 0)
                CNP_FAIL("stream %s: event %zu is %s, expected %s", v->name, seen, kind, e->kind);
            if (e->msg_id >= 0 && (d.msg_id != e->msg_id || d.seq != e->seq))
                CNP_FAIL("stream %s: event %zu header %02X/%u, expected %02X/%d", v->name, seen, d.msg_id, d.seq, e->msg_id, e->seq);
        }
        if (seen != v->event_count)
            CNP_FAIL("stream %s: %zu events, expected %zu", v->name, seen, v->event_count);
    }
}

static void test_oversize_reported_at_the_overflowing_byte(void)
{
    cnp_decoder_t d;
    cnp_decoder_init(&d);
    for (int i = 0; i < CNP_MAX_ENCODED; i++)
        TEST_ASSERT_EQUAL_INT(CNP_DEC_NONE, cnp_decoder_feed(&d, 0x42));
    TEST_ASSERT_EQUAL_INT(CNP_DEC_ERR_OVERSIZE, cnp_decoder_feed(&d, 0x42));
    for (int i = 0; i < 1000; i++) /* reported once, then silence until the delimiter */
        TEST_ASSERT_EQUAL_INT(CNP_DEC_NONE, cnp_decoder_feed(&d, (uint8_t)(i % 255 + 1)));
    TEST_ASSERT_EQUAL_INT(CNP_DEC_NONE, cnp_decoder_feed(&d, 0x00));
    TEST_ASSERT_EQUAL_INT(0, d.len);
}

static void test_encode_in_place_and_limits(void)
{
    uint8_t frame[CNP_MAX_FRAME], expect[CNP_MAX_FRAME];
    cnp_telemetry_t t = {.time_ms = 99, .left_ticks = -5, .right_ticks = 70000, .left_speed_tps = 3,
                         .right_speed_tps = -3, .left_pwm = 900, .right_pwm = -900,
                         .command_seq = 65535, .flags = CNP_STATUS_RAW_PWM};
    uint8_t payload[CNP_MAX_PAYLOAD];
    uint8_t n = cnp_telemetry_pack(&t, payload);
    size_t want = cnp_frame_encode(CNP_MSG_TELEMETRY, 513, payload, n, expect, sizeof expect);
    TEST_ASSERT_EQUAL_INT((size_t)n + 8, want);
    /* The firmware's way: pack straight into the frame buffer, encode over it. */
    uint8_t m = cnp_telemetry_pack(&t, frame + 1 + CNP_HEADER_LEN);
    size_t got = cnp_frame_encode(CNP_MSG_TELEMETRY, 513, frame + 1 + CNP_HEADER_LEN, m, frame,
                                  sizeof frame);
    TEST_ASSERT_EQUAL_INT(want, got);
    CNP_ASSERT_BYTES(expect, frame, want);
    /* Exactly enough room works, one byte less is refused; so is an oversize payload. */
    TEST_ASSERT_EQUAL_INT(n + 8, cnp_frame_encode(CNP_MSG_TELEMETRY, 1, payload, n, frame, (size_t)n + 8));
    TEST_ASSERT_EQUAL_INT(0, cnp_frame_encode(CNP_MSG_TELEMETRY, 1, payload, n, frame, (size_t)n + 7));
    uint8_t big[CNP_MAX_PAYLOAD + 1] = {0};
    TEST_ASSERT_EQUAL_INT(CNP_MAX_FRAME, cnp_frame_encode(0x3F, 1, big, CNP_MAX_PAYLOAD, frame, sizeof frame));
    TEST_ASSERT_EQUAL_INT(0, cnp_frame_encode(0x3F, 1, big, CNP_MAX_PAYLOAD + 1, frame, sizeof frame));
}

static void test_every_single_bit_flip_is_rejected(void)
{
    for (size_t i = 0; i < MSG_VECTOR_COUNT; i++) {
        const msg_vector_t *v = &MSG_VECTORS[i];
        for (size_t bit = 0; bit < (v->frame_len - 1) * 8; bit++) {
            uint8_t frame[CNP_MAX_FRAME];
            cnp_decoder_t d;
            memcpy(frame, v->frame, v->frame_len);
            frame[bit / 8] ^= (uint8_t)(1u << (bit % 8));
            cnp_decoder_init(&d);
            for (size_t k = 0; k < v->frame_len; k++) {
                /* FRAME or VERSION would both mean the CRC let the change through */
                cnp_dec_status_t st = cnp_decoder_feed(&d, frame[k]);
                if (st == CNP_DEC_FRAME || st == CNP_DEC_ERR_VERSION)
                    CNP_FAIL("vector %s: bit %zu flipped still decodes", v->name, bit);
            }
        }
    }
}

static void test_random_garbage_never_breaks_the_decoder(void)
{
    cnp_decoder_t d;
    cnp_decoder_init(&d);
    for (long i = 0; i < 200000; i++) {
        uint8_t b = (rng_next() % 16 == 0) ? 0 : (uint8_t)rng_next();
        cnp_dec_status_t st = cnp_decoder_feed(&d, b);
        TEST_ASSERT_TRUE(d.len <= CNP_MAX_ENCODED);
        if (st == CNP_DEC_FRAME || st == CNP_DEC_ERR_VERSION)
            TEST_ASSERT_TRUE(d.payload_len <= CNP_MAX_PAYLOAD);
    }
    /* and it still decodes a good frame after one delimiter */
    cnp_decoder_feed(&d, 0);
    const msg_vector_t *v = &MSG_VECTORS[0];
    cnp_dec_status_t last = CNP_DEC_NONE;
    for (size_t k = 0; k < v->frame_len; k++)
        last = cnp_decoder_feed(&d, v->frame[k]);
    TEST_ASSERT_EQUAL_INT(CNP_DEC_FRAME, last);
}

static void test_seq_newer_wraps(void)
{
    TEST_ASSERT_TRUE(cnp_seq_newer(1, 0));
    TEST_ASSERT_FALSE(cnp_seq_newer(0, 0));
    TEST_ASSERT_FALSE(cnp_seq_newer(0, 1));
    TEST_ASSERT_TRUE(cnp_seq_newer(0, 65535));
    TEST_ASSERT_TRUE(cnp_seq_newer(5, 65530));
    TEST_ASSERT_FALSE(cnp_seq_newer(65530, 5));
    TEST_ASSERT_TRUE(cnp_seq_newer(32767, 0));
    TEST_ASSERT_FALSE(cnp_seq_newer(32768, 0)); /* exactly half-way round counts as older */
}

static void test_valid_ranges(void)
{
    cnp_set_config_t c = {.telemetry_period_ms = 0, .default_ttl_ms = 1, .stop_mode = 1,
                          .encoder_mode = 1, .control_mode = 1, .ticks_per_rev = 1,
                          .max_speed_tps = 1, .kp = 0, .ki = 0, .max_ttl_ms = 1};
    TEST_ASSERT_TRUE(cnp_set_config_valid(&c));
    c.telemetry_period_ms = 9;
    TEST_ASSERT_FALSE(cnp_set_config_valid(&c));
    c.telemetry_period_ms = 10;
    TEST_ASSERT_TRUE(cnp_set_config_valid(&c));
    c.control_mode = 2;
    TEST_ASSERT_FALSE(cnp_set_config_valid(&c));
    cnp_drive_t dr = {.left = -32767, .right = 32767, .ttl_ms = 0};
    TEST_ASSERT_TRUE(cnp_drive_valid(&dr));
    dr.right = -32768;
    TEST_ASSERT_FALSE(cnp_drive_valid(&dr));
    TEST_ASSERT_EQUAL_INT(CNP_TELEMETRY_LEN, cnp_msg_len(CNP_MSG_TELEMETRY));
    TEST_ASSERT_EQUAL_INT(-1, cnp_msg_len(0x00));
    TEST_ASSERT_EQUAL_INT(-1, cnp_msg_len(0xFF));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_crc_check_value);
    RUN_TEST(test_crc_matches_bitwise_reference);
    RUN_TEST(test_cobs_round_trip);
    RUN_TEST(test_cobs_limits);
    RUN_TEST(test_message_vectors_pack_and_encode);
    RUN_TEST(test_message_vectors_decode);
    RUN_TEST(test_stream_vectors);
    RUN_TEST(test_oversize_reported_at_the_overflowing_byte);
    RUN_TEST(test_encode_in_place_and_limits);
    RUN_TEST(test_every_single_bit_flip_is_rejected);
    RUN_TEST(test_random_garbage_never_breaks_the_decoder);
    RUN_TEST(test_seq_newer_wraps);
    RUN_TEST(test_valid_ranges);
    return UNITY_END();
}
