/* hsp-kit robot protocol: frames, CRC, the paper's move packet, status.
 *
 * One C file (hsp_proto.c) shared by the robot firmware, the RF controller firmware and a native
 * host build (libhsp_proto.so, driven by tests/test_firmware.py over every golden vector in
 * data/protocol/golden_vectors.json). It mirrors hsp_lib/robot/protocol.py check for check; the tables
 * are in docs/protocol.md.
 *
 * Frame: '$' id(2 hex) seq(4 hex) type payload '*' CRC-16/CCITT-FALSE(4 hex) '\n', at most 64 bytes;
 * a reply (A, N, R) carries the echo of its request's CRC (4 hex) ahead of its payload (protocol
 * version 2). The broadcast id FF carries only X (emergency stop of every robot) and C (set a
 * robot's id, addressed by its serial).
 * No heap, no stdio: plain byte loops that fit an ATmega328P.
 */
#ifndef HSP_PROTO_H
#define HSP_PROTO_H

#include <stdint.h>

#define HSP_VERSION       2
#define HSP_MAX_FRAME     64      /* bytes, newline included */
#define HSP_MAX_PAYLOAD   38      /* the status payload (a reply's echo not counted) */
#define HSP_ECHO_LEN      4       /* hex digits of the request's CRC at the head of a reply */
#define HSP_BROADCAST     0xFF    /* the id of X and C */
#define HSP_DEFAULT_ID    0x01    /* the id of a robot whose EEPROM holds none */
#define HSP_CFG_PREPARE_LEN 16    /* 'P' "HSPID" serial(8 hex) id(2 hex) */
#define HSP_CFG_COMMIT_LEN  20    /* 'C' "HSPID" serial(8 hex) id(2 hex) prepare CRC(4 hex) */
#define HSP_MAX_MOVES     16
#define HSP_STATUS_LEN    38
#define HSP_SESSION_LEN   4       /* hex digits of the session at the head of M and S payloads */

/* byte offsets in a frame line: '$' id(2) seq(4) type payload '*' crc(4) '\n' */
#define HSP_OFF_ID        1
#define HSP_OFF_SEQ       3
#define HSP_OFF_TYPE      7
#define HSP_OFF_PAYLOAD   8
#define HSP_TRAILER       6       /* '*', 4 CRC digits, '\n' */
#define HSP_MIN_FRAME     13      /* '$' id seq type '*' crc, no payload, no newline */

/* byte offsets in the status payload */
#define HSP_ST_STATE      0
#define HSP_ST_KNOWN      1
#define HSP_ST_LAST_SEQ   2
#define HSP_ST_SESSION    6
#define HSP_ST_LINEAR     10
#define HSP_ST_LATERAL    18
#define HSP_ST_ROTATION   26
#define HSP_ST_REJECTED   34

/* byte offsets in the paper's move packet (after the session in an M payload) */
#define HSP_PK_LINEAR     0
#define HSP_PK_ROTATION   4
#define HSP_PK_STANDBY    8
#define HSP_PK_PWM        11
#define HSP_PK_MODE       14
#define HSP_PK_MOVES      15
#define HSP_PK_MIN        16
#define HSP_PK_MAX        31

/* decode results: the reasons of hsp_lib.robot.protocol.ProtocolError */
enum {
    HSP_OK = 0,
    HSP_ERR_CRC = 1,
    HSP_ERR_FORMAT = 2,
    HSP_ERR_LENGTH = 3,
    HSP_ERR_FIELD = 4
};

/* move codes (docs/protocol.md) */
enum {
    HSP_MOVE_STOP = 0, HSP_MOVE_FORWARD = 1, HSP_MOVE_TURN_LEFT = 2, HSP_MOVE_TURN_RIGHT = 3,
    HSP_MOVE_BACKWARD = 4, HSP_MOVE_STRAFE_LEFT = 5, HSP_MOVE_STRAFE_RIGHT = 6
};

#define HSP_MODE_CONTINUOUS 0
#define HSP_MODE_DISCRETE   1

typedef struct {
    uint8_t  id;
    uint16_t seq;
    char     type;                          /* 'M' 'S' 'Q' 'X' 'C' (host), 'A' 'N' 'R' (robot) */
    uint8_t  payload_len;
    char     payload[HSP_MAX_PAYLOAD + 1];  /* NUL-terminated copy (a reply's echo not included) */
    uint16_t session;                       /* M and S: the session they carry; else 0 */
    uint16_t echo;                          /* A N R: the CRC of the request they answer; else 0 */
    uint16_t crc;                           /* the frame's own CRC */
} hsp_frame_t;

