/* hsp-kit robot protocol, shared by the robot firmware, the RF controller firmware and the native
 * host build. Mirrors hsp_lib/robot/protocol.py check for check (see hsp_proto.h, docs/protocol.md). */
#include "hsp_proto.h"

static const char HEX[] = "0123456789ABCDEF";

uint16_t hsp_crc16_update(uint16_t crc, uint8_t b)
{
    uint8_t i;
    crc ^= (uint16_t)b << 8;
    for (i = 0; i < 8; i++)
        crc = (crc & 0x8000) ? (uint16_t)((crc << 1) ^ 0x1021) : (uint16_t)(crc << 1);
    return crc;
}

uint16_t hsp_crc16(const uint8_t *data, uint16_t n)
{
    uint16_t crc = 0xFFFF;
    while (n--)
        crc = hsp_crc16_update(crc, *data++);
    return crc;
}

uint8_t hsp_is_newer(uint16_t seq, uint16_t last)
{
    uint16_t d = (uint16_t)(seq - last);
    return d != 0 && d < 0x8000;
}

char hsp_verdict(uint16_t session, uint8_t seq_known, uint16_t last_seq, uint16_t frame_session, uint16_t seq)
{
    if (frame_session != session)
        return 'S';
    if (seq_known && !hsp_is_newer(seq, last_seq))
        return 'D';
    return 'E';
}

/* upper-case hex digit value, or -1 */
static int8_t hexval(uint8_t c)
{
    if (c >= '0' && c <= '9')
        return (int8_t)(c - '0');
    if (c >= 'A' && c <= 'F')
        return (int8_t)(c - 'A' + 10);
    return -1;
}

static uint8_t is_hex(const uint8_t *s, uint8_t n)
{
    while (n--)
        if (hexval(*s++) < 0)
            return 0;
    return 1;
}

static uint32_t hex_to_u32(const uint8_t *s, uint8_t n)
{
    uint32_t v = 0;
    while (n--)
        v = (v << 4) | (uint8_t)hexval(*s++);
    return v;
}

static void u32_to_hex(uint32_t v, uint8_t digits, char *out)
{
    while (digits--) {
        out[digits] = HEX[v & 0xF];
        v >>= 4;
    }
}

static uint16_t dec(const char *s, uint8_t n)
{
    uint16_t v = 0;
    while (n--)
        v = (uint16_t)(v * 10 + (uint8_t)(*s++ - '0'));
    return v;
}

static void put_dec(uint16_t v, uint8_t digits, char *out)
{
    while (digits--) {
        out[digits] = (char)('0' + v % 10);
        v /= 10;
    }
}

static uint8_t is_host_type(char t) { return t == 'M' || t == 'S' || t == 'Q' || t == 'X' || t == 'C'; }
static uint8_t is_robot_type(char t) { return t == 'A' || t == 'N' || t == 'R'; }

/* ------------------------------------------------------------------------- the paper's packet */
int hsp_packet_decode(const char *digits, uint8_t n, hsp_packet_t *out)
{
    uint8_t i;
    if (n < HSP_PK_MIN || n > HSP_PK_MAX)
        return HSP_ERR_FORMAT;
    for (i = 0; i < n; i++)
        if (digits[i] < '0' || digits[i] > '9')
            return HSP_ERR_FORMAT;
    for (i = HSP_PK_MOVES; i < n; i++)
        if (digits[i] > '6')
            return HSP_ERR_FIELD;                     /* unknown move code */
    out->linear = dec(digits + HSP_PK_LINEAR, 4);
    out->rotation = dec(digits + HSP_PK_ROTATION, 4);
    out->standby_ms = dec(digits + HSP_PK_STANDBY, 3);
    if (dec(digits + HSP_PK_PWM, 3) > 255)
        return HSP_ERR_FIELD;
    out->pwm = (uint8_t)dec(digits + HSP_PK_PWM, 3);
    out->mode = (uint8_t)(digits[HSP_PK_MODE] - '0');
    if (out->mode > 1)
        return HSP_ERR_FIELD;
    out->n_moves = (uint8_t)(n - HSP_PK_MOVES);       /* 1..16 by the length check */
    for (i = 0; i < out->n_moves; i++)
        out->moves[i] = (uint8_t)(digits[HSP_PK_MOVES + i] - '0');
    return HSP_OK;
}

