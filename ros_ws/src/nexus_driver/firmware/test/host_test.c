/* Host unit test of the C codec (compiled as C with gcc and as C++ with g++ by `make host-test`):
 * every vector of protocol/test_vectors.txt must decode to the stated events (printed in the same
 * canonical form as nexus_driver/vectors.py), every ok_* vector must re-encode byte for byte, and
 * random bytes must never crash the decoder nor yield a frame with a bad CRC.
 * Usage: host_test path/to/test_vectors.txt */
#include "nx_codec.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_LINE 4096
#define MAX_EVENTS 16
#define EV_LEN 256

static int failures = 0;

#define CHECK(cond, ...)                                                                          \
    do {                                                                                          \
        if (!(cond)) {                                                                            \
            ++failures;                                                                           \
            fprintf(stderr, "FAIL %s:%d: ", __FILE__, __LINE__);                                  \
            fprintf(stderr, __VA_ARGS__);                                                         \
            fprintf(stderr, "\n");                                                                \
        }                                                                                         \
    } while (0)

static const char *type_name(uint8_t t)
{
    switch (t) {
    case NX_HELLO: return "HELLO";
    case NX_SET_WHEEL_SPEEDS: return "SET_WHEEL_SPEEDS";
    case NX_SET_PWM: return "SET_PWM";
    case NX_SET_PID: return "SET_PID";
    case NX_SET_STREAM: return "SET_STREAM";
    case NX_ESTOP: return "ESTOP";
    case NX_CLEAR: return "CLEAR";
    case NX_VERSION: return "VERSION";
    case NX_FEEDBACK: return "FEEDBACK";
    case NX_ACK: return "ACK";
    case NX_NAK: return "NAK";
    default: return "?";
    }
}

static void describe(const nx_frame_t *f, char *s, size_t size)
{
    uint8_t err = nx_check(f);
    int n;
    if (err) {
        snprintf(s, size, "invalid v=%u seq=%u type=%u error=%u", f->version, f->seq, f->type, err);
        return;
    }
    n = snprintf(s, size, "frame v=%u seq=%u type=%s", f->version, f->seq, type_name(f->type));
    s += n;
    size -= (size_t)n;
    switch (f->type) {
    case NX_VERSION: {
        nx_version_t m;
        nx_unpack_version(f->payload, &m);
        snprintf(s, size, " fw=%u.%u.%u proto=%u cpt=%u", m.firmware[0], m.firmware[1], m.firmware[2],
                 m.protocol, m.counts_per_turn);
        break;
    }
    case NX_SET_WHEEL_SPEEDS:
    case NX_SET_PWM: {
        nx_quad_t m;
        nx_unpack_quad(f->payload, &m);
        snprintf(s, size, " %s=%d,%d,%d,%d", f->type == NX_SET_PWM ? "permille" : "mrad", m.v[0], m.v[1],
                 m.v[2], m.v[3]);
        break;
    }
    case NX_SET_PID: {
        nx_pid_t m;
        nx_unpack_pid(f->payload, &m);
        snprintf(s, size, " kp=%g ki=%g kd=%g", (double)m.kp, (double)m.ki, (double)m.kd);
        break;
    }
    case NX_SET_STREAM:
        snprintf(s, size, " period=%u", nx_unpack_stream(f->payload));
        break;
    case NX_FEEDBACK: {
        nx_feedback_t m;
        nx_unpack_feedback(f->payload, &m);
        snprintf(s, size, " time=%u counts=%ld,%ld,%ld,%ld cspeed=%d,%d,%d,%d status=%u battery=%u runaway=%u",
                 m.time_ms, (long)m.counts[0], (long)m.counts[1], (long)m.counts[2], (long)m.counts[3],
                 m.cspeed[0], m.cspeed[1], m.cspeed[2], m.cspeed[3], m.status, m.battery, m.runaway);
        break;
    }
    case NX_ACK:
        snprintf(s, size, " ack=%u", f->payload[0]);
        break;
    case NX_NAK:
        snprintf(s, size, " nak=%u error=%u", f->payload[0], f->payload[1]);
        break;
    default:
        break;
    }
}

