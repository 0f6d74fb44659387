/* test_frame.c: the byte-at-a-time stream decoder against a reference that holds the encoded
 * frame and decides everything at the delimiter (whole-frame COBS decode, then the CRC over
 * the body), in the receiver check order of protocol/SPEC.md, fed alone and as the firmware's
 * receive loop feeds it (the inline data-byte step first); and the encoder's empty payload. */
#include <unity.h>

#include "fwtest.h"

void setUp(void) {}
void tearDown(void) {}

/* The reference receiver: buffer up to CNP_MAX_ENCODED bytes, judge at the 0x00. */
typedef struct {
    uint8_t enc[CNP_MAX_ENCODED];
    uint8_t body[CNP_MAX_ENCODED];
    uint8_t n;
    bool discarding;
    uint8_t version, msg_id, payload_len;
    uint16_t seq;
} ref_t;

static cnp_dec_status_t ref_feed(ref_t *r, uint8_t byte)
{
    if (byte != 0) {
        if (r->discarding)
            return CNP_DEC_NONE;
        if (r->n >= sizeof r->enc) {
            r->discarding = true;
            r->n = 0;
            return CNP_DEC_ERR_OVERSIZE;
        }
        r->enc[r->n++] = byte;
        return CNP_DEC_NONE;
    }
    if (r->discarding) {
        r->discarding = false;
        return CNP_DEC_NONE;
    }
    if (r->n == 0)
        return CNP_DEC_NONE;
    int body = cnp_cobs_decode(r->enc, r->n, r->body, sizeof r->body);
    r->n = 0;
    if (body < 0)
        return CNP_DEC_ERR_COBS;
    if (body > CNP_MAX_BODY)
        return CNP_DEC_ERR_OVERSIZE;
    if (body < CNP_MIN_BODY)
        return CNP_DEC_ERR_TRUNCATED;
    uint16_t crc = (uint16_t)(r->body[body - 2] | r->body[body - 1] << 8);
    if (cnp_crc16(r->body, (size_t)body - CNP_CRC_LEN) != crc)
        return CNP_DEC_ERR_CRC;
    r->version = r->body[0];
    r->msg_id = r->body[1];
    r->seq = (uint16_t)(r->body[2] | r->body[3] << 8);
    r->payload_len = (uint8_t)(body - CNP_MIN_BODY);
    return r->version == CNP_PROTOCOL_VERSION ? CNP_DEC_FRAME : CNP_DEC_ERR_VERSION;
}

static uint32_t rng = 0x2545F491u;
static uint32_t rng_next(void)
{
    rng ^= rng << 13;
    rng ^= rng >> 17;
    rng ^= rng << 5;
    return rng;
}

/* The firmware's receive loop: the inline data-byte step first, the general one for the rest. */
static unsigned fast_bytes;
static cnp_dec_status_t feed_split(cnp_decoder_t *d, uint8_t b)
{
    if (cnp_decoder_feed_data(d, b)) {
        fast_bytes++;
        return CNP_DEC_NONE;
    }
    return cnp_decoder_feed(d, b);
}

/* Every field the next byte depends on, and the results: the two ways of feeding agree. */
static void assert_same_state(const cnp_decoder_t *a, const cnp_decoder_t *b)
{
    TEST_ASSERT_EQUAL_INT(a->len, b->len);
    TEST_ASSERT_EQUAL_INT(a->discarding, b->discarding);
    TEST_ASSERT_EQUAL_INT(a->body_len, b->body_len);
    TEST_ASSERT_EQUAL_INT(a->run, b->run);
    TEST_ASSERT_EQUAL_INT(a->zero_due, b->zero_due);
    TEST_ASSERT_EQUAL_HEX16(a->crc, b->crc);
    FW_ASSERT_BYTES(a->buf, b->buf, a->body_len);
}

/* Good frames (payload 0..48 bytes, many zeros, any version), each with a chance of a flipped
 * byte, a cut or a stray delimiter, between runs of noise: every verdict and every result
 * field must be the reference's. */