uint8_t hsp_packet_encode(const hsp_packet_t *p, char *out)
{
    uint8_t i;
    if (p->linear > 9999 || p->rotation > 9999 || p->standby_ms > 999 || p->mode > 1 ||
        p->n_moves < 1 || p->n_moves > HSP_MAX_MOVES)
        return 0;
    put_dec(p->linear, 4, out + HSP_PK_LINEAR);
    put_dec(p->rotation, 4, out + HSP_PK_ROTATION);
    put_dec(p->standby_ms, 3, out + HSP_PK_STANDBY);
    put_dec(p->pwm, 3, out + HSP_PK_PWM);
    out[HSP_PK_MODE] = (char)('0' + p->mode);
    for (i = 0; i < p->n_moves; i++) {
        if (p->moves[i] > HSP_MOVE_STRAFE_RIGHT)
            return 0;
        out[HSP_PK_MOVES + i] = (char)('0' + p->moves[i]);
    }
    return (uint8_t)(HSP_PK_MOVES + p->n_moves);
}

/* ------------------------------------------------------------------------- status */
int hsp_status_decode(const char *s, uint8_t n, hsp_status_t *out)
{
    const uint8_t *u = (const uint8_t *)s;
    char st = s[HSP_ST_STATE], known = s[HSP_ST_KNOWN];
    if (n != HSP_STATUS_LEN || !(st == 'I' || st == 'M' || st == 'W' || st == 'X') || !(known == '0' || known == '1') ||
        !is_hex(u + HSP_ST_LAST_SEQ, HSP_STATUS_LEN - HSP_ST_LAST_SEQ))
        return HSP_ERR_FORMAT;
    out->state = st;
    out->seq_known = (uint8_t)(known == '1');
    out->last_seq = (uint16_t)hex_to_u32(u + HSP_ST_LAST_SEQ, 4);
    out->session = (uint16_t)hex_to_u32(u + HSP_ST_SESSION, 4);
    out->linear = (int32_t)hex_to_u32(u + HSP_ST_LINEAR, 8);
    out->lateral = (int32_t)hex_to_u32(u + HSP_ST_LATERAL, 8);
    out->rotation = (int32_t)hex_to_u32(u + HSP_ST_ROTATION, 8);
    out->rejected = (uint16_t)hex_to_u32(u + HSP_ST_REJECTED, 4);
    return HSP_OK;
}

uint8_t hsp_status_encode(const hsp_status_t *s, char *out)
{
    out[HSP_ST_STATE] = s->state;
    out[HSP_ST_KNOWN] = s->seq_known ? '1' : '0';
    u32_to_hex(s->last_seq, 4, out + HSP_ST_LAST_SEQ);
    u32_to_hex(s->session, 4, out + HSP_ST_SESSION);
    u32_to_hex((uint32_t)s->linear, 8, out + HSP_ST_LINEAR);
    u32_to_hex((uint32_t)s->lateral, 8, out + HSP_ST_LATERAL);
    u32_to_hex((uint32_t)s->rotation, 8, out + HSP_ST_ROTATION);
    u32_to_hex(s->rejected, 4, out + HSP_ST_REJECTED);
    return HSP_STATUS_LEN;
}