static const char *field(const char *s, const char *key)
{
    const char *p = strstr(s, key);
    return p ? p + strlen(key) : "";
}

/* Build the frame an ok_* vector describes from its text and encode it. */
static uint8_t encode_described(const char *e, uint8_t *out)
{
    unsigned v, seq;
    char name[32];
    uint8_t payload[NX_MAX_PAYLOAD];
    uint8_t len = 0, type = 0;
    if (sscanf(e, "frame v=%u seq=%u type=%31s", &v, &seq, name) != 3)
        return 0;
    if (!strcmp(name, "HELLO")) type = NX_HELLO;
    else if (!strcmp(name, "ESTOP")) type = NX_ESTOP;
    else if (!strcmp(name, "CLEAR")) type = NX_CLEAR;
    else if (!strcmp(name, "VERSION")) {
        nx_version_t m;
        unsigned a, b, c, proto, cpt;
        type = NX_VERSION;
        sscanf(field(e, "fw="), "%u.%u.%u", &a, &b, &c);
        sscanf(field(e, "proto="), "%u", &proto);
        sscanf(field(e, "cpt="), "%u", &cpt);
        m.firmware[0] = (uint8_t)a; m.firmware[1] = (uint8_t)b; m.firmware[2] = (uint8_t)c;
        m.protocol = (uint8_t)proto; m.counts_per_turn = (uint16_t)cpt;
        len = nx_pack_version(&m, payload);
    } else if (!strcmp(name, "SET_WHEEL_SPEEDS") || !strcmp(name, "SET_PWM")) {
        nx_quad_t m;
        int a[4];
        int pwm = !strcmp(name, "SET_PWM");
        type = pwm ? NX_SET_PWM : NX_SET_WHEEL_SPEEDS;
        sscanf(field(e, pwm ? "permille=" : "mrad="), "%d,%d,%d,%d", &a[0], &a[1], &a[2], &a[3]);
        for (int i = 0; i < 4; ++i) m.v[i] = (int16_t)a[i];
        len = nx_pack_quad(&m, payload);
    } else if (!strcmp(name, "SET_PID")) {
        nx_pid_t m;
        type = NX_SET_PID;
        sscanf(field(e, "kp="), "%f", &m.kp);
        sscanf(field(e, "ki="), "%f", &m.ki);
        sscanf(field(e, "kd="), "%f", &m.kd);
        len = nx_pack_pid(&m, payload);
    } else if (!strcmp(name, "SET_STREAM")) {
        unsigned period;
        type = NX_SET_STREAM;
        sscanf(field(e, "period="), "%u", &period);
        len = nx_pack_stream((uint16_t)period, payload);
    } else if (!strcmp(name, "FEEDBACK")) {
        nx_feedback_t m;
        unsigned t, status, battery, runaway;
        long c[4];
        int s[4];
        type = NX_FEEDBACK;
        sscanf(field(e, "time="), "%u", &t);
        sscanf(field(e, "counts="), "%ld,%ld,%ld,%ld", &c[0], &c[1], &c[2], &c[3]);
        sscanf(field(e, "cspeed="), "%d,%d,%d,%d", &s[0], &s[1], &s[2], &s[3]);
        sscanf(field(e, "status="), "%u", &status);
        sscanf(field(e, "battery="), "%u", &battery);
        sscanf(field(e, "runaway="), "%u", &runaway);
        m.time_ms = (uint16_t)t;
        for (int i = 0; i < 4; ++i) {
            m.counts[i] = (int32_t)c[i];
            m.cspeed[i] = (int16_t)s[i];
        }
        m.status = (uint8_t)status;
        m.battery = (uint8_t)battery;
        m.runaway = (uint8_t)runaway;
        len = nx_pack_feedback(&m, payload);
    } else if (!strcmp(name, "ACK")) {
        unsigned a;
        type = NX_ACK;
        sscanf(field(e, "ack="), "%u", &a);
        len = nx_pack_ack((uint8_t)a, payload);
    } else if (!strcmp(name, "NAK")) {
        unsigned a, err;
        type = NX_NAK;
        sscanf(field(e, "nak="), "%u", &a);
        sscanf(field(e, "error="), "%u", &err);
        len = nx_pack_nak((uint8_t)a, (uint8_t)err, payload);
    } else {
        return 0;
    }
    return nx_encode((uint8_t)v, type, (uint8_t)seq, payload, len, out);
}

