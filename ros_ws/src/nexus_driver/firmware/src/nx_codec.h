/* Nexus board serial protocol v2: the C codec (portable C99, also valid C++; no allocation, no
 * floats except SET_PID's gains). The same protocol as nexus_driver/protocol.py; both are checked
 * against protocol/test_vectors.txt. Wire format: ../../docs/protocol.md
 *
 *   COBS( H0 = version << 5 | type, H1 = seq, payload[0..26], crc16 LE ) 0x00,  <= 32 bytes
 */
#ifndef NX_CODEC_H
#define NX_CODEC_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define NX_PROTOCOL_VERSION 2u
#define NX_MAX_FRAME 32u   /* on the wire, delimiter included */
#define NX_MAX_ENCODED 31u /* COBS block without the delimiter */
#define NX_MAX_RAW 30u     /* header + payload + CRC */
#define NX_MAX_PAYLOAD 26u

/* message types (5 bits) */
enum {
    NX_HELLO = 0x01,
    NX_SET_WHEEL_SPEEDS = 0x02,
    NX_SET_PWM = 0x03,
    NX_SET_PID = 0x04,
    NX_SET_STREAM = 0x05,
    NX_ESTOP = 0x06,
    NX_CLEAR = 0x07,
    NX_VERSION = 0x11,
    NX_FEEDBACK = 0x12,
    NX_ACK = 0x13,
    NX_NAK = 0x14
};

/* NAK error codes */
enum {
    NX_NAK_BAD_VERSION = 1,
    NX_NAK_BAD_LENGTH = 2,
    NX_NAK_UNKNOWN_TYPE = 3,
    NX_NAK_VALUE_OUT_OF_RANGE = 4,
    NX_NAK_ESTOP_ACTIVE = 5,
    NX_NAK_NOT_A_COMMAND = 6,
    NX_NAK_NOT_READY = 7,
    NX_NAK_RUNAWAY = 8
};

/* FEEDBACK status flags */
enum {
    NX_ST_WATCHDOG = 0x01,
    NX_ST_ESTOP = 0x02,
    NX_ST_PWM_MODE = 0x04,
    NX_ST_SATURATED = 0x08,
    NX_ST_LOW_BATTERY = 0x10,
    NX_ST_RX_ERROR = 0x20,
    NX_ST_BOOTED = 0x40,
    NX_ST_WDT_RESET = 0x80
};

/* board-side limits */
#define NX_MAX_SPEED_MRAD 15000
#define NX_MAX_DUTY_PERMILLE 1000
#define NX_MAX_PID_GAIN 1000.0f
#define NX_MIN_STREAM_MS 10u
#define NX_MAX_STREAM_MS 10000u
#define NX_COMMAND_TIMEOUT_MS 250u
/* FEEDBACK measured speeds: signed 11 bits in 0.02 rad/s (+-20.46 rad/s), bit 11 of each 12-bit
 * field is that wheel's RUNAWAY latch */
#define NX_FEEDBACK_SPEED_PER_RAD_S 50.0f
#define NX_FEEDBACK_SPEED_MAX 1023

/* payload lengths */
#define NX_LEN_VERSION 6u
#define NX_LEN_QUAD 8u
#define NX_LEN_PID 12u
#define NX_LEN_STREAM 2u
#define NX_LEN_FEEDBACK 26u
#define NX_LEN_ACK 1u
#define NX_LEN_NAK 2u

typedef struct {
    uint8_t version;
    uint8_t type;
    uint8_t seq;
    uint8_t len; /* payload bytes */
    uint8_t payload[NX_MAX_PAYLOAD];
} nx_frame_t;

/* decoder events */
enum { NX_EV_NONE = 0, NX_EV_FRAME, NX_EV_CRC_ERROR, NX_EV_FRAMING_ERROR, NX_EV_OVERSIZE };

typedef struct {
    uint8_t buf[NX_MAX_ENCODED];
    uint8_t n;
    uint8_t overflow;
    uint16_t frames;
    uint16_t crc_errors;
    uint16_t framing_errors;
    uint16_t oversize;
} nx_decoder_t;

typedef struct {
    uint8_t firmware[3];
    uint8_t protocol;
    uint16_t counts_per_turn;
} nx_version_t;

typedef struct {
    int16_t v[4]; /* SET_WHEEL_SPEEDS: mrad/s; SET_PWM: 1/1000 duty; order FL, FR, RL, RR */
} nx_quad_t;

typedef struct {
    float kp, ki, kd;
} nx_pid_t;

typedef struct {
    uint16_t time_ms;   /* low 16 bits of the ms clock */
    int32_t counts[4];
    int16_t cspeed[4];  /* 0.02 rad/s, saturated to +-1023 by the packer */
    uint8_t status;
    uint8_t runaway;    /* bit w (0 FL .. 3 RR): wheel w stopped by the runaway guard */
    uint8_t battery;    /* 100 mV units, 0 = not measured */
} nx_feedback_t;

uint16_t nx_crc16(const uint8_t *data, uint8_t len); /* CRC-16/CCITT-FALSE */

/* COBS-encode in[0..len) (len <= 254) into out; returns bytes written (len + 1), no delimiter. */
uint8_t nx_cobs_encode(const uint8_t *in, uint8_t len, uint8_t *out);

/* Frame one message: out must hold NX_MAX_FRAME bytes. Returns the wire length (delimiter
 * included), 0 if len > NX_MAX_PAYLOAD or the header values do not fit. */
uint8_t nx_encode(uint8_t version, uint8_t type, uint8_t seq, const uint8_t *payload, uint8_t len,
                  uint8_t *out);

void nx_decoder_init(nx_decoder_t *d);
/* Feed one byte; returns an NX_EV_*. On NX_EV_FRAME *out holds a CRC-valid frame (check its
 * content with nx_check). Never fails on any input; memory is bounded. */
uint8_t nx_decoder_feed(nx_decoder_t *d, uint8_t byte, nx_frame_t *out);

/* Payload length of a type, or -1 if the type is unknown. */
int8_t nx_payload_length(uint8_t type);
/* 0 if the frame is a well-formed message of our version, else the NAK code
 * (BAD_VERSION, UNKNOWN_TYPE, BAD_LENGTH, in that order). */
uint8_t nx_check(const nx_frame_t *f);

/* Packers return the payload length; unpackers expect a frame that passed nx_check. */
uint8_t nx_pack_version(const nx_version_t *m, uint8_t *p);
void nx_unpack_version(const uint8_t *p, nx_version_t *m);
uint8_t nx_pack_quad(const nx_quad_t *m, uint8_t *p);
void nx_unpack_quad(const uint8_t *p, nx_quad_t *m);
uint8_t nx_pack_pid(const nx_pid_t *m, uint8_t *p);
void nx_unpack_pid(const uint8_t *p, nx_pid_t *m);
uint8_t nx_pack_stream(uint16_t period_ms, uint8_t *p);
uint16_t nx_unpack_stream(const uint8_t *p);
uint8_t nx_pack_feedback(const nx_feedback_t *m, uint8_t *p);
void nx_unpack_feedback(const uint8_t *p, nx_feedback_t *m);
uint8_t nx_pack_ack(uint8_t seq, uint8_t *p);
uint8_t nx_pack_nak(uint8_t seq, uint8_t error, uint8_t *p);

#ifdef __cplusplus
}
#endif

#endif /* NX_CODEC_H */