/* ------------------------------------------------------------------------- configuration */
int hsp_config_decode(const char *s, uint8_t n, hsp_config_t *out)
{
    const uint8_t *u = (const uint8_t *)s;
    static const char magic[] = "HSPID";
    uint8_t i;
    if (!((s[0] == 'P' && n == HSP_CFG_PREPARE_LEN) || (s[0] == 'C' && n == HSP_CFG_COMMIT_LEN)))
        return HSP_ERR_FORMAT;
    for (i = 0; i < 5; i++)
        if (s[1 + i] != magic[i])
            return HSP_ERR_FORMAT;
    if (!is_hex(u + 6, (uint8_t)(n - 6)))
        return HSP_ERR_FORMAT;
    out->step = s[0];
    out->serial = hex_to_u32(u + 6, 8);
    out->new_id = (uint8_t)hex_to_u32(u + 14, 2);
    out->prepare_crc = n == HSP_CFG_COMMIT_LEN ? (uint16_t)hex_to_u32(u + 16, 4) : 0;
    if (out->new_id == 0 || out->new_id == HSP_BROADCAST)
        return HSP_ERR_FIELD;
    return HSP_OK;
}

/* ------------------------------------------------------------------------- frames */
uint8_t hsp_crc_field(const uint8_t *line, uint8_t n, uint16_t *crc)
{
    if (n && line[n - 1] == '\n')
        n--;
    if (n < 5 || line[n - 5] != '*' || !is_hex(line + n - 4, 4))
        return 0;
    *crc = (uint16_t)hex_to_u32(line + n - 4, 4);
    return 1;
}

uint8_t hsp_parse_header(const uint8_t *line, uint8_t n, uint8_t *id, uint16_t *seq, char *type)
{
    if (n < HSP_OFF_PAYLOAD || line[0] != '$' || !is_hex(line + HSP_OFF_ID, 6) ||
        !(is_host_type((char)line[HSP_OFF_TYPE]) || is_robot_type((char)line[HSP_OFF_TYPE])))
        return 0;
    *id = (uint8_t)hex_to_u32(line + HSP_OFF_ID, 2);
    *seq = (uint16_t)hex_to_u32(line + HSP_OFF_SEQ, 4);
    *type = (char)line[HSP_OFF_TYPE];
    return 1;
}

int hsp_decode(const uint8_t *line, uint8_t n, hsp_frame_t *out)
{
    uint8_t i, plen;
    const uint8_t *payload;
    hsp_packet_t pk;
    hsp_status_t st;
    char t;

    if (n && line[n - 1] == '\n')
        n--;
    if (n + 1 > HSP_MAX_FRAME)
        return HSP_ERR_LENGTH;
    for (i = 0; i < n; i++)
        if (line[i] < 0x20 || line[i] > 0x7E)
            return HSP_ERR_FORMAT;
    if (n < HSP_MIN_FRAME || line[0] != '$' || line[n - 5] != '*')
        return HSP_ERR_FORMAT;
    if (!is_hex(line + n - 4, 4))
        return HSP_ERR_FORMAT;
    if (hsp_crc16(line + HSP_OFF_ID, (uint16_t)(n - 6)) != (uint16_t)hex_to_u32(line + n - 4, 4))
        return HSP_ERR_CRC;
    if (!hsp_parse_header(line, n, &out->id, &out->seq, &out->type))
        return HSP_ERR_FORMAT;
    payload = line + HSP_OFF_PAYLOAD;
    plen = (uint8_t)(n - HSP_MIN_FRAME);
    t = out->type;
    out->session = 0;
    out->echo = 0;
    out->crc = (uint16_t)hex_to_u32(line + n - 4, 4);
    if (is_robot_type(t)) {
        if (plen < HSP_ECHO_LEN || !is_hex(payload, HSP_ECHO_LEN))
            return HSP_ERR_FORMAT;
        out->echo = (uint16_t)hex_to_u32(payload, HSP_ECHO_LEN);
        payload += HSP_ECHO_LEN;
        plen = (uint8_t)(plen - HSP_ECHO_LEN);
    } else if ((out->id == HSP_BROADCAST) != (t == 'X' || t == 'C')) {
        return HSP_ERR_FIELD;                     /* the broadcast id carries X and C only, and they only it */
    }
    if (t == 'M' || t == 'S') {
        if (plen < HSP_SESSION_LEN || !is_hex(payload, HSP_SESSION_LEN))
            return HSP_ERR_FORMAT;
        out->session = (uint16_t)hex_to_u32(payload, HSP_SESSION_LEN);
    }
    if (t == 'M') {
        int r = hsp_packet_decode((const char *)payload + HSP_SESSION_LEN, (uint8_t)(plen - HSP_SESSION_LEN), &pk);
        if (r != HSP_OK)
            return r;
    } else if ((t == 'S' && plen != HSP_SESSION_LEN) || ((t == 'Q' || t == 'X') && plen)) {
        return HSP_ERR_FORMAT;
    } else if (t == 'C') {
        hsp_config_t cfg;
        int r = plen ? hsp_config_decode((const char *)payload, plen, &cfg) : HSP_ERR_FORMAT;
        if (r != HSP_OK)
            return r;
    } else if (t == 'A' && !(plen == 1 && (payload[0] == 'E' || payload[0] == 'D'))) {
        return HSP_ERR_FORMAT;
    } else if (t == 'N' && !(plen == 1 && (payload[0] == 'C' || payload[0] == 'F' || payload[0] == 'B' ||
                                           payload[0] == 'S' || payload[0] == 'X'))) {
        return HSP_ERR_FORMAT;
    } else if (t == 'R') {
        int r = hsp_status_decode((const char *)payload, plen, &st);
        if (r != HSP_OK)
            return r;
    }
    if (plen > HSP_MAX_PAYLOAD)       /* M (<= 35) and R (38) carry the longest payloads; never reached */
        return HSP_ERR_FORMAT;
    for (i = 0; i < plen; i++)
        out->payload[i] = (char)payload[i];
    out->payload[plen] = 0;
    out->payload_len = plen;
    return HSP_OK;
}

