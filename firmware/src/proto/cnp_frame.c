/* cnp_frame.c: curlnav protocol frame layer: CRC-16/IBM-3740, COBS, frame encoder, stream decoder.
 * No malloc, no float, no <avr/...>: the same file runs in the native tests and on the UNO. */
#include "cnp_frame.h"

#include <string.h>

/* ---- CRC ---------------------------------------------------------------------------------- */

uint16_t cnp_crc16_update(uint16_t crc, uint8_t byte)
{
    return cnp_crc16_step(crc, byte);
}

uint16_t cnp_crc16(const uint8_t *p, size_t n)
{
    uint16_t crc = CNP_CRC16_INIT;
    while (n--)
        crc = cnp_crc16_step(crc, *p++);
    return crc;
}

/* ---- COBS ------------------------------------------------------------------------------------
 * Encoding in place: with the data at out[1..n], each zero byte becomes the code byte of the
 * run after it and out[0] the code of the first run. One pass, no second buffer; it needs every
 * run to be shorter than 255 bytes, which n <= 254 guarantees. */
static size_t cobs_stuff(uint8_t *out, size_t n)
{
    size_t code_pos = 0, i;
    for (i = 1; i <= n; i++) {
        if (out[i] == 0) {
            out[code_pos] = (uint8_t)(i - code_pos);
            code_pos = i;
        }
    }
    out[code_pos] = (uint8_t)(n + 1 - code_pos);
    return n + 1;
}

size_t cnp_cobs_encode(const uint8_t *in, size_t n, uint8_t *out, size_t cap)
{
    if (n > CNP_COBS_MAX_INPUT || cap < n + 1)
        return 0;
    if (n != 0)
        memmove(out + 1, in, n); /* in may be NULL when n is 0, which memmove does not allow */
    return cobs_stuff(out, n);
}

/* Safe in place: every decoded byte is written at least one position behind the byte read. */
int cnp_cobs_decode(const uint8_t *in, size_t n, uint8_t *out, size_t cap)
{
    size_t i = 0, o = 0;
    if (n > 0x7FFF)
        return -1; /* keep the result representable in a 16-bit int (AVR) */
    while (i < n) {
        uint8_t code = in[i++];
        size_t run = (size_t)code - 1u;
        if (code == 0 || run > n - i || o + run > cap)
            return -1;
        while (run--) {
            uint8_t b = in[i++];
            if (b == 0)
                return -1;
            out[o++] = b;
        }
        if (i < n && code != 0xFF) {
            if (o >= cap)
                return -1;
            out[o++] = 0;
        }
    }
    return (int)o;
}

/* ---- frame encoder ------------------------------------------------------------------------ */

size_t cnp_frame_encode(uint8_t msg_id, uint16_t seq, const uint8_t *payload, uint8_t len,
                        uint8_t *out, size_t out_cap)
{
    uint8_t *body = out + 1; /* out[0] becomes the first COBS code byte */
    size_t n = (size_t)CNP_MIN_BODY + len;
    uint16_t crc;

    if (len > CNP_MAX_PAYLOAD || out_cap < n + 2)
        return 0;
    body[0] = CNP_PROTOCOL_VERSION;
    body[1] = msg_id;
    body[2] = (uint8_t)seq;
    body[3] = (uint8_t)(seq >> 8);
    if (len != 0)
        memmove(body + CNP_HEADER_LEN, payload, len); /* payload may be NULL when len is 0 */
    crc = cnp_crc16(body, n - CNP_CRC_LEN);
    body[n - 2] = (uint8_t)crc;
    body[n - 1] = (uint8_t)(crc >> 8);
    n = cobs_stuff(out, n);
    out[n++] = 0x00;
    return n;
}

/* ---- stream decoder -----------------------------------------------------------------------
 * The COBS decoding follows the bytes in: a code byte opens a run (and, unless the previous run
 * was a full 254-byte one, first stands for the zero that ended it), data bytes are copied.
 * Each decoded byte lets the CRC take the one two places behind it, so at the delimiter it
 * covers everything but the last two bytes, the received CRC if the frame is sound. The
 * verdicts and their order are those of decoding the whole frame at the delimiter. */

static void decoder_restart(cnp_decoder_t *d)
{
    d->len = 0;
    d->body_len = 0;
    d->run = 0;
    d->zero_due = false;
    d->crc = CNP_CRC16_INIT;
}

void cnp_decoder_init(cnp_decoder_t *d)
{
    decoder_restart(d);
    d->discarding = false;
    d->version = 0;
    d->msg_id = 0;
    d->seq = 0;
    d->payload = d->buf + CNP_HEADER_LEN;
    d->payload_len = 0;
}

static cnp_dec_status_t decoder_finish(cnp_decoder_t *d)
{
    uint8_t body = d->body_len;
    uint8_t run = d->run;
    uint16_t crc = d->crc;

    decoder_restart(d);
    if (run != 0)
        return CNP_DEC_ERR_COBS; /* the last code byte points past the delimiter */
    if (body > CNP_MAX_BODY)
        return CNP_DEC_ERR_OVERSIZE;
    if (body < CNP_MIN_BODY)
        return CNP_DEC_ERR_TRUNCATED;
    if (crc != (uint16_t)(d->buf[body - 2] | ((uint16_t)d->buf[body - 1] << 8)))
        return CNP_DEC_ERR_CRC;
    d->version = d->buf[0];
    d->msg_id = d->buf[1];
    d->seq = (uint16_t)(d->buf[2] | ((uint16_t)d->buf[3] << 8));
    d->payload = d->buf + CNP_HEADER_LEN;
    d->payload_len = (uint8_t)(body - CNP_MIN_BODY);
    return d->version == CNP_PROTOCOL_VERSION ? CNP_DEC_FRAME : CNP_DEC_ERR_VERSION;
}

cnp_dec_status_t cnp_decoder_feed(cnp_decoder_t *d, uint8_t byte)
{
    if (byte != 0x00) {
        if (d->discarding)
            return CNP_DEC_NONE;
        if (d->len >= sizeof d->buf) {
            /* Report once, now; the tail up to the next delimiter is noise. */
            d->discarding = true;
            decoder_restart(d);
            return CNP_DEC_ERR_OVERSIZE;
        }
        d->len++;
        if (d->run != 0) {
            d->run--;
        } else {
            bool zero = d->zero_due;
            d->zero_due = byte != 0xFF;
            d->run = (uint8_t)(byte - 1u);
            if (!zero)
                return CNP_DEC_NONE;
            byte = 0;
        }
        /* At most one decoded byte per encoded byte after the first: body_len < len. */
        uint8_t k = d->body_len;
        if (k >= 2)
            d->crc = cnp_crc16_update(d->crc, d->buf[k - 2]);
        d->buf[k] = byte;
        d->body_len = (uint8_t)(k + 1);
        return CNP_DEC_NONE;
    }
    if (d->discarding) {
        d->discarding = false;
        return CNP_DEC_NONE;
    }
    if (d->len == 0)
        return CNP_DEC_NONE; /* empty frame: a sender's resync delimiter */
    return decoder_finish(d);
}