typedef struct {
    char     step;                          /* 'P' prepare, 'C' commit */
    uint32_t serial;                        /* the addressed robot's serial */
    uint8_t  new_id;                        /* 1..254 */
    uint16_t prepare_crc;                   /* commit: the CRC of the prepare frame it confirms */
} hsp_config_t;

typedef struct {
    uint16_t linear;                        /* encoder counts of every linear move, 0-9999 */
    uint16_t rotation;                      /* encoder counts of every turn, 0-9999 */
    uint16_t standby_ms;                    /* 0-999 */
    uint8_t  pwm;                           /* 0-255 */
    uint8_t  mode;                          /* 0 continuous, 1 discrete */
    uint8_t  n_moves;                       /* 1-16 */
    uint8_t  moves[HSP_MAX_MOVES];          /* HSP_MOVE_* */
} hsp_packet_t;

typedef struct {
    char     state;                         /* 'I' idle, 'M' moving, 'W' stopped by the watchdog, 'X' emergency stop */
    uint8_t  seq_known;
    uint16_t last_seq;
    int32_t  linear, lateral, rotation;     /* odometry in encoder counts: forward, right, clockwise + */
    uint16_t rejected;
    uint16_t session;                       /* the robot's boot session */
} hsp_status_t;

/* Splits a byte stream into frame lines like hsp_lib.robot.protocol.FrameReader: discards bytes before
 * '$', restarts at every '$', drops a line that reaches 64 bytes without its newline. */
typedef struct {
    uint8_t  buf[HSP_MAX_FRAME];
    uint8_t  len;
    uint8_t  in_frame;
    uint8_t  ready;                         /* buf holds a complete line until the next feed */
    uint16_t dropped;
} hsp_reader_t;

#ifdef __cplusplus
extern "C" {
#endif

uint16_t hsp_crc16_update(uint16_t crc, uint8_t b);
uint16_t hsp_crc16(const uint8_t *data, uint16_t n);

/* 1 if seq is newer than last: 0 < (seq - last) mod 65536 < 32768 */
uint8_t hsp_is_newer(uint16_t seq, uint16_t last);

/* what a robot in `session` does with an M or S frame (hsp_lib.robot.protocol.verdict): 'S' refuse
 * (another session), 'D' duplicate (not executed), 'E' execute */
char hsp_verdict(uint16_t session, uint8_t seq_known, uint16_t last_seq, uint16_t frame_session, uint16_t seq);

int hsp_packet_decode(const char *digits, uint8_t n, hsp_packet_t *out);
uint8_t hsp_packet_encode(const hsp_packet_t *p, char *out);          /* returns length, 0 if invalid */

int hsp_status_decode(const char *s, uint8_t n, hsp_status_t *out);
uint8_t hsp_status_encode(const hsp_status_t *s, char *out);           /* writes 34 bytes, returns 34 */

/* a configuration payload: HSP_OK, HSP_ERR_FORMAT or HSP_ERR_FIELD (id 00 or FF) */
int hsp_config_decode(const char *s, uint8_t n, hsp_config_t *out);

/* the CRC field ('*' and 4 upper-case hex at the end, newline or not) of a line: 1 and *crc, else 0 */
uint8_t hsp_crc_field(const uint8_t *line, uint8_t n, uint16_t *crc);

/* id, seq and type if those bytes are readable (CRC not checked): returns 1, else 0 */
uint8_t hsp_parse_header(const uint8_t *line, uint8_t n, uint8_t *id, uint16_t *seq, char *type);

/* decode one frame line, with or without its trailing newline; HSP_OK or HSP_ERR_* */
int hsp_decode(const uint8_t *line, uint8_t n, hsp_frame_t *out);

/* encode a frame into out (at least HSP_MAX_FRAME bytes); `echo` goes ahead of the payload of a
 * reply (A N R) and is ignored for a host frame; returns its length or 0 if invalid */
uint8_t hsp_encode(uint8_t id, uint16_t seq, char type, uint16_t echo, const char *payload, uint8_t plen, uint8_t *out);

void hsp_reader_init(hsp_reader_t *r);
/* feed one byte; returns the line length when r->buf holds a complete line (valid until the next feed) */
uint8_t hsp_reader_feed(hsp_reader_t *r, uint8_t b);

#ifdef __cplusplus
}
#endif

#endif
