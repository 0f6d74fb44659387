/* cnp_frame.h: curlnav protocol frame layer: CRC-16, COBS, frame encoder, stream decoder.
 * Plain C99 with fixed buffers: builds natively for tests and with avr-gcc for the firmware. */
#ifndef CNP_FRAME_H
#define CNP_FRAME_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "cnp_messages.h"

#ifdef __cplusplus
extern "C" {
#endif

/* body = header (version, msg id, seq) + payload + CRC; on the wire COBS(body) then 0x00. */
#define CNP_MAX_BODY (CNP_HEADER_LEN + CNP_MAX_PAYLOAD + CNP_CRC_LEN)
#define CNP_MIN_BODY (CNP_HEADER_LEN + CNP_CRC_LEN)
/* COBS adds one code byte per started run of 254 data bytes. */
#define CNP_MAX_ENCODED (CNP_MAX_BODY + (CNP_MAX_BODY + 253) / 254)
/* Largest frame on the wire, delimiter included. */
#define CNP_MAX_FRAME (CNP_MAX_ENCODED + 1)
/* Longest input cnp_cobs_encode takes: one COBS run, so the encoding is in place and one pass. */
#define CNP_COBS_MAX_INPUT 254

/* ---- CRC-16/IBM-3740 (poly 0x1021, init 0xFFFF, no reflection, xorout 0; "123456789" -> 0x29B1) */
#define CNP_CRC16_INIT 0xFFFFu
/* One byte of CRC-16 poly 0x1021 (x^16 + x^12 + x^5 + 1) without a table: x, the byte shifted
 * out XOR the input, with the feedback of its own high nibble folded in (x ^= x >> 4), enters
 * at the polynomial's three lower terms at once (x << 12, x << 5, x). Written byte by byte,
 * since the AVR has no 16-bit shifts: the high byte gets the old low byte, x << 4 and x >> 3,
 * the low byte x << 5 and x. On the ATmega328P (tools/fwprof/crcbench.sh) that is about 23
 * cycles a byte; the same sum in 16-bit operations takes 45, a 16-entry nibble table 71 (and
 * 32 B of RAM: avr-gcc keeps const data there without PROGMEM), and a 512-byte table 17, but
 * only from flash, which needs <avr/pgmspace.h>. Inline everywhere: in cnp_crc16, which the
 * encoder runs over a whole frame, and in the decoder's per-byte step. */
static inline __attribute__((always_inline)) uint16_t cnp_crc16_step(uint16_t crc, uint8_t byte)
{
    uint8_t x = (uint8_t)((crc >> 8) ^ byte);
    x ^= (uint8_t)(x >> 4);
    uint8_t hi = (uint8_t)((uint8_t)crc ^ (uint8_t)(x << 4) ^ (uint8_t)(x >> 3));
    uint8_t lo = (uint8_t)((uint8_t)(x << 5) ^ x);
    return (uint16_t)((uint16_t)hi << 8 | lo);
}

uint16_t cnp_crc16_update(uint16_t crc, uint8_t byte);
uint16_t cnp_crc16(const uint8_t *p, size_t n);

/* ---- COBS ---------------------------------------------------------------------------------
 * cnp_cobs_encode: writes COBS(in) (no delimiter, n + 1 bytes) to out; returns its length, or 0
 * when n > CNP_COBS_MAX_INPUT or it does not fit in cap (a frame body is at most CNP_MAX_BODY). cnp_cobs_decode: decodes n encoded bytes (no delimiter); may work in place
 * (out == in); returns the decoded length, or -1 for invalid COBS or a result longer than cap. */
size_t cnp_cobs_encode(const uint8_t *in, size_t n, uint8_t *out, size_t cap);
int cnp_cobs_decode(const uint8_t *in, size_t n, uint8_t *out, size_t cap);

/* ---- frame encoder --------------------------------------------------------------------------
 * Writes COBS(version, msg_id, seq, payload, CRC) + 0x00 to out. Returns the number of bytes
 * written (len + 8), or 0 when len > CNP_MAX_PAYLOAD or out_cap < len + 8 (CNP_MAX_FRAME always
 * fits). payload may point into out (it is moved, not copied). */
size_t cnp_frame_encode(uint8_t msg_id, uint16_t seq, const uint8_t *payload, uint8_t len,
                        uint8_t *out, size_t out_cap);

/* ---- stream decoder -----------------------------------------------------------------------
 * Feed one received byte at a time (e.g. from the main loop draining an ISR's ring buffer).
 * COBS decoding and the CRC advance with every byte, so the delimiter costs only the checks.
 * Verdicts, in the order they are checked:
 *   oversize  more than CNP_MAX_ENCODED bytes before the delimiter: reported as soon as the
 *             byte that overflows arrives; the rest up to the next 0x00 is dropped;
 *   then, when the 0x00 delimiter arrives:
 *   cobs      the bytes are not valid COBS;
 *   oversize  the decoded body is longer than CNP_MAX_BODY;
 *   truncated the decoded body is shorter than header + CRC;
 *   crc       the CRC does not match;
 *   version   header version != CNP_PROTOCOL_VERSION (msg_id/seq/payload are still filled in,
 *             so the receiver can NACK with unsupported_version);
 *   frame     a good frame: version, msg_id, seq, payload, payload_len are valid until the next
 *             call of cnp_decoder_feed.
 * An empty frame (0x00 right after 0x00) is ignored silently: a sender may start with 0x00 to
 * end whatever partial frame the receiver holds. After any error the decoder resynchronises on
 * the next 0x00. Whether msg_id is known and payload_len right is the message layer's business
 * (cnp_msg_len, cnp_<name>_unpack). */
typedef enum {
    CNP_DEC_NONE = 0,      /* nothing complete yet */
    CNP_DEC_FRAME,         /* a good frame is ready */
    CNP_DEC_ERR_OVERSIZE,
    CNP_DEC_ERR_COBS,
    CNP_DEC_ERR_TRUNCATED,
    CNP_DEC_ERR_CRC,
    CNP_DEC_ERR_VERSION,
} cnp_dec_status_t;

typedef struct {
    /* (the small fields first: the AVR reaches them from the struct pointer in one load) */
    uint8_t len;                  /* encoded bytes held */
    bool discarding;              /* dropping bytes up to the next 0x00 after an oversize */
    /* work in progress, so that only the final checks are left for the delimiter */
    uint8_t body_len;             /* decoded bytes in buf */
    uint8_t run;                  /* data bytes due in this COBS run; 0: a code byte is next */
    bool zero_due;                /* the run was under 254 bytes: a zero precedes the next */
    uint16_t crc;                 /* CRC of buf[0 .. body_len - 3]: the last two may be the CRC */
    /* results of the last CNP_DEC_FRAME (or CNP_DEC_ERR_VERSION) */
    uint8_t version;
    uint8_t msg_id;
    uint16_t seq;
    const uint8_t *payload;
    uint8_t payload_len;
    uint8_t buf[CNP_MAX_ENCODED]; /* the body, COBS-decoded as its bytes arrive */
} cnp_decoder_t;

void cnp_decoder_init(cnp_decoder_t *d);
cnp_dec_status_t cnp_decoder_feed(cnp_decoder_t *d, uint8_t byte);

/* The common case of cnp_decoder_feed, inline: a data byte inside a COBS run (not a code
 * byte, not the delimiter, no overflow, not discarding: that state keeps run at 0). Takes it
 * as cnp_decoder_feed would and returns true (the verdict is CNP_DEC_NONE), or leaves
 * everything alone and returns false: then the byte goes to cnp_decoder_feed. A receive loop
 * that tries this first saves the call and the general path for most bytes of a frame and
 * decodes exactly the same (tests/firmware/test_frame checks it on every stream vector). */
/* Appends one decoded byte; the CRC takes the byte two places behind it (the last two of a
 * frame are its CRC). At most one decoded byte per encoded byte after the first, so
 * body_len < len <= sizeof buf. */
static inline __attribute__((always_inline)) void cnp_decoder_put(cnp_decoder_t *d, uint8_t byte)
{
    uint8_t k = d->body_len;
    if (k >= 2)
        d->crc = cnp_crc16_step(d->crc, d->buf[k - 2]);
    d->buf[k] = byte;
    d->body_len = (uint8_t)(k + 1u);
}

static inline __attribute__((always_inline)) bool cnp_decoder_feed_data(cnp_decoder_t *d,
                                                                        uint8_t byte)
{
    uint8_t run = d->run;
    uint8_t len = d->len;
    if (byte == 0x00 || run == 0 || len >= sizeof d->buf)
        return false;
    d->len = (uint8_t)(len + 1u);
    d->run = (uint8_t)(run - 1u);
    cnp_decoder_put(d, byte);
    return true;
}

/* The body decoded so far of the frame that is arriving, not yet checked (its CRC and
 * length are only known at the delimiter): for work that may start early and be thrown
 * away. Returns the number of bytes at *body. */
static inline uint8_t cnp_decoder_partial(const cnp_decoder_t *d, const uint8_t **body)
{
    *body = d->buf;
    return d->discarding ? 0 : d->body_len;
}

/* Latest-wins, wrap-aware: true iff seq is newer than last ((int16_t)(seq - last) > 0). */
static inline bool cnp_seq_newer(uint16_t seq, uint16_t last)
{
    return (int16_t)(uint16_t)(seq - last) > 0;
}

#ifdef __cplusplus
}
#endif

#endif /* CNP_FRAME_H */