static void test_incremental_equals_whole_frame_decode(void)
{
    cnp_decoder_t d, split;
    ref_t r = {0};
    unsigned seen[CNP_DEC_ERR_VERSION + 1] = {0};
    unsigned total = 0;
    cnp_decoder_init(&d);
    cnp_decoder_init(&split);
    fast_bytes = 0;
    for (int k = 0; k < 40000; k++) {
        uint8_t payload[CNP_MAX_PAYLOAD], frame[CNP_MAX_FRAME];
        uint8_t len = (uint8_t)(rng_next() % (CNP_MAX_PAYLOAD + 1));
        for (uint8_t i = 0; i < len; i++)
            payload[i] = (rng_next() % 3 == 0) ? 0 : (uint8_t)rng_next();
        size_t n = cnp_frame_encode((uint8_t)rng_next(), (uint16_t)rng_next(), payload, len, frame,
                                    sizeof frame);
        TEST_ASSERT_EQUAL_INT((size_t)len + 8, n);
        switch (rng_next() % 8) {
        case 0: frame[rng_next() % (n - 1)] ^= (uint8_t)(1u + rng_next() % 255u); break;
        case 1: n = 1 + rng_next() % (n - 1); break; /* cut: the next frame's bytes run on */
        case 2: frame[rng_next() % (n - 1)] = 0; break;
        case 3: { /* another version, with a CRC that fits it */
            uint8_t body[CNP_MAX_BODY] = {(uint8_t)(2 + rng_next() % 250), 0x02, 7, 0};
            memcpy(body + CNP_HEADER_LEN, payload, len);
            uint16_t crc = cnp_crc16(body, (size_t)CNP_HEADER_LEN + len);
            body[CNP_HEADER_LEN + len] = (uint8_t)crc;
            body[CNP_HEADER_LEN + len + 1] = (uint8_t)(crc >> 8);
            n = cnp_cobs_encode(body, (size_t)CNP_MIN_BODY + len, frame, sizeof frame);
            frame[n++] = 0;
            break;
        }
        default: break;
        }
        uint8_t noise = (uint8_t)(rng_next() % 4 == 0 ? rng_next() % 80 : 0);
        for (size_t i = 0; i < n + noise; i++) {
            uint8_t b = i < n ? frame[i] : (rng_next() % 40 == 0 ? 0 : (uint8_t)rng_next());
            cnp_dec_status_t got = cnp_decoder_feed(&d, b), want = ref_feed(&r, b);
            TEST_ASSERT_EQUAL_INT(want, got);
            TEST_ASSERT_EQUAL_INT(want, feed_split(&split, b));
            assert_same_state(&d, &split);
            total++;
            TEST_ASSERT_TRUE(d.len <= CNP_MAX_ENCODED);
            seen[got]++;
            if (got == CNP_DEC_FRAME || got == CNP_DEC_ERR_VERSION) {
                TEST_ASSERT_EQUAL_INT(r.version, d.version);
                TEST_ASSERT_EQUAL_INT(r.msg_id, d.msg_id);
                TEST_ASSERT_EQUAL_INT(r.seq, d.seq);
                TEST_ASSERT_EQUAL_INT(r.payload_len, d.payload_len);
                FW_ASSERT_BYTES(r.body + CNP_HEADER_LEN, d.payload, d.payload_len);
                TEST_ASSERT_EQUAL_INT(d.version, split.version);
                TEST_ASSERT_EQUAL_INT(d.msg_id, split.msg_id);
                TEST_ASSERT_EQUAL_INT(d.seq, split.seq);
                TEST_ASSERT_EQUAL_INT(d.payload_len, split.payload_len);
                FW_ASSERT_BYTES(d.payload, split.payload, d.payload_len);
            }
        }
    }
    /* the streams reached every verdict, and most bytes took the inline step */
    for (int v = CNP_DEC_FRAME; v <= CNP_DEC_ERR_VERSION; v++)
        TEST_ASSERT_TRUE(seen[v] > 0);
    TEST_ASSERT_TRUE(fast_bytes > total / 2);
}

/* A COBS code byte of 0xFF is a full 254-byte run: no zero follows it, and a frame that is
 * only the start of one is bad COBS. */
static void test_full_run_code_and_cut_run(void)
{
    cnp_decoder_t d;
    ref_t r = {0};
    const uint8_t streams[][6] = {
        {0xFF, 1, 2, 3, 4, 0}, {0x02, 0x01, 0xFF, 0x05, 0x00, 0}, {0x01, 0x01, 0x01, 0x01, 0x01, 0},
        {0x06, 1, 2, 3, 4, 0},
    };
    cnp_decoder_init(&d);
    for (size_t s = 0; s < sizeof streams / sizeof streams[0]; s++)
        for (size_t i = 0; i < sizeof streams[s]; i++)
            TEST_ASSERT_EQUAL_INT(ref_feed(&r, streams[s][i]), cnp_decoder_feed(&d, streams[s][i]));
    const uint8_t cut[] = {0x05, 1, 2, 0};
    for (size_t i = 0; i + 1 < sizeof cut; i++)
        TEST_ASSERT_EQUAL_INT(CNP_DEC_NONE, cnp_decoder_feed(&d, cut[i]));
    TEST_ASSERT_EQUAL_INT(CNP_DEC_ERR_COBS, cnp_decoder_feed(&d, 0));
}

/* No payload at all may come as NULL (memmove must not see it); the frame still decodes. */
static void test_encode_empty_payload_from_null(void)
{
    uint8_t frame[CNP_MAX_FRAME];
    size_t n = cnp_frame_encode(CNP_MSG_GET_STATUS, 0xBEEF, NULL, 0, frame, sizeof frame);
    TEST_ASSERT_EQUAL_INT(8, n);
    cnp_decoder_t d;
    cnp_decoder_init(&d);
    for (size_t i = 0; i + 1 < n; i++)
        TEST_ASSERT_EQUAL_INT(CNP_DEC_NONE, cnp_decoder_feed(&d, frame[i]));
    TEST_ASSERT_EQUAL_INT(CNP_DEC_FRAME, cnp_decoder_feed(&d, frame[n - 1]));
    TEST_ASSERT_EQUAL_INT(CNP_MSG_GET_STATUS, d.msg_id);
    TEST_ASSERT_EQUAL_INT(0xBEEF, d.seq);
    TEST_ASSERT_EQUAL_INT(0, d.payload_len);
    uint8_t out[4];
    TEST_ASSERT_EQUAL_INT(1, cnp_cobs_encode(NULL, 0, out, sizeof out));
    TEST_ASSERT_EQUAL_INT(0x01, out[0]);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_incremental_equals_whole_frame_decode);
    RUN_TEST(test_full_run_code_and_cut_run);
    RUN_TEST(test_encode_empty_payload_from_null);
    return UNITY_END();
}
