/* hsp-kit robot firmware (ATmega328P, 16 MHz): the paper's robot (Section 4.1-4.2) behind the kit's
 * wire protocol (docs/protocol.md). Behaviour follows hsp_lib/robot/simrobot.py's SimRobot._handle:
 *
 *  - frames come from the UART (57600 8N1; the wired bench link and the simavr tests) and from the
 *    SX1278; each reply goes back the way its frame came, and echoes the CRC of its request;
 *  - the robot's id lives in EEPROM (EE_ID, with its complement), set by the configuration command;
 *    an EEPROM that holds none (erased, or torn) gives HSP_DEFAULT_ID, so a robot never configured
 *    behaves as the single robot of protocol version 1 (id 01);
 *  - a frame that fails decoding counts as rejected; it is answered N C (bad CRC) or N F (anything
 *    else) only when its id, sequence, type and CRC field are readable, the id is ours and the type
 *    M, S or Q;
 *  - frames of another robot are ignored; Q answers R (status) and never executes; M and S run only
 *    when they carry this boot's session (else N S) and their sequence is newer than the last
 *    executed one (else A D), M is refused N X while the emergency stop is latched and N B while
 *    moving, S is always accepted (and releases the latch);
 *  - X (id FF, every robot) stops the motors at once and latches state 'X'; it is never answered
 *    (every robot would answer at once): the host reads each robot's status;
 *  - C (id FF) sets the id: only the robot whose factory serial (EE_SERIAL, 32 bit; erased: no
 *    serial, never configured by radio) the frame names acts on it; a prepare (new id) is answered
 *    A E from the current id, its commit (the same id and the prepare's CRC, within CONFIG_WINDOW_MS)
 *    writes the id and is answered A E from the new one; a retry of that commit A D, any other N F;
 *  - the session is a boot counter in EEPROM (session_boot): each reset starts a new one, so a
 *    frame sent before a reset is refused after it;
 *  - a move drives each of the four motors by PWM until its encoder has counted the move's counts
 *    (the pin-change interrupt cuts that motor's PWM at the count), then waits `standby` ms in
 *    discrete mode and starts the next move;
 *  - watchdog: while moving, when no valid frame (of ours, host type) arrived for WATCHDOG_MS, the
 *    motors stop and the state becomes 'W' until the next move or stop;
 *  - the AVR's own watchdog (WDTO_500MS) resets the MCU only if the main loop hangs: each pass of
 *    the loop handles at most RX_BUDGET received bytes, so no input stream (however fast, however
 *    malformed, however many replies it asks for) keeps the loop from resetting the watchdog and
 *    advancing the moves; replies wait for room in the transmit ring (at most one reply's bytes
 *    per frame, a few ms), and what the receive ring cannot hold meanwhile is dropped (a frame cut
 *    that way fails its CRC, and the host re-sends).
 */
#include <avr/eeprom.h>
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <avr/wdt.h>
#include <stdint.h>
#include "board.h"
#include "hsp_proto.h"
#include "sx1278.h"
#include "tick.h"
#include "uart.h"

#ifndef CONFIG_WINDOW_MS
#define CONFIG_WINDOW_MS 5000UL               /* a configuration commit must follow its prepare within this */
#endif
/* EEPROM: the boot counter ring from address 0 (EEMEM), the identity at the top of the 1 KiB */
#define EE_SERIAL ((uint32_t *)0x3F0)         /* factory serial, little-endian, written by `make serial` */
#define EE_ID     ((uint8_t *)0x3F4)          /* robot id, and at EE_ID + 1 its complement */
#ifndef WATCHDOG_MS
#define WATCHDOG_MS 1000UL                    /* SimRobot's default watchdog_s = 1.0 */
#endif
#ifndef RX_BUDGET
#define RX_BUDGET 32                          /* received bytes handled per pass of the main loop */
#endif
#ifndef PWM_MIN
#define PWM_MIN 30                            /* the least duty that turns an N20 (SimRobot: max(pwm, 30)) */
#endif

