/* fwtest.h: Unity, two assertion helpers and the frame helpers shared by the native firmware
 * tests (one suite per folder tests/firmware/test_<name>/, each with its own main()). */
#ifndef FWTEST_H
#define FWTEST_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <unity.h>

#include "proto/cnp_frame.h"

/* A failure with a formatted message (Unity's TEST_FAIL_MESSAGE takes a fixed string). */
#define FW_FAIL(...)                                                                           \
    do {                                                                                       \
        char fw_fail_msg_[192];                                                                \
        snprintf(fw_fail_msg_, sizeof fw_fail_msg_, __VA_ARGS__);                              \
        TEST_FAIL_MESSAGE(fw_fail_msg_);                                                       \
    } while (0)

/* len bytes equal; zero bytes are trivially equal (Unity refuses to compare nothing). */
#define FW_ASSERT_BYTES(expected, actual, len)                                                 \
    do {                                                                                       \
        size_t fw_len_ = (len);                                                                \
        if (fw_len_ > 0) {                                                                     \
            TEST_ASSERT_EQUAL_MEMORY((expected), (actual), fw_len_);                           \
        }                                                                                      \
    } while (0)

/* One decoded reply frame. */
typedef struct {
    uint8_t msg_id;
    uint16_t seq;
    uint8_t payload[CNP_MAX_PAYLOAD];
    uint8_t len;
} fw_reply_t;

/* Split a captured TX byte stream into frames; every frame must decode cleanly. */
static inline size_t fw_parse_replies(const uint8_t *bytes, size_t n, fw_reply_t *out, size_t cap)
{
    cnp_decoder_t d;
    cnp_decoder_init(&d);
    size_t count = 0;
    for (size_t i = 0; i < n; i++) {
        cnp_dec_status_t st = cnp_decoder_feed(&d, bytes[i]);
        TEST_ASSERT_TRUE(st == CNP_DEC_NONE || st == CNP_DEC_FRAME);
        if (st == CNP_DEC_FRAME && count < cap) {
            out[count].msg_id = d.msg_id;
            out[count].seq = d.seq;
            out[count].len = d.payload_len;
            memcpy(out[count].payload, d.payload, d.payload_len);
            count++;
        }
    }
    return count;
}

#endif