uint8_t hsp_encode(uint8_t id, uint16_t seq, char type, uint16_t echo, const char *payload, uint8_t plen, uint8_t *out)
{
    uint8_t i, n, e = is_robot_type(type) ? HSP_ECHO_LEN : 0;
    uint16_t crc;
    if (!(is_host_type(type) || e) || plen + e + HSP_MIN_FRAME + 1 > HSP_MAX_FRAME)
        return 0;
    out[0] = '$';
    u32_to_hex(id, 2, (char *)out + HSP_OFF_ID);
    u32_to_hex(seq, 4, (char *)out + HSP_OFF_SEQ);
    out[HSP_OFF_TYPE] = (uint8_t)type;
    if (e)
        u32_to_hex(echo, 4, (char *)out + HSP_OFF_PAYLOAD);
    for (i = 0; i < plen; i++)
        out[HSP_OFF_PAYLOAD + e + i] = (uint8_t)payload[i];
    n = (uint8_t)(HSP_OFF_PAYLOAD + e + plen);
    crc = hsp_crc16(out + HSP_OFF_ID, (uint16_t)(n - 1));
    out[n++] = '*';
    u32_to_hex(crc, 4, (char *)out + n);
    n += 4;
    out[n++] = '\n';
    return n;
}

/* ------------------------------------------------------------------------- stream reader */
void hsp_reader_init(hsp_reader_t *r)
{
    r->len = 0;
    r->in_frame = 0;
    r->ready = 0;
    r->dropped = 0;
}

uint8_t hsp_reader_feed(hsp_reader_t *r, uint8_t b)
{
    if (r->ready) {
        r->ready = 0;
        r->len = 0;
    }
    if (b == '$') {
        if (r->in_frame && r->len)
            r->dropped++;                         /* truncated frame: a new one started */
        r->buf[0] = b;
        r->len = 1;
        r->in_frame = 1;
    } else if (!r->in_frame) {
        return 0;
    } else if (b == '\n') {
        r->buf[r->len++] = b;                     /* len <= 63 here, so it fits */
        r->in_frame = 0;
        r->ready = 1;
        return r->len;
    } else {
        r->buf[r->len++] = b;
        if (r->len >= HSP_MAX_FRAME) {
            r->dropped++;
            r->len = 0;
            r->in_frame = 0;
        }
    }
    return 0;
}
