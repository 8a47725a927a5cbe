/* Nexus board serial protocol v1: the C codec. See nx_codec.h and ../../docs/protocol.md. */
#include "nx_codec.h"

#include <string.h>

uint16_t nx_crc16(const uint8_t *data, uint8_t len)
{
    uint16_t crc = 0xFFFFu;
    uint8_t i, bit;
    for (i = 0; i < len; ++i) {
        crc ^= (uint16_t)((uint16_t)data[i] << 8);
        for (bit = 0; bit < 8; ++bit)
            crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
    }
    return crc;
}

uint8_t nx_cobs_encode(const uint8_t *in, uint8_t len, uint8_t *out)
{
    uint8_t code_at = 0, o = 1, code = 1, i;
    for (i = 0; i < len; ++i) {
        if (in[i] == 0) {
            out[code_at] = code;
            code_at = o++;
            code = 1;
        } else {
            out[o++] = in[i];
            if (++code == 0xFF) {
                out[code_at] = code;
                code_at = o++;
                code = 1;
            }
        }
    }
    out[code_at] = code;
    return o;
}

uint8_t nx_encode(uint8_t version, uint8_t type, uint8_t seq, const uint8_t *payload, uint8_t len,
                  uint8_t *out)
{
    uint8_t raw[NX_MAX_RAW];
    uint16_t crc;
    uint8_t n;
    if (len > NX_MAX_PAYLOAD || version > 7u || type > 31u)
        return 0;
    raw[0] = (uint8_t)((version << 5) | type);
    raw[1] = seq;
    if (len)
        memcpy(raw + 2, payload, len);
    crc = nx_crc16(raw, (uint8_t)(len + 2u));
    raw[len + 2u] = (uint8_t)(crc & 0xFFu);
    raw[len + 3u] = (uint8_t)(crc >> 8);
    n = nx_cobs_encode(raw, (uint8_t)(len + 4u), out);
    out[n++] = 0;
    return n;
}

void nx_decoder_init(nx_decoder_t *d)
{
    memset(d, 0, sizeof *d);
}

static uint8_t finish(nx_decoder_t *d, nx_frame_t *out)
{
    uint8_t raw[NX_MAX_RAW];
    uint8_t i = 0, o = 0, n = d->n, code, k;
    uint16_t crc;
    d->n = 0;
    while (i < n) {
        code = d->buf[i];
        if ((uint16_t)i + code > n) {
            ++d->framing_errors;
            return NX_EV_FRAMING_ERROR;
        }
        for (k = 1; k < code; ++k)
            raw[o++] = d->buf[i + k]; /* o < n <= 31 and raw holds 30: see below */
        i = (uint8_t)(i + code);
        if (code != 0xFF && i < n)
            raw[o++] = 0;
    }
    /* COBS never decodes to more bytes than it was given minus one: o <= n - 1 <= 30. */
    if (o < 4) {
        ++d->framing_errors;
        return NX_EV_FRAMING_ERROR;
    }
    crc = nx_crc16(raw, (uint8_t)(o - 2u));
    if ((uint8_t)(crc & 0xFFu) != raw[o - 2u] || (uint8_t)(crc >> 8) != raw[o - 1u]) {
        ++d->crc_errors;
        return NX_EV_CRC_ERROR;
    }
    out->version = (uint8_t)(raw[0] >> 5);
    out->type = (uint8_t)(raw[0] & 0x1Fu);
    out->seq = raw[1];
    out->len = (uint8_t)(o - 4u);
    if (out->len)
        memcpy(out->payload, raw + 2, out->len);
    ++d->frames;
    return NX_EV_FRAME;
}