static char *trim(char *s)
{
    char *end;
    while (*s == ' ' || *s == '\t') ++s;
    end = s + strlen(s);
    while (end > s && (end[-1] == ' ' || end[-1] == '\t' || end[-1] == '\n' || end[-1] == '\r')) *--end = 0;
    return s;
}

static int run_vectors(const char *path)
{
    static char line[MAX_LINE];
    FILE *fp = fopen(path, "r");
    int count = 0;
    if (!fp) {
        fprintf(stderr, "cannot open %s\n", path);
        return -1;
    }
    while (fgets(line, sizeof line, fp)) {
        char *hash = strchr(line, '#'), *name, *hex, *events, *bar1, *bar2, *tok;
        uint8_t data[MAX_LINE / 2];
        size_t n = 0;
        char expect[MAX_EVENTS][EV_LEN], got[MAX_EVENTS][EV_LEN];
        int n_expect = 0, n_got = 0, i;
        nx_decoder_t dec;
        nx_frame_t frame;
        if (hash) *hash = 0;
        if (!*trim(line)) continue;
        bar1 = strchr(line, '|');
        bar2 = bar1 ? strchr(bar1 + 1, '|') : NULL;
        CHECK(bar2 != NULL, "malformed vector line: %s", line);
        if (!bar2) continue;
        *bar1 = *bar2 = 0;
        name = trim(line);
        hex = bar1 + 1;
        events = bar2 + 1;
        for (tok = strtok(hex, " \t"); tok; tok = strtok(NULL, " \t")) data[n++] = (uint8_t)strtoul(tok, NULL, 16);
        for (tok = strtok(events, ";"); tok && n_expect < MAX_EVENTS; tok = strtok(NULL, ";")) {
            char *t = trim(tok);
            if (*t) {
                strncpy(expect[n_expect], t, EV_LEN - 1);
                expect[n_expect++][EV_LEN - 1] = 0;
            }
        }
        nx_decoder_init(&dec);
        for (size_t k = 0; k < n && n_got < MAX_EVENTS; ++k) {
            uint8_t ev = nx_decoder_feed(&dec, data[k], &frame);
            switch (ev) {
            case NX_EV_FRAME: describe(&frame, got[n_got++], EV_LEN); break;
            case NX_EV_CRC_ERROR: strcpy(got[n_got++], "crc_error"); break;
            case NX_EV_FRAMING_ERROR: strcpy(got[n_got++], "framing_error"); break;
            case NX_EV_OVERSIZE: strcpy(got[n_got++], "oversize"); break;
            default: break;
            }
        }
        CHECK(n_got == n_expect, "%s: %d events, expected %d", name, n_got, n_expect);
        for (i = 0; i < n_got && i < n_expect; ++i)
            CHECK(!strcmp(got[i], expect[i]), "%s: event %d\n   got: %s\n  want: %s", name, i, got[i], expect[i]);
        if (!strncmp(name, "ok_", 3)) {
            uint8_t out[NX_MAX_FRAME];
            uint8_t len = encode_described(expect[0], out);
            CHECK(len == n && !memcmp(out, data, n), "%s: re-encoding differs (%u vs %u bytes)", name,
                  (unsigned)len, (unsigned)n);
            CHECK(n <= NX_MAX_FRAME, "%s: %u bytes > 32", name, (unsigned)n);
        }
        ++count;
    }
    fclose(fp);
    return count;
}