/* ------------------------------------------------------------------------- motors and encoders */
/* wheel direction per move code: +1 wheel forward, -1 backward (X-configured omni wheels,
 * motors FL FR RL RR); odometry inverts it: linear = (a+b+c+d)/4, lateral = (a-b-c+d)/4,
 * rotation (clockwise) = (a-b+c-d)/4 */
static const int8_t WHEEL_DIR[7][N_MOTORS] = {
    {0, 0, 0, 0},           /* 0 stop */
    {1, 1, 1, 1},           /* 1 forward */
    {-1, 1, -1, 1},         /* 2 turn left (counter-clockwise) */
    {1, -1, 1, -1},         /* 3 turn right (clockwise) */
    {-1, -1, -1, -1},       /* 4 backward */
    {-1, 1, 1, -1},         /* 5 strafe left */
    {1, -1, -1, 1},         /* 6 strafe right */
};

static volatile uint16_t enc_count[N_MOTORS];   /* pulses since the move started */
static volatile uint16_t enc_target[N_MOTORS];
static volatile uint8_t enc_active;             /* bit i: motor i is driven */
static volatile uint8_t enc_prev;
static int8_t move_dir[N_MOTORS];               /* signs of the running move, 0 when none */

/* PWM off: disconnect the compare output, duty 0, pin low */
#define PWM_OFF(m) do { m##_TCCRA &= (uint8_t)~_BV(m##_COM); m##_OCR = 0; \
                        m##_PWM_PORT &= (uint8_t)~_BV(m##_PWM_BIT); } while (0)
/* DIR (low = wheel forward), duty, compare output on */
#define DRIVE(m, dir, duty) do { if ((dir) < 0) m##_DIR_PORT |= _BV(m##_DIR_BIT); \
                                 else m##_DIR_PORT &= (uint8_t)~_BV(m##_DIR_BIT); \
                                 m##_OCR = (duty); m##_TCCRA |= _BV(m##_COM); } while (0)

static void motor_pwm_off(uint8_t i)
{
    switch (i) {
    case 0: PWM_OFF(M0); break;
    case 1: PWM_OFF(M1); break;
    case 2: PWM_OFF(M2); break;
    default: PWM_OFF(M3); break;
    }
}

static void motor_drive(uint8_t i, int8_t dir, uint8_t duty)
{
    switch (i) {
    case 0: DRIVE(M0, dir, duty); break;
    case 1: DRIVE(M1, dir, duty); break;
    case 2: DRIVE(M2, dir, duty); break;
    default: DRIVE(M3, dir, duty); break;
    }
}

static void motors_init(void)
{
    uint8_t i;
    M0_PWM_DDR |= _BV(M0_PWM_BIT); M0_DIR_DDR |= _BV(M0_DIR_BIT);
    M1_PWM_DDR |= _BV(M1_PWM_BIT); M1_DIR_DDR |= _BV(M1_DIR_BIT);
    M2_PWM_DDR |= _BV(M2_PWM_BIT); M2_DIR_DDR |= _BV(M2_DIR_BIT);
    M3_PWM_DDR |= _BV(M3_PWM_BIT); M3_DIR_DDR |= _BV(M3_DIR_BIT);
    TCCR0A = _BV(WGM01) | _BV(WGM00);            /* Timer0 fast PWM, /64: 977 Hz */
    TCCR0B = _BV(CS01) | _BV(CS00);
    TCCR1A = _BV(WGM10);                         /* Timer1 fast PWM 8 bit, /64: 977 Hz */
    TCCR1B = _BV(WGM12) | _BV(CS11) | _BV(CS10);
    for (i = 0; i < N_MOTORS; i++)
        motor_pwm_off(i);
    ENC_DDR &= (uint8_t)~ENC_MASK;               /* encoder inputs with pull-ups */
    ENC_PORT |= ENC_MASK;
    enc_prev = ENC_PIN & ENC_MASK;
    ENC_PCMSK = ENC_MASK;                        /* PCINT8..11 */
    PCICR |= _BV(ENC_PCIE);
}