uint8_t nx_decoder_feed(nx_decoder_t *d, uint8_t byte, nx_frame_t *out)
{
    if (byte == 0) {
        if (d->overflow) {
            d->overflow = 0;
            d->n = 0;
            ++d->oversize;
            return NX_EV_OVERSIZE;
        }
        if (d->n == 0)
            return NX_EV_NONE; /* empty block: idle / flush, not an error */
        return finish(d, out);
    }
    if (d->overflow)
        return NX_EV_NONE;
    if (d->n >= NX_MAX_ENCODED) {
        d->overflow = 1;
        d->n = 0;
        return NX_EV_NONE;
    }
    d->buf[d->n++] = byte;
    return NX_EV_NONE;
}

int8_t nx_payload_length(uint8_t type)
{
    switch (type) {
    case NX_HELLO:
    case NX_ESTOP:
    case NX_CLEAR:
        return 0;
    case NX_VERSION:
        return (int8_t)NX_LEN_VERSION;
    case NX_SET_WHEEL_SPEEDS:
    case NX_SET_PWM:
        return (int8_t)NX_LEN_QUAD;
    case NX_SET_PID:
        return (int8_t)NX_LEN_PID;
    case NX_SET_STREAM:
        return (int8_t)NX_LEN_STREAM;
    case NX_FEEDBACK:
        return (int8_t)NX_LEN_FEEDBACK;
    case NX_ACK:
        return (int8_t)NX_LEN_ACK;
    case NX_NAK:
        return (int8_t)NX_LEN_NAK;
    default:
        return -1;
    }
}

uint8_t nx_check(const nx_frame_t *f)
{
    int8_t len;
    if (f->version != NX_PROTOCOL_VERSION)
        return NX_NAK_BAD_VERSION;
    len = nx_payload_length(f->type);
    if (len < 0)
        return NX_NAK_UNKNOWN_TYPE;
    if ((uint8_t)len != f->len)
        return NX_NAK_BAD_LENGTH;
    return 0;
}

/* little-endian helpers */
static void put16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)(v >> 8);
}
static uint16_t get16(const uint8_t *p)
{
    return (uint16_t)(p[0] | ((uint16_t)p[1] << 8));
}
static void put32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)((v >> 8) & 0xFFu);
    p[2] = (uint8_t)((v >> 16) & 0xFFu);
    p[3] = (uint8_t)(v >> 24);
}
static uint32_t get32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}
static int16_t as_i16(uint16_t v)
{
    return (v & 0x8000u) ? (int16_t)(-(int16_t)(uint16_t)(~v) - 1) : (int16_t)v;
}
static int32_t as_i32(uint32_t v)
{
    return (v & 0x80000000ul) ? (int32_t)(-(int32_t)(uint32_t)(~v) - 1) : (int32_t)v;
}

uint8_t nx_pack_version(const nx_version_t *m, uint8_t *p)
{
    p[0] = m->firmware[0];
    p[1] = m->firmware[1];
    p[2] = m->firmware[2];
    p[3] = m->protocol;
    put16(p + 4, m->counts_per_turn);
    return NX_LEN_VERSION;
}

void nx_unpack_version(const uint8_t *p, nx_version_t *m)
{
    m->firmware[0] = p[0];
    m->firmware[1] = p[1];
    m->firmware[2] = p[2];
    m->protocol = p[3];
    m->counts_per_turn = get16(p + 4);
}

uint8_t nx_pack_quad(const nx_quad_t *m, uint8_t *p)
{
    uint8_t i;
    for (i = 0; i < 4; ++i)
        put16(p + 2 * i, (uint16_t)m->v[i]);
    return NX_LEN_QUAD;
}

void nx_unpack_quad(const uint8_t *p, nx_quad_t *m)
{
    uint8_t i;
    for (i = 0; i < 4; ++i)
        m->v[i] = as_i16(get16(p + 2 * i));
}

static void put_float(uint8_t *p, float f)
{
    uint32_t bits;
    memcpy(&bits, &f, 4); /* IEEE-754 binary32 on the AVR and on the host */
    put32(p, bits);
}
static float get_float(const uint8_t *p)
{
    uint32_t bits = get32(p);
    float f;
    memcpy(&f, &bits, 4);
    return f;
}

