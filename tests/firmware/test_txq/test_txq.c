/* test_txq.c: whole frames only, drops counted, newest telemetry replaces an unsent one. */
#include <unity.h>

#include "fwtest.h"

#include "fake_board.h"
#include "txq.h"

static uint8_t frame_of(uint8_t tag, uint8_t len, uint8_t *out)
{
    /* a COBS-like frame: non-zero bytes, then the delimiter */
    for (uint8_t i = 0; i + 1u < len; i++) {
        out[i] = (uint8_t)(tag + i) | 1u;
    }
    out[len - 1] = 0;
    return len;
}

void setUp(void)
{
    fake_board_reset(false);
    txq_init();
}

void tearDown(void) {}

static void test_frames_in_order(void)
{
    uint8_t a[10], b[20], got[64];
    txq_put_frame(a, frame_of(0x10, sizeof a, a));
    txq_put_frame(b, frame_of(0x40, sizeof b, b));
    size_t n = fake_tx_drain(got, sizeof got);
    TEST_ASSERT_EQUAL_INT(30, n);
    FW_ASSERT_BYTES(a, got, 10);
    FW_ASSERT_BYTES(b, got + 10, 20);
    TEST_ASSERT_EQUAL_INT(0, fake_tx_drain(got, sizeof got));
    TEST_ASSERT_EQUAL_INT(0, txq_dropped());
}

static void test_full_ring_drops_whole_frame(void)
{
    uint8_t f[57], got[512];
    frame_of(0x20, sizeof f, f);
    TEST_ASSERT_TRUE(txq_put_frame(f, sizeof f));
    TEST_ASSERT_TRUE(txq_put_frame(f, sizeof f));
    TEST_ASSERT_FALSE(txq_put_frame(f, sizeof f)); /* 3 * 57 > 127 */
    TEST_ASSERT_EQUAL_INT(1, txq_dropped());
    size_t n = fake_tx_drain(got, sizeof got);
    TEST_ASSERT_EQUAL_INT(2 * sizeof f, n);
    /* after draining there is room again */
    TEST_ASSERT_TRUE(txq_put_frame(f, sizeof f));
    TEST_ASSERT_EQUAL_INT(sizeof f, fake_tx_drain(got, sizeof got));
}

static void test_newest_telemetry_replaces_unsent(void)
{
    uint8_t got[128];
    uint8_t *t = txq_telemetry_begin();
    frame_of(0x30, 20, t);
    txq_telemetry_commit(20);
    t = txq_telemetry_begin(); /* the first was never started: it is dropped */
    frame_of(0x50, 20, t);
    txq_telemetry_commit(20);
    TEST_ASSERT_EQUAL_INT(1, txq_dropped());
    size_t n = fake_tx_drain(got, sizeof got);
    TEST_ASSERT_EQUAL_INT(20, n);
    TEST_ASSERT_EQUAL_INT(0x50 | 1, got[0]);
}

static void test_telemetry_being_sent_is_not_corrupted(void)
{
    uint8_t got[128], want[20];
    uint8_t *t = txq_telemetry_begin();
    frame_of(0x30, 20, t);
    memcpy(want, t, 20);
    txq_telemetry_commit(20);
    uint8_t b;
    for (int i = 0; i < 5; i++) { /* the UART has started this one */
        TEST_ASSERT_TRUE(txq_next(&b));
        got[i] = b;
    }
    t = txq_telemetry_begin(); /* must be the other slot */
    memset(t, 0xEE, TXQ_TELEMETRY_MAX);
    frame_of(0x60, 18, t);
    txq_telemetry_commit(18);
    size_t n = fake_tx_drain(got + 5, sizeof got - 5);
    TEST_ASSERT_EQUAL_INT(15 + 18, n);
    FW_ASSERT_BYTES(want, got, 20);
    TEST_ASSERT_EQUAL_INT(0x60 | 1, got[20]);
    TEST_ASSERT_EQUAL_INT(0, txq_dropped());
}

static void test_reply_waits_for_frame_boundary(void)
{
    uint8_t got[128], r[8];
    uint8_t *t = txq_telemetry_begin();
    frame_of(0x30, 20, t);
    txq_telemetry_commit(20);
    uint8_t b;
    TEST_ASSERT_TRUE(txq_next(&b)); /* telemetry started */
    txq_put_frame(r, frame_of(0x70, sizeof r, r));
    size_t n = fake_tx_drain(got, sizeof got);
    TEST_ASSERT_EQUAL_INT(19 + 8, n);
    TEST_ASSERT_EQUAL_INT(0, got[18]);         /* telemetry finished first */
    TEST_ASSERT_EQUAL_INT(0x70 | 1, got[19]);  /* then the reply */
}

static void test_bad_lengths_refused(void)
{
    uint8_t f[4] = {1, 2, 3, 0}, got[8];
    TEST_ASSERT_FALSE(txq_put_frame(f, 0));
    txq_telemetry_begin();
    txq_telemetry_commit(0);
    txq_telemetry_begin();
    txq_telemetry_commit(TXQ_TELEMETRY_MAX + 1);
    TEST_ASSERT_EQUAL_INT(0, fake_tx_drain(got, sizeof got));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_frames_in_order);
    RUN_TEST(test_full_ring_drops_whole_frame);
    RUN_TEST(test_newest_telemetry_replaces_unsent);
    RUN_TEST(test_telemetry_being_sent_is_not_corrupted);
    RUN_TEST(test_reply_waits_for_frame_boundary);
    RUN_TEST(test_bad_lengths_refused);
    return UNITY_END();
}