/* a rising edge on encoder A counts one; at the target that motor's PWM goes off at once */
ISR(PCINT1_vect)
{
    uint8_t now = ENC_PIN & ENC_MASK;
    uint8_t rise = now & (uint8_t)~enc_prev;
    uint8_t i;
    enc_prev = now;
    rise &= enc_active;
    for (i = 0; i < N_MOTORS; i++) {
        if (rise & (1 << i)) {
            if (++enc_count[i] >= enc_target[i]) {
                motor_pwm_off(i);
                enc_active &= (uint8_t)~(1 << i);
            }
        }
    }
}

/* ------------------------------------------------------------------------- session */
/* The boot counter lives in a ring of SESSION_SLOTS 16-bit EEPROM words, one written per boot, so
 * each cell sees 1/SESSION_SLOTS of the writes (100 000 erase/write cycles per cell: 3.2 million
 * boots). The newest slot is the one whose successor does not hold its value + 1 (an erased
 * EEPROM, all 0xFFFF, gives session 0 first); a write torn by a power cut leaves a value that breaks
 * the chain there, so the next boot reuses that never-served session number and goes on. */
#define SESSION_SLOTS 32
static uint16_t EEMEM session_ring[SESSION_SLOTS];

static uint16_t session_boot(void)
{
    uint8_t i, next;
    uint16_t v = 0;
    for (i = 0; i < SESSION_SLOTS; i++) {
        next = (uint8_t)((i + 1) % SESSION_SLOTS);
        v = eeprom_read_word(&session_ring[i]);
        if (eeprom_read_word(&session_ring[next]) != (uint16_t)(v + 1))
            break;
    }
    v++;
    eeprom_write_word(&session_ring[(i + 1) % SESSION_SLOTS], v);
    return v;
}

/* the configured id, or the default when the EEPROM holds none (erased 0xFF, or a torn write) */
static uint8_t id_boot(void)
{
    uint8_t id = eeprom_read_byte(EE_ID), inv = eeprom_read_byte(EE_ID + 1);
    if ((uint8_t)(id ^ inv) != 0xFF || id == 0 || id == HSP_BROADCAST)
        return HSP_DEFAULT_ID;
    return id;
}

/* ------------------------------------------------------------------------- robot state */
static uint16_t session;
static uint8_t robot_id = HSP_DEFAULT_ID;
static uint32_t serial;
static char state = 'I';
static uint8_t seq_known;
static uint16_t last_seq;
static uint16_t rejected;
static int32_t odo[3];                           /* linear, lateral, rotation: finished moves */
static uint32_t last_valid_ms;

static hsp_packet_t packet;
static uint8_t move_index;
static uint8_t in_standby;
static uint32_t phase_t0;

/* odometry of the running move from its wheel counts (interrupts off while reading) */
static void move_odometry(int32_t out[3])
{
    int32_t w[N_MOTORS];
    uint8_t i, s = SREG;
    cli();
    for (i = 0; i < N_MOTORS; i++)
        w[i] = (int32_t)move_dir[i] * (int32_t)enc_count[i];
    SREG = s;
    out[0] = (w[0] + w[1] + w[2] + w[3]) / 4;
    out[1] = (w[0] - w[1] - w[2] + w[3]) / 4;
    out[2] = (w[0] - w[1] + w[2] - w[3]) / 4;
}

/* end the running move: motors off, its counts into the odometry */
static void finish_move(void)
{
    int32_t m[3];
    uint8_t i;
    cli();
    enc_active = 0;
    for (i = 0; i < N_MOTORS; i++)
        motor_pwm_off(i);
    sei();
    move_odometry(m);
    for (i = 0; i < 3; i++)
        odo[i] += m[i];
    for (i = 0; i < N_MOTORS; i++) {
        move_dir[i] = 0;
        enc_count[i] = 0;
    }
}

static void start_move(void)
{
    uint8_t code = packet.moves[move_index], i, active = 0;
    uint16_t target = (code == HSP_MOVE_TURN_LEFT || code == HSP_MOVE_TURN_RIGHT) ? packet.rotation : packet.linear;
    uint8_t duty = packet.pwm < PWM_MIN ? PWM_MIN : packet.pwm;
    in_standby = 0;
    phase_t0 = millis();
    cli();
    for (i = 0; i < N_MOTORS; i++) {
        enc_count[i] = 0;
        enc_target[i] = target;
        move_dir[i] = WHEEL_DIR[code][i];
        if (move_dir[i] && target) {
            motor_drive(i, move_dir[i], duty);
            active |= (uint8_t)(1 << i);
        }
    }
    enc_active = active;
    sei();
}