uint8_t nx_pack_pid(const nx_pid_t *m, uint8_t *p)
{
    put_float(p, m->kp);
    put_float(p + 4, m->ki);
    put_float(p + 8, m->kd);
    return NX_LEN_PID;
}

void nx_unpack_pid(const uint8_t *p, nx_pid_t *m)
{
    m->kp = get_float(p);
    m->ki = get_float(p + 4);
    m->kd = get_float(p + 8);
}

uint8_t nx_pack_stream(uint16_t period_ms, uint8_t *p)
{
    put16(p, period_ms);
    return NX_LEN_STREAM;
}

uint16_t nx_unpack_stream(const uint8_t *p)
{
    return get16(p);
}

/* one 12-bit FEEDBACK speed field: the speed as signed 11 bits, the runaway bit on top */
static uint16_t speed_field(int16_t v, uint8_t runaway_bit)
{
    if (v > NX_FEEDBACK_SPEED_MAX)
        v = NX_FEEDBACK_SPEED_MAX;
    if (v < -NX_FEEDBACK_SPEED_MAX)
        v = -NX_FEEDBACK_SPEED_MAX;
    return (uint16_t)(((uint16_t)v & 0x7FFu) | (runaway_bit ? 0x800u : 0u));
}
static int16_t field_speed(uint16_t v)
{
    v &= 0x7FFu;
    return (v & 0x400u) ? (int16_t)((int16_t)v - 0x800) : (int16_t)v;
}

uint8_t nx_pack_feedback(const nx_feedback_t *m, uint8_t *p)
{
    uint8_t i;
    uint32_t w;
    put16(p, m->time_ms);
    for (i = 0; i < 4; ++i)
        put32(p + 2 + 4 * i, (uint32_t)m->counts[i]);
    for (i = 0; i < 2; ++i) {
        w = (uint32_t)speed_field(m->cspeed[2 * i], (uint8_t)((m->runaway >> (2 * i)) & 1u)) |
            ((uint32_t)speed_field(m->cspeed[2 * i + 1], (uint8_t)((m->runaway >> (2 * i + 1)) & 1u)) << 12);
        p[18 + 3 * i] = (uint8_t)(w & 0xFFu);
        p[19 + 3 * i] = (uint8_t)((w >> 8) & 0xFFu);
        p[20 + 3 * i] = (uint8_t)((w >> 16) & 0xFFu);
    }
    p[24] = m->status;
    p[25] = m->battery;
    return NX_LEN_FEEDBACK;
}

void nx_unpack_feedback(const uint8_t *p, nx_feedback_t *m)
{
    uint8_t i;
    uint32_t w;
    m->time_ms = get16(p);
    for (i = 0; i < 4; ++i)
        m->counts[i] = as_i32(get32(p + 2 + 4 * i));
    m->runaway = 0;
    for (i = 0; i < 2; ++i) {
        w = (uint32_t)p[18 + 3 * i] | ((uint32_t)p[19 + 3 * i] << 8) | ((uint32_t)p[20 + 3 * i] << 16);
        m->cspeed[2 * i] = field_speed((uint16_t)(w & 0xFFFu));
        m->cspeed[2 * i + 1] = field_speed((uint16_t)((w >> 12) & 0xFFFu));
        m->runaway |= (uint8_t)((((w >> 11) & 1u) | (((w >> 23) & 1u) << 1)) << (2 * i));
    }
    m->status = p[24];
    m->battery = p[25];
}

uint8_t nx_pack_ack(uint8_t seq, uint8_t *p)
{
    p[0] = seq;
    return NX_LEN_ACK;
}

uint8_t nx_pack_nak(uint8_t seq, uint8_t error, uint8_t *p)
{
    p[0] = seq;
    p[1] = error;
    return NX_LEN_NAK;
}