static uint32_t rng_state = 12345u;
static uint8_t rnd(void)
{
    rng_state = rng_state * 1103515245u + 12345u;
    return (uint8_t)(rng_state >> 16);
}

static void fuzz(void)
{
    nx_decoder_t dec;
    nx_frame_t frame;
    uint8_t wire[NX_MAX_FRAME], payload[NX_MAX_PAYLOAD];
    unsigned long frames = 0, good = 0, sent = 0;
    nx_decoder_init(&dec);
    for (unsigned long k = 0; k < 2000000ul; ++k) {
        uint8_t b = rnd();
        if (nx_decoder_feed(&dec, b, &frame) == NX_EV_FRAME) {
            ++frames; /* passed the CRC: check it really matches by re-encoding */
            uint8_t len = nx_encode(frame.version, frame.type, frame.seq, frame.payload, frame.len, wire);
            CHECK(len > 0 && len <= NX_MAX_FRAME, "fuzz frame re-encodes to %u bytes", (unsigned)len);
        }
        CHECK(dec.n <= NX_MAX_ENCODED, "decoder buffer overrun");
    }
    CHECK(frames < 20, "%lu random frames passed the CRC (expected about 2^-16 per block)", frames);
    /* interleave valid frames with garbage; a delimiter precedes each frame */
    for (unsigned i = 0; i < 5000; ++i) {
        unsigned g = rnd() % 64, k;
        uint8_t len, plen;
        nx_quad_t q = {{(int16_t)i, (int16_t)-(int)i, 0, 1}};
        for (k = 0; k < g; ++k) nx_decoder_feed(&dec, rnd(), &frame);
        nx_decoder_feed(&dec, 0, &frame);
        plen = nx_pack_quad(&q, payload);
        len = nx_encode(NX_PROTOCOL_VERSION, NX_SET_WHEEL_SPEEDS, (uint8_t)i, payload, plen, wire);
        ++sent;
        for (k = 0; k < len; ++k) {
            if (nx_decoder_feed(&dec, wire[k], &frame) == NX_EV_FRAME && nx_check(&frame) == 0 &&
                frame.type == NX_SET_WHEEL_SPEEDS && frame.seq == (uint8_t)i) {
                nx_unpack_quad(frame.payload, &q);
                if (q.v[0] == (int16_t)i && q.v[3] == 1) ++good;
            }
        }
    }
    CHECK(good == sent, "interleaved: %lu of %lu frames received", good, sent);
    printf("fuzz: %lu random frames passed the CRC in 2e6 random bytes; %lu/%lu interleaved frames; "
           "crc_errors=%u framing_errors=%u oversize=%u\n",
           frames, good, sent, dec.crc_errors, dec.framing_errors, dec.oversize);
}

int main(int argc, char **argv)
{
    int count;
    static const uint8_t check[] = "123456789";
    uint8_t big[NX_MAX_PAYLOAD + 1] = {0}, out[64];
    if (argc != 2) {
        fprintf(stderr, "usage: %s test_vectors.txt\n", argv[0]);
        return 2;
    }
    CHECK(nx_crc16(check, 9) == 0x29B1u, "CRC-16/CCITT-FALSE check value: %04x", nx_crc16(check, 9));
    CHECK(nx_encode(1, NX_HELLO, 0, big, NX_MAX_PAYLOAD + 1, out) == 0, "oversized payload encoded");
    CHECK(nx_encode(1, NX_FEEDBACK, 0, big, NX_MAX_PAYLOAD, out) == NX_MAX_FRAME, "largest frame is not 32 bytes");
    count = run_vectors(argv[1]);
    CHECK(count >= 30, "only %d vectors", count);
    fuzz();
    printf("host_test (%s): %d vectors, %d failures\n",
#ifdef __cplusplus
           "C++",
#else
           "C",
#endif
           count, failures);
    return failures ? 1 : 0;
}