static void halt(void)
{
    finish_move();
    in_standby = 0;
}

/* advance the move sequence (main loop) */
static void run_moves(uint32_t now)
{
    if (state != 'M')
        return;
    if (now - last_valid_ms > WATCHDOG_MS) {
        halt();
        state = 'W';
        return;
    }
    if (!in_standby) {
        if (enc_active)
            return;
        finish_move();
        in_standby = 1;
        phase_t0 = now;
    }
    if (packet.mode == HSP_MODE_DISCRETE && now - phase_t0 < packet.standby_ms)
        return;
    if (++move_index < packet.n_moves)
        start_move();
    else {
        in_standby = 0;
        state = 'I';
    }
}

static void status_of(hsp_status_t *st)
{
    int32_t m[3];
    move_odometry(m);
    st->state = state;
    st->seq_known = seq_known;
    st->last_seq = last_seq;
    st->linear = odo[0] + m[0];
    st->lateral = odo[1] + m[1];
    st->rotation = odo[2] + m[2];
    st->rejected = rejected;
    st->session = session;
}

/* ------------------------------------------------------------------------- frames */
enum { VIA_UART = 0, VIA_RADIO = 1 };

static void reply(uint8_t via, uint8_t id, uint16_t seq, uint16_t echo, char type, const char *payload, uint8_t plen)
{
    uint8_t out[HSP_MAX_FRAME];
    uint8_t n = hsp_encode(id, seq, type, echo, payload, plen, out);
    if (!n)
        return;
    if (via == VIA_UART)
        uart_write(out, n);
    else
        radio_send(out, n);
}

/* the configuration prepare awaiting its commit, and the last commit (for its retries) */
static uint8_t cfg_pending, cfg_pending_id, cfg_done, cfg_done_id;
static uint16_t cfg_pending_crc, cfg_done_crc;
static uint32_t cfg_t0;

static void configure(uint8_t via, const hsp_frame_t *f)
{
    hsp_config_t c;
    uint8_t old = robot_id;
    hsp_config_decode(f->payload, f->payload_len, &c);             /* valid: hsp_decode checked it */
    if (serial == 0xFFFFFFFFUL || c.serial != serial)
        return;                                                     /* another robot's (or no serial) */
    if (state == 'M') {
        reply(via, robot_id, f->seq, f->crc, 'N', "B", 1);
        return;
    }
    if (c.step == 'P') {
        cfg_pending = 1;
        cfg_pending_id = c.new_id;
        cfg_pending_crc = f->crc;
        cfg_t0 = millis();
        reply(via, robot_id, f->seq, f->crc, 'A', "E", 1);
        return;
    }
    if (cfg_pending && cfg_pending_crc == c.prepare_crc && cfg_pending_id == c.new_id &&
        millis() - cfg_t0 <= CONFIG_WINDOW_MS) {
        eeprom_write_byte(EE_ID, c.new_id);
        eeprom_write_byte(EE_ID + 1, (uint8_t)~c.new_id);
        robot_id = id_boot();                                       /* read back: what the next boot will use */
        cfg_pending = 0;
        cfg_done = 1;
        cfg_done_id = c.new_id;
        cfg_done_crc = c.prepare_crc;
        reply(via, robot_id, f->seq, f->crc, robot_id == c.new_id ? 'A' : 'N', robot_id == c.new_id ? "E" : "F", 1);
        return;
    }
    if (cfg_done && cfg_done_crc == c.prepare_crc && cfg_done_id == c.new_id && old == c.new_id)
        reply(via, robot_id, f->seq, f->crc, 'A', "D", 1);
    else
        reply(via, robot_id, f->seq, f->crc, 'N', "F", 1);
}

static void handle(uint8_t via, const uint8_t *line, uint8_t n)
{
    hsp_frame_t f;
    int r = hsp_decode(line, n, &f);
    if (r != HSP_OK) {
        uint8_t id;
        uint16_t seq, crc;
        char type;
        rejected++;
        if (hsp_parse_header(line, n, &id, &seq, &type) && id == robot_id &&
            (type == 'M' || type == 'S' || type == 'Q') && hsp_crc_field(line, n, &crc))
            reply(via, robot_id, seq, crc, 'N', r == HSP_ERR_CRC ? "C" : "F", 1);
        return;
    }
    if (f.type == 'X') {                           /* every robot: stop now, latch, no reply */
        halt();
        state = 'X';
        return;
    }
    if (f.type == 'C') {
        configure(via, &f);
        return;
    }
    if (f.id != robot_id)
        return;                                    /* another robot's frame */
    if (!(f.type == 'M' || f.type == 'S' || f.type == 'Q')) {
        rejected++;                                /* a robot-type frame sent to a robot */
        return;
    }
    last_valid_ms = millis();
    if (f.type == 'Q') {
        hsp_status_t st;
        char p[HSP_STATUS_LEN];
        status_of(&st);
        hsp_status_encode(&st, p);
        reply(via, robot_id, f.seq, f.crc, 'R', p, HSP_STATUS_LEN);
        return;
    }
    switch (hsp_verdict(session, seq_known, last_seq, f.session, f.seq)) {
    case 'S':
        reply(via, robot_id, f.seq, f.crc, 'N', "S", 1);   /* another session: sent before a reset */
        return;
    case 'D':
        reply(via, robot_id, f.seq, f.crc, 'A', "D", 1);
        return;
    default:
        break;
    }
    if (f.type == 'M' && state == 'X') {
        reply(via, robot_id, f.seq, f.crc, 'N', "X", 1);   /* the emergency stop is latched */
        return;
    }
    if (f.type == 'M' && state == 'M') {
        reply(via, robot_id, f.seq, f.crc, 'N', "B", 1);
        return;
    }
    last_seq = f.seq;
    seq_known = 1;
    if (f.type == 'S') {
        halt();
        state = 'I';
    } else {
        hsp_packet_decode(f.payload + HSP_SESSION_LEN, (uint8_t)(f.payload_len - HSP_SESSION_LEN), &packet);
        move_index = 0;
        state = 'M';
        start_move();
    }
    reply(via, robot_id, f.seq, f.crc, 'A', "E", 1);
}

/* ------------------------------------------------------------------------- main */
static hsp_reader_t uart_reader, radio_reader;

int main(void)
{
    uint8_t rbuf[HSP_MAX_FRAME], rn, i;

    MCUSR = 0;
    wdt_disable();
    tick_init();                                   /* Timer2 1 ms tick, INT0/INT1 edge sensing */
    motors_init();                                 /* motors off first */
    session = session_boot();                      /* ~7 ms of EEPROM write, before anything is accepted */
    robot_id = id_boot();
    serial = eeprom_read_dword(EE_SERIAL);
    uart_init();
    hsp_reader_init(&uart_reader);
    hsp_reader_init(&radio_reader);
    sei();
    radio_init();                                  /* absent under simavr: the UART path only */
    wdt_enable(WDTO_500MS);
    set_sleep_mode(SLEEP_MODE_IDLE);

    for (;;) {
        int16_t c;
        uint8_t budget = RX_BUDGET;
        wdt_reset();
        while (budget-- && (c = uart_getc()) >= 0) {
            uint8_t n = hsp_reader_feed(&uart_reader, (uint8_t)c);
            if (n)
                handle(VIA_UART, uart_reader.buf, n);
        }
        switch (radio_poll(rbuf, sizeof rbuf, &rn)) {
        case RADIO_RX:
            for (i = 0; i < rn; i++) {
                uint8_t n = hsp_reader_feed(&radio_reader, rbuf[i]);
                if (n)
                    handle(VIA_RADIO, radio_reader.buf, n);
            }
            break;
        case RADIO_RX_BAD:
            rejected++;                            /* the radio's own CRC failed */
            break;
        default:
            break;
        }
        run_moves(millis());
        /* sleep until the next interrupt (tick, UART, encoder) unless a byte is waiting */
        cli();
        if (!uart_rx_pending()) {
            sleep_enable();
            sei();
            sleep_cpu();
            sleep_disable();
        }
        sei();
    }
}
