/* hsp_sim: the hsp-kit firmware under simavr (libsimavr 1.6): a chip's UART bridged to a pty, the
 * robot's four encoders simulated, optionally an SX1278 register model on each chip's SPI.
 *
 *   hsp_sim [--speed S] [--enc-rate R] [--baud B] [--no-auto] [--radio] [--rfctl rfctl.elf [--robots N]]
 *           [--ids 1,2,..] [--serial HEX] [--p-loss P] [--p-corrupt P] [--seed K] robot.elf
 *
 * Prints one JSON line {"port": "/dev/pts/N", "pid": ..., "freq": ...} on stdout, then runs the
 * ATmega328P(s) at 16 MHz. The pty carries a chip's UART both ways at B baud (57600, 8N1: 10 bit
 * times a byte, 5760 bytes per simulated second each way), so hsp_lib.robot.link.RobotLink talks to
 * it unchanged. Bytes from the pty wait in an 8 KiB queue; when it is full the harness stops
 * reading the pty, so the writer blocks (back-pressure, nothing dropped). A byte that arrives while
 * the chip's receiver is off (a reset, the boot before uart_init) is lost, as on the real line, and
 * counted (`rx_off_lost`). simavr 1.6 times its UART with 11 bits a byte (a parity bit that 8N1
 * does not send); the harness sets the byte time to B's 10 bits, both ways.
 * After any reset (the chip's own watchdog, or the `reset` command) the harness goes on feeding
 * the UART and the encoders, so a rebooted chip can be tested. The EEPROM starts erased (0xFF, as
 * after avrdude's chip erase) and keeps what the firmware writes across resets.
 * --speed S paces simulated time to at most S x wall time (1 = real time, 0 = as fast as it goes).
 *
 * One chip (default): the pty is the robot's UART (any image works: the RF controller's too).
 * --rfctl rfctl.elf: a second chip runs the RF controller; the pty is the controller's UART and
 * the chips' SX1278 models share one channel (implies --radio): host -> controller UART -> LoRa
 * packet -> robot radio -> reply -> controller -> host, the paper's whole link. --robots N (1-4):
 * N robot chips running the same image, each with its own encoders, on the one channel.
 *
 * The channel: a packet takes its LoRa time on air; every other radio in RX continuous (and
 * switched on) receives it at its end; two transmissions that overlap in time are both lost for
 * every receiver (counted as `collisions`); --p-loss drops a packet per receiver, --p-corrupt
 * flips one bit of it per receiver and flags PayloadCrcError (the LoRa CRC catches it), both
 * drawn from --seed.
 * EEPROM: erased (0xFF), but for the factory serial at 0x3F0 (robot i: --serial + i, default
 * 48530001 + i) and, with --ids, the i-th id at 0x3F4 (complement at 0x3F5), as configured before.
 *
 * Encoders: every 20 us of simulated time the harness reads each motor's PWM duty straight from the
 * robot's timer registers (OCR0A/OCR0B/OCR1AL/OCR1BL, counted only while the COM bits connect the
 * pin) and its DIR pin, and toggles that encoder's channel A (PC0..PC3) at R x duty/255 pulses per
 * second (R = 2000 by default, the paper's N20 at PWM 255: about 2070 counts per 30 cm at 27 cm/s).
 *
 * SX1278 model (--radio): SPI slave selected by NSS (PC4), reset by PC5, DIO0 on PD2, with the
 * datasheet's LoRa register map as far as the driver uses it: register reads/writes with address
 * auto-increment, the FIFO through RegFifoAddrPtr, RegOpMode (LoRa bit only in sleep), TX of
 * RegPayloadLength bytes from RegFifoTxBaseAddr taking the LoRa time on air of the configured
 * SF/BW/CR/preamble, then TxDone and standby; reception only in RX continuous, into
 * RegFifoRxBaseAddr with RxNbBytes/FifoRxCurrentAddr and RxDone; IRQ flags cleared by writing 1;
 * DIO0 = RxDone or TxDone per RegDioMapping1. No RF: a packet arrives whole (or flagged corrupt), or not at all.
 *
 * Commands on stdin, one per line; each answers one JSON line on stdout (I: robot chip 0..N-1,
 * default 0):
 *   s [I]        state: cycles, simulated and wall seconds, duty/dir per motor, rising edges per
 *                motor (total and signed by the DIR pin) and the simulated time of each motor's
 *                last one, resets seen (pc back at 0), UART bytes in/out, collisions on the channel
 *   reset [I]    reset the robot chip now (as the RESET pin would); answers the state after it
 *   off I, on I  switch robot chip I off (nothing runs, its radio is deaf and mute) and on (it boots)
 *   auto 0|1     switch the PWM-driven encoder model off/on (off: motors run without pulses)
 *   pulse M N    raise N pulses on encoder M (0-3) now, whatever the PWM
 *   radio        each chip's radio model: registers the driver set, packets sent/received,
 *                the packets sent since the last `radio` (hex; one chip: the robot's replies)
 *   rx HEX       one chip: deliver a LoRa packet (hex bytes) to the chip's radio now
 *   q            quit
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/select.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "avr_eeprom.h"
#include "avr_ioport.h"
#include "avr_spi.h"
#include "avr_uart.h"
#include "sim_io.h"
#include "sim_avr.h"
#include "sim_elf.h"
#include "sim_irq.h"
#include "sim_cycle_timers.h"
#include "sim_time.h"

#define NM 4
#define RXQ 8192
#define TXLOG 16

static volatile sig_atomic_t quit_flag;
static FILE *jout;                          /* the JSON channel (stdout; simavr's chatter goes to stderr) */
static double wall0;

static double wall(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

/* ---------------------------------------------------------------------------- chips */
struct chip;

typedef struct {
    struct chip *chip;
    uint8_t reg[128];
    uint8_t fifo[256];
    int nss_low, nbytes, write;
    uint8_t addr;
    avr_irq_t *spi_in, *dio0;
    int tx_active, collided;
    long tx_count, rx_count, rx_missed, rx_lost, rx_corrupt, collisions;
    uint8_t txlog[TXLOG][256];
    int txlog_len[TXLOG], txlog_n;
} sx_t;

typedef struct chip {
    const char *name;
    avr_t *avr;
    /* UART */
    avr_irq_t *uart_in_irq;
    avr_uart_t *uart;                       /* simavr's UART0 model (its byte time is set from here) */
    int uart_xon, bridged;
    uint8_t rxq[RXQ];
    unsigned rxq_head, rxq_tail;
    uint8_t txbuf[RXQ];
    unsigned tx_len;
    unsigned long uart_in, uart_out, rx_off_lost;
    unsigned rxq_max;                       /* the most bytes the input queue held */
    unsigned long rxq_full;                 /* times the queue was full (the pty left unread) */
    /* reset detection */
    int at_zero;
    unsigned long resets;
    /* radio */
    int has_radio;
    sx_t sx;
    /* power: an `off` chip does not run, hears and sends nothing; `on` boots it (EEPROM kept) */
    int off;
    /* encoders (robot chips) */
    int is_robot;
    avr_irq_t *enc_irq[NM];
    double enc_phase[NM];                   /* half periods accumulated */
    long enc_rises[NM], enc_signed[NM], enc_pending[NM];
    double enc_t_rise[NM];                  /* simulated time of the last rising edge */
    uint8_t enc_ext;
} chip_t;

#define MAX_ROBOTS 4
static chip_t chips[MAX_ROBOTS + 1];
static unsigned long long n_runs, n_sleeping;   /* avr_run() calls, and those that found the CPU asleep */
static int n_chips = 1, n_robots = 1;
static chip_t *robot = &chips[0], *host = &chips[0];
/* the shared channel's faults (--p-loss, --p-corrupt: per packet and receiver) and their generator */
static double p_loss, p_corrupt;
static uint64_t rng_state = 0x9E3779B97F4A7C15ULL;
static long air_collisions;                 /* transmissions lost because another overlapped them */

static double urand(void)
{
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 7;
    rng_state ^= rng_state << 17;
    return (double)(rng_state >> 11) / 9007199254740992.0;
}
static int pty_master = -1, pty_slave = -1;
static double baud = 57600.0;

static double sim_s_of(chip_t *c)
{
    return (double)c->avr->cycle / (double)c->avr->frequency;
}

/* ---------------------------------------------------------------------------- encoders (robots) */
static int auto_enc = 1;
static double enc_rate = 2000.0;            /* pulses / s at duty 255 */
static const double ENC_TICK_US = 20.0;

/* data-space addresses of the ATmega328P registers behind common/board.h's motor macros (M0..M3: OCR,
 * TCCRA/COM and DIR pins); a host program cannot include avr/io.h, so they are spelt out here */
#define R_PORTB 0x25
#define R_PORTD 0x2B
#define R_TCCR0A 0x44
#define R_OCR0A 0x47
#define R_OCR0B 0x48
#define R_TCCR1A 0x80
#define R_OCR1AL 0x88
#define R_OCR1BL 0x8A

static int duty(chip_t *c, int m)
{
    uint8_t *d = c->avr->data;
    switch (m) {
    case 0: return (d[R_TCCR0A] & 0x80) ? d[R_OCR0A] : 0;
    case 1: return (d[R_TCCR0A] & 0x20) ? d[R_OCR0B] : 0;
    case 2: return (d[R_TCCR1A] & 0x80) ? d[R_OCR1AL] : 0;
    default: return (d[R_TCCR1A] & 0x20) ? d[R_OCR1BL] : 0;
    }
}

/* +1 wheel forward (DIR low), -1 backward */
static int dir(chip_t *c, int m)
{
    uint8_t *d = c->avr->data;
    int hi;
    switch (m) {
    case 0: hi = d[R_PORTD] & (1 << 4); break;
    case 1: hi = d[R_PORTD] & (1 << 7); break;
    case 2: hi = d[R_PORTB] & (1 << 0); break;
    default: hi = d[R_PORTD] & (1 << 3); break;
    }
    return hi ? -1 : 1;
}

static int enc_level(chip_t *c, int m)
{
    return c->enc_irq[m]->value != 0;
}

/* The encoder lines are driven from outside: tell the port, or simavr's pull-up emulation re-raises
 * them to 1 on every PORTC write (the radio's NSS toggles) and the firmware sees false edges. */
static void enc_external(chip_t *c)
{
    avr_ioport_external_t e = {.name = 'C', .mask = 0x0F, .value = c->enc_ext};
    avr_ioctl(c->avr, AVR_IOCTL_IOPORT_SET_EXTERNAL('C'), &e);
}

static void enc_set(chip_t *c, int m, int level)
{
    if (level == enc_level(c, m))
        return;
    c->enc_ext = (uint8_t)(level ? c->enc_ext | (1 << m) : c->enc_ext & ~(1 << m));
    enc_external(c);
    if (level) {
        c->enc_rises[m]++;
        c->enc_signed[m] += dir(c, m);
        c->enc_t_rise[m] = sim_s_of(c);
    }
    avr_raise_irq(c->enc_irq[m], level);
}

static avr_cycle_count_t enc_tick(avr_t *a, avr_cycle_count_t when, void *param)
{
    chip_t *c = param;
    for (int m = 0; m < NM; m++) {
        double rate = 0;                     /* pulses per second now */
        if (c->enc_pending[m] > 0 || (enc_level(c, m) && !auto_enc))
            rate = enc_rate;
        else if (auto_enc)
            rate = enc_rate * duty(c, m) / 255.0;
        if (rate <= 0) {
            c->enc_phase[m] = 0;
            continue;
        }
        c->enc_phase[m] += 2.0 * rate * ENC_TICK_US * 1e-6;
        if (c->enc_phase[m] >= 1.0) {
            c->enc_phase[m] -= 1.0;
            if (!enc_level(c, m)) {
                enc_set(c, m, 1);
                if (c->enc_pending[m] > 0)
                    c->enc_pending[m]--;
            } else {
                enc_set(c, m, 0);
            }
        }
    }
    return when + avr_usec_to_cycles(a, ENC_TICK_US);
}

/* ---------------------------------------------------------------------------- SX1278 model */
#define SX_FIFO 0x00
#define SX_OPMODE 0x01
#define SX_ADDR_PTR 0x0D
#define SX_TX_BASE 0x0E
#define SX_RX_BASE 0x0F
#define SX_RX_CURRENT 0x10
#define SX_IRQ 0x12
#define SX_RX_NB 0x13
#define SX_MC1 0x1D
#define SX_MC2 0x1E
#define SX_PRE_MSB 0x20
#define SX_PRE_LSB 0x21
#define SX_PLEN 0x22
#define SX_DIOMAP1 0x40
#define SX_VERSION 0x42

static void sx_reset(sx_t *s)
{
    memset(s->reg, 0, sizeof s->reg);
    s->reg[SX_OPMODE] = 0x09;                /* FSK, low-frequency mode, standby */
    s->reg[0x06] = 0x6C; s->reg[0x07] = 0x80; s->reg[0x08] = 0x00;
    s->reg[0x09] = 0x4F;
    s->reg[SX_MC1] = 0x72; s->reg[SX_MC2] = 0x70; s->reg[SX_PRE_LSB] = 0x08; s->reg[SX_PLEN] = 0x01;
    s->reg[0x39] = 0x12;
    s->reg[SX_VERSION] = 0x12;
    s->tx_active = 0;
}

static void sx_dio0(sx_t *s)
{
    int map = s->reg[SX_DIOMAP1] >> 6;
    int level = (map == 0 && (s->reg[SX_IRQ] & 0x40)) || (map == 1 && (s->reg[SX_IRQ] & 0x08));
    avr_raise_irq(s->dio0, level);
}

/* LoRa time on air (Semtech SX1276/77/78 datasheet, section 4.1.1.6), seconds */
static double sx_airtime(sx_t *s, int len)
{
    static const double bw_hz[10] = {7.8e3, 10.4e3, 15.6e3, 20.8e3, 31.25e3, 41.7e3, 62.5e3, 125e3, 250e3, 500e3};
    int bwi = s->reg[SX_MC1] >> 4, cr = (s->reg[SX_MC1] >> 1) & 7, implicit = s->reg[SX_MC1] & 1;
    int sf = s->reg[SX_MC2] >> 4, crc = (s->reg[SX_MC2] >> 2) & 1;
    int pre = (s->reg[SX_PRE_MSB] << 8) | s->reg[SX_PRE_LSB];
    double bw = bw_hz[bwi < 10 ? bwi : 7];
    double tsym = pow(2, sf) / bw;
    int de = tsym > 16e-3;
    double num = 8.0 * len - 4.0 * sf + 28 + 16 * crc - 20 * implicit;
    double n = ceil(num / (4.0 * (sf - 2 * de)));
    double payload_sym = 8 + (n > 0 ? n : 0) * (cr + 4);
    return (pre + 4.25) * tsym + payload_sym * tsym;
}

static void sx_receive(sx_t *s, const uint8_t *p, int len, int bad_crc)
{
    if (s->chip->off || !(s->reg[SX_OPMODE] & 0x80) || (s->reg[SX_OPMODE] & 7) != 5) {
        s->rx_missed++;                      /* not listening (or switched off) */
        return;
    }
    uint8_t base = s->reg[SX_RX_BASE];
    for (int i = 0; i < len; i++)
        s->fifo[(uint8_t)(base + i)] = p[i];
    s->reg[SX_RX_CURRENT] = base;
    s->reg[SX_RX_NB] = (uint8_t)len;
    s->reg[SX_IRQ] |= 0x40 | 0x10 | (bad_crc ? 0x20 : 0);   /* RxDone, ValidHeader (, PayloadCrcError) */
    s->rx_count++;
    sx_dio0(s);
}

static avr_cycle_count_t sx_tx_done(avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)a; (void)when;
    sx_t *s = param;
    int len = s->reg[SX_PLEN];
    uint8_t pkt[256];
    for (int i = 0; i < len; i++)
        pkt[i] = s->fifo[(uint8_t)(s->reg[SX_TX_BASE] + i)];
    s->tx_active = 0;
    s->tx_count++;
    s->reg[SX_IRQ] |= 0x08;                  /* TxDone; the chip returns to standby */
    s->reg[SX_OPMODE] = (uint8_t)((s->reg[SX_OPMODE] & ~7) | 1);
    sx_dio0(s);
    if (s->txlog_n < TXLOG) {
        memcpy(s->txlog[s->txlog_n], pkt, (size_t)len);
        s->txlog_len[s->txlog_n++] = len;
    }
    if (s->collided) {                       /* another transmission overlapped this one: both lost */
        s->collisions++;
        air_collisions++;
        return 0;
    }
    for (int i = 0; i < n_chips; i++) {      /* the one channel: every other radio hears it */
        chip_t *c = &chips[i];
        if (c == s->chip || !c->has_radio)
            continue;
        if (p_loss > 0 && urand() < p_loss) {
            c->sx.rx_lost++;
            continue;
        }
        if (p_corrupt > 0 && urand() < p_corrupt && len > 0) {
            uint8_t bad[256];
            memcpy(bad, pkt, (size_t)len);
            bad[(int)(urand() * len) % len] ^= (uint8_t)(1 << (int)(urand() * 8) % 8);
            c->sx.rx_corrupt++;
            sx_receive(&c->sx, bad, len, 1);      /* the LoRa payload CRC catches it */
            continue;
        }
        sx_receive(&c->sx, pkt, len, 0);
    }
    return 0;
}

static void sx_write_reg(sx_t *s, uint8_t addr, uint8_t v)
{
    switch (addr) {
    case SX_FIFO:
        s->fifo[s->reg[SX_ADDR_PTR]++] = v;
        return;
    case SX_OPMODE: {
        uint8_t old = s->reg[SX_OPMODE];
        if ((old & 7) != 0)                  /* LongRangeMode changes only in sleep */
            v = (uint8_t)((v & 0x7F) | (old & 0x80));
        s->reg[SX_OPMODE] = v;
        if ((v & 0x80) && (v & 7) == 3 && !s->tx_active && !s->chip->off) {
            s->tx_active = 1;
            s->collided = 0;
            for (int i = 0; i < n_chips; i++)    /* overlapping transmissions: both are lost */
                if (&chips[i] != s->chip && chips[i].has_radio && chips[i].sx.tx_active)
                    s->collided = chips[i].sx.collided = 1;
            avr_cycle_timer_register_usec(s->chip->avr, (uint32_t)(sx_airtime(s, s->reg[SX_PLEN]) * 1e6),
                                          sx_tx_done, s);
        }
        return;
    }
    case SX_IRQ:
        s->reg[SX_IRQ] &= (uint8_t)~v;
        sx_dio0(s);
        return;
    case SX_VERSION:
    case SX_RX_CURRENT:
    case SX_RX_NB:
        return;                              /* read-only */
    default:
        s->reg[addr] = v;
        if (addr == SX_DIOMAP1)
            sx_dio0(s);
    }
}

static uint8_t sx_read_reg(sx_t *s, uint8_t addr)
{
    if (addr == SX_FIFO)
        return s->fifo[s->reg[SX_ADDR_PTR]++];
    return s->reg[addr];
}

static void sx_spi_cb(avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    sx_t *s = param;
    uint8_t resp = 0;
    if (!s->nss_low)
        return;                              /* not selected: MISO floats, SPDR keeps the sent byte */
    if (s->nbytes == 0) {
        s->addr = value & 0x7F;
        s->write = (value & 0x80) != 0;
    } else {
        if (s->write)
            sx_write_reg(s, s->addr, (uint8_t)value);
        else
            resp = sx_read_reg(s, s->addr);
        if (s->addr != SX_FIFO)
            s->addr = (s->addr + 1) & 0x7F;
    }
    s->nbytes++;
    avr_raise_irq(s->spi_in, resp);
}

static void sx_nss_cb(avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    sx_t *s = param;
    s->nss_low = value == 0;
    s->nbytes = 0;
}

static void sx_rst_cb(avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    if (value == 0)
        sx_reset(param);
}

static void sx_attach(chip_t *c)
{
    sx_t *s = &c->sx;
    c->has_radio = 1;
    s->chip = c;
    sx_reset(s);
    s->spi_in = avr_io_getirq(c->avr, AVR_IOCTL_SPI_GETIRQ(0), SPI_IRQ_INPUT);
    s->spi_in->flags &= ~IRQ_FLAG_FILTERED;  /* the same byte twice must arrive twice */
    avr_irq_register_notify(avr_io_getirq(c->avr, AVR_IOCTL_SPI_GETIRQ(0), SPI_IRQ_OUTPUT), sx_spi_cb, s);
    avr_irq_register_notify(avr_io_getirq(c->avr, AVR_IOCTL_IOPORT_GETIRQ('C'), 4), sx_nss_cb, s);
    avr_irq_register_notify(avr_io_getirq(c->avr, AVR_IOCTL_IOPORT_GETIRQ('C'), 5), sx_rst_cb, s);
    s->dio0 = avr_io_getirq(c->avr, AVR_IOCTL_IOPORT_GETIRQ('D'), 2);   /* low from reset: not raised,
        or simavr's INT0 low-level poll starts before the firmware sets rising-edge sensing */
}

/* ---------------------------------------------------------------------------- UART <-> pty */
static void uart_out_cb(avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    chip_t *c = param;
    c->uart_out++;
    if (c->bridged && c->tx_len < sizeof c->txbuf)
        c->txbuf[c->tx_len++] = (uint8_t)value;
}

static void xon_cb(avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)value;
    ((chip_t *)param)->uart_xon = 1;
}

static void xoff_cb(avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)value;
    ((chip_t *)param)->uart_xon = 0;
}

#define R_UCSR0B 0xC1
#define RXEN0_BIT 4

static unsigned rxq_len(const chip_t *c)
{
    return (c->rxq_head + RXQ - c->rxq_tail) % RXQ;
}

/* one byte time of the line: 10 bits (start, 8 data, stop) at the host's baud rate */
static avr_cycle_count_t byte_cycles(avr_t *a)
{
    return (avr_cycle_count_t)(10.0 * a->frequency / baud + 0.5);
}

static avr_cycle_count_t uart_feed(avr_t *a, avr_cycle_count_t when, void *param)
{
    chip_t *c = param;
    if (c->uart)
        c->uart->cycles_per_byte = byte_cycles(a);   /* simavr recomputes it (11 bits) at each UBRR write */
    if (c->rxq_head != c->rxq_tail && c->uart_xon) {
        uint8_t b = c->rxq[c->rxq_tail];
        c->rxq_tail = (c->rxq_tail + 1) % RXQ;
        if (a->data[R_UCSR0B] & (1 << RXEN0_BIT)) {
            c->uart_in++;
            avr_raise_irq(c->uart_in_irq, b);
        } else {
            c->rx_off_lost++;                         /* the receiver is off: the line's byte is gone */
        }
    }
    return when + byte_cycles(a);
}

static void flush_tx(chip_t *c)
{
    unsigned off = 0;
    while (off < c->tx_len) {
        ssize_t w = write(pty_master, c->txbuf + off, c->tx_len - off);
        if (w <= 0)
            break;                           /* nobody reading and the pty full: drop the rest */
        off += (unsigned)w;
    }
    c->tx_len = 0;
}

/* read from the pty only what the queue can hold: when it is full the pty stays unread and its
 * writer blocks (back-pressure), so no byte is ever dropped here */
static void read_pty(chip_t *c)
{
    uint8_t buf[512];
    unsigned room = RXQ - 1 - rxq_len(c);
    if (room == 0)
        return;
    ssize_t n = read(pty_master, buf, room < sizeof buf ? room : sizeof buf);
    for (ssize_t i = 0; i < n; i++) {
        c->rxq[c->rxq_head] = buf[i];
        c->rxq_head = (c->rxq_head + 1) % RXQ;
    }
    if (rxq_len(c) > c->rxq_max)
        c->rxq_max = rxq_len(c);
    if (rxq_len(c) == RXQ - 1)
        c->rxq_full++;                       /* full: the rest waits in the pty */
}

/* simavr 1.6's default sleep hook usleep()s through the firmware's SLEEP in wall time; the
 * pacing in main() does that job (or, at --speed 0, nothing does), so skip the cycles at once */
static void sleep_hook(avr_t *a, avr_cycle_count_t how_long)
{
    (void)a; (void)how_long;
}

static int chip_load(chip_t *c, const char *name, const char *elf, uint32_t serial, int id)
{
    elf_firmware_t fw;
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(elf, &fw) != 0) {
        fprintf(stderr, "hsp_sim: cannot read %s\n", elf);
        return -1;
    }
    strcpy(fw.mmcu, "atmega328p");
    fw.frequency = 16000000;
    c->name = name;
    c->avr = avr_make_mcu_by_name(fw.mmcu);
    if (!c->avr) {
        fprintf(stderr, "hsp_sim: simavr has no atmega328p\n");
        return -1;
    }
    avr_init(c->avr);
    c->avr->log = LOG_WARNING;
    avr_load_firmware(c->avr, &fw);
    c->avr->frequency = fw.frequency;
    /* the EEPROM of a chip flashed with the .hex (avrdude's chip erase): all 0xFF, whatever the ELF's
     * .eeprom section holds; it keeps what the firmware writes across resets, as the chip does */
    static uint8_t erased[1024];
    memset(erased, 0xFF, sizeof erased);
    if (serial != 0xFFFFFFFFUL)                  /* the factory serial at 0x3F0 (little-endian), as `make serial` */
        for (int k = 0; k < 4; k++)
            erased[0x3F0 + k] = (uint8_t)(serial >> (8 * k));
    if (id >= 0) {                               /* an id configured before (0x3F4, complement at 0x3F5) */
        erased[0x3F4] = (uint8_t)id;
        erased[0x3F5] = (uint8_t)~id;
    }
    avr_eeprom_desc_t ee = {.ee = erased, .offset = 0, .size = sizeof erased};
    avr_ioctl(c->avr, AVR_IOCTL_EEPROM_SET, &ee);
    c->avr->sleep = sleep_hook;

    uint32_t flags = 0;
    avr_ioctl(c->avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
    avr_ioctl(c->avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    c->uart_xon = 1;
    c->uart_in_irq = avr_io_getirq(c->avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    for (avr_io_t *io = c->avr->io_port; io; io = io->next)
        if (!strcmp(io->kind, "uart") && ((avr_uart_t *)io)->name == '0')
            c->uart = (avr_uart_t *)io;
    avr_irq_register_notify(avr_io_getirq(c->avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), uart_out_cb, c);
    avr_irq_register_notify(avr_io_getirq(c->avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON), xon_cb, c);
    avr_irq_register_notify(avr_io_getirq(c->avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF), xoff_cb, c);
    avr_cycle_timer_register_usec(c->avr, 200, uart_feed, c);
    return 0;
}

/* after a reset (simavr's avr_reset drops every cycle timer): the line, the encoders and the radio
 * model's transmitter go on */
static void chip_after_reset(chip_t *c)
{
    c->resets++;
    c->at_zero = 1;
    c->uart_xon = 1;
    avr_cycle_timer_cancel(c->avr, uart_feed, c);
    avr_cycle_timer_register_usec(c->avr, 200, uart_feed, c);
    if (c->has_radio)
        c->sx.tx_active = 0;                 /* its TxDone timer is gone; the driver resets the radio anyway */
    if (c->is_robot) {
        avr_cycle_timer_cancel(c->avr, enc_tick, c);
        avr_cycle_timer_register_usec(c->avr, (uint32_t)ENC_TICK_US, enc_tick, c);
        enc_external(c);
    }
}

/* ---------------------------------------------------------------------------- commands */
static void print_state(chip_t *robot)
{
    double w = wall() - wall0, s = sim_s_of(robot);
    fprintf(jout, "{\"ev\": \"state\", \"cycle\": %llu, \"sim_s\": %.6f, \"wall_s\": %.6f, \"speed\": %.4f, "
            "\"duty\": [%d, %d, %d, %d], \"dir\": [%d, %d, %d, %d], \"rises\": [%ld, %ld, %ld, %ld], "
            "\"signed\": [%ld, %ld, %ld, %ld], \"resets\": %lu, \"uart_in\": %lu, \"uart_out\": %lu, "
            "\"auto\": %d, \"pending\": %ld, \"t_rise\": [%.6f, %.6f, %.6f, %.6f]",
            (unsigned long long)robot->avr->cycle, s, w, w > 0 ? s / w : 0.0,
            duty(robot, 0), duty(robot, 1), duty(robot, 2), duty(robot, 3),
            dir(robot, 0), dir(robot, 1), dir(robot, 2), dir(robot, 3),
            robot->enc_rises[0], robot->enc_rises[1], robot->enc_rises[2], robot->enc_rises[3],
            robot->enc_signed[0], robot->enc_signed[1], robot->enc_signed[2], robot->enc_signed[3], robot->resets,
            host->uart_in, host->uart_out, auto_enc,
            robot->enc_pending[0] + robot->enc_pending[1] + robot->enc_pending[2] + robot->enc_pending[3],
            robot->enc_t_rise[0], robot->enc_t_rise[1], robot->enc_t_rise[2], robot->enc_t_rise[3]);
    fprintf(jout, ", \"runs\": %llu, \"sleeping\": %llu", n_runs, n_sleeping);
    fprintf(jout, ", \"rx_queued\": %u, \"rxq_max\": %u, \"rxq_full\": %lu, \"rx_off_lost\": %lu",
            rxq_len(host), host->rxq_max, host->rxq_full, host->rx_off_lost);
    if (n_chips > 1)
        fprintf(jout, ", \"rfctl_sim_s\": %.6f, \"rfctl_resets\": %lu", sim_s_of(host), host->resets);
    fprintf(jout, ", \"robot\": %d, \"off\": %d, \"collisions\": %ld}\n", (int)(robot - chips), robot->off,
            air_collisions);
    fflush(jout);
}

static void print_radio(void)
{
    fprintf(jout, "{\"ev\": \"radio\", \"chips\": {");
    for (int i = 0; i < n_chips; i++) {
        chip_t *c = &chips[i];
        sx_t *s = &c->sx;
        fprintf(jout, "%s\"%s\": ", i ? ", " : "", c->name);
        if (!c->has_radio) {
            fprintf(jout, "null");
            continue;
        }
        fprintf(jout, "{\"opmode\": %u, \"frf\": %u, \"mc1\": %u, \"mc2\": %u, \"mc3\": %u, \"sync\": %u, "
                "\"pa\": %u, \"preamble\": %u, \"dio_map1\": %u, \"tx\": %ld, \"rx\": %ld, \"rx_missed\": %ld, "
                "\"rx_lost\": %ld, \"rx_corrupt\": %ld, \"collisions\": %ld, \"airtime_31\": %.6f, \"sent\": [",
                s->reg[SX_OPMODE], (s->reg[6] << 16) | (s->reg[7] << 8) | s->reg[8], s->reg[SX_MC1],
                s->reg[SX_MC2], s->reg[0x26], s->reg[0x39], s->reg[0x09],
                (s->reg[SX_PRE_MSB] << 8) | s->reg[SX_PRE_LSB], s->reg[SX_DIOMAP1], s->tx_count, s->rx_count,
                s->rx_missed, s->rx_lost, s->rx_corrupt, s->collisions, sx_airtime(s, 31));
        for (int k = 0; k < s->txlog_n; k++) {
            fprintf(jout, "%s\"", k ? ", " : "");
            for (int j = 0; j < s->txlog_len[k]; j++)
                fprintf(jout, "%02x", s->txlog[k][j]);
            fprintf(jout, "\"");
        }
        s->txlog_n = 0;
        fprintf(jout, "]}");
    }
    fprintf(jout, "}}\n");
}

/* robot chip i (0-based) of a command, or NULL */
static chip_t *robot_arg(int i)
{
    return i >= 0 && i < n_robots ? &chips[i] : NULL;
}

static void command(const char *c)
{
    int m, v, i;
    long n;
    chip_t *r;
    if (!strcmp(c, "s")) {
        print_state(robot);
        return;
    } else if (sscanf(c, "s %d", &i) == 1 && (r = robot_arg(i))) {
        print_state(r);
        return;
    } else if (sscanf(c, "auto %d", &v) == 1) {
        auto_enc = v != 0;
        fprintf(jout, "{\"ev\": \"ok\", \"auto\": %d}\n", auto_enc);
    } else if (sscanf(c, "pulse %d %ld", &m, &n) == 2 && m >= 0 && m < NM && n >= 0) {
        robot->enc_pending[m] += n;
        fprintf(jout, "{\"ev\": \"ok\", \"pulse\": [%d, %ld]}\n", m, n);
    } else if (!strcmp(c, "reset") || (sscanf(c, "reset %d", &i) == 1 && robot_arg(i))) {
        r = strcmp(c, "reset") ? robot_arg(i) : robot;
        avr_reset(r->avr);
        chip_after_reset(r);
        print_state(r);
        return;
    } else if (sscanf(c, "off %d", &i) == 1 && (r = robot_arg(i))) {
        r->off = 1;                          /* switched off: no cycles run, the radio is deaf and mute */
        if (r->has_radio)
            r->sx.tx_active = 0;
        print_state(r);
        return;
    } else if (sscanf(c, "on %d", &i) == 1 && (r = robot_arg(i))) {
        if (r->off) {                        /* power-up: a boot from the reset vector, EEPROM kept */
            r->off = 0;
            avr_reset(r->avr);
            chip_after_reset(r);
            if (r->has_radio)
                sx_reset(&r->sx);
        }
        print_state(r);
        return;
    } else if (!strcmp(c, "radio")) {
        print_radio();
    } else if (!strncmp(c, "rx ", 3) && robot->has_radio && n_chips == 1) {
        uint8_t pkt[256];
        int len = 0;
        for (const char *p = c + 3; p[0] && p[1] && len < 255; p += 2) {
            unsigned b;
            if (sscanf(p, "%2x", &b) != 1)
                break;
            pkt[len++] = (uint8_t)b;
        }
        sx_receive(&robot->sx, pkt, len, 0);
        fprintf(jout, "{\"ev\": \"ok\", \"rx\": %d}\n", len);
    } else if (!strcmp(c, "q")) {
        quit_flag = 1;
        fprintf(jout, "{\"ev\": \"bye\"}\n");
    } else {
        fprintf(jout, "{\"ev\": \"error\", \"command\": \"%.40s\"}\n", c);
    }
    fflush(jout);
}

static char cmdbuf[1024];
static size_t cmdlen;

static void read_stdin(void)
{
    char buf[512];
    ssize_t n = read(0, buf, sizeof buf);
    if (n == 0) {
        quit_flag = 1;                       /* the test went away */
        return;
    }
    for (ssize_t i = 0; i < n; i++) {
        if (buf[i] == '\n') {
            cmdbuf[cmdlen] = 0;
            command(cmdbuf);
            cmdlen = 0;
        } else if (cmdlen < sizeof cmdbuf - 1) {
            cmdbuf[cmdlen++] = buf[i];
        }
    }
}

/* wait up to timeout_s for the pty or stdin, and serve them */
static void poll_io(double timeout_s)
{
    fd_set r;
    struct timeval tv;
    FD_ZERO(&r);
    FD_SET(0, &r);
    if (rxq_len(host) < RXQ - 1)
        FD_SET(pty_master, &r);              /* a full queue leaves the pty unread: back-pressure */
    tv.tv_sec = 0;
    tv.tv_usec = timeout_s > 0 ? (long)(timeout_s * 1e6) : 0;
    if (select(pty_master + 1, &r, NULL, NULL, &tv) > 0) {
        if (FD_ISSET(pty_master, &r))
            read_pty(host);
        if (FD_ISSET(0, &r))
            read_stdin();
    }
}

static void on_signal(int s)
{
    (void)s;
    quit_flag = 1;
}

/* run chip c up to cycle target; returns its cpu state */
static int chip_run(chip_t *c, avr_cycle_count_t target)
{
    int state = cpu_Running;
    if (c->off) {                            /* no power: time passes, nothing runs (`on` resets it) */
        if (c->avr->cycle < target)
            c->avr->cycle = target;
        return state;
    }
    while (c->avr->cycle < target) {
        state = avr_run(c->avr);
        n_runs++;
        if (state == cpu_Sleeping)
            n_sleeping++;
        if (c->avr->pc == 0) {
            if (!c->at_zero)
                chip_after_reset(c);
        } else {
            c->at_zero = 0;
        }
        if (state == cpu_Done || state == cpu_Crashed)
            break;
    }
    return state;
}

int main(int argc, char **argv)
{
    double speed = 1.0;
    const char *elf = NULL, *rfctl_elf = NULL, *ids = NULL;
    int radio = 0;
    uint32_t serial0 = 0x48530001UL;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--speed") && i + 1 < argc)
            speed = atof(argv[++i]);
        else if (!strcmp(argv[i], "--enc-rate") && i + 1 < argc)
            enc_rate = atof(argv[++i]);
        else if (!strcmp(argv[i], "--baud") && i + 1 < argc)
            baud = atof(argv[++i]);
        else if (!strcmp(argv[i], "--no-auto"))
            auto_enc = 0;
        else if (!strcmp(argv[i], "--radio"))
            radio = 1;
        else if (!strcmp(argv[i], "--rfctl") && i + 1 < argc)
            rfctl_elf = argv[++i];
        else if (!strcmp(argv[i], "--robots") && i + 1 < argc)
            n_robots = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--ids") && i + 1 < argc)
            ids = argv[++i];
        else if (!strcmp(argv[i], "--serial") && i + 1 < argc)
            serial0 = (uint32_t)strtoul(argv[++i], NULL, 16);
        else if (!strcmp(argv[i], "--p-loss") && i + 1 < argc)
            p_loss = atof(argv[++i]);
        else if (!strcmp(argv[i], "--p-corrupt") && i + 1 < argc)
            p_corrupt = atof(argv[++i]);
        else if (!strcmp(argv[i], "--seed") && i + 1 < argc)
            rng_state ^= (uint64_t)strtoull(argv[++i], NULL, 10) * 0x2545F4914F6CDD1DULL;
        else
            elf = argv[i];
    }
    if (!elf || n_robots < 1 || n_robots > MAX_ROBOTS || (n_robots > 1 && !rfctl_elf)) {
        fprintf(stderr, "usage: %s [--speed S] [--enc-rate R] [--baud B] [--no-auto] [--radio] "
                "[--rfctl rfctl.elf [--robots 1-%d]] [--ids 1,2,..] [--serial HEX] [--p-loss P] [--p-corrupt P] "
                "[--seed N] firmware.elf\n", argv[0], MAX_ROBOTS);
        return 2;
    }
    int jfd = dup(1);                          /* JSON on the real stdout ... */
    dup2(2, 1);                                /* ... simavr's printf()s to stderr */
    jout = fdopen(jfd, "w");

    static const char *names[MAX_ROBOTS] = {"robot", "robot1", "robot2", "robot3"};
    const char *id_list = ids;
    for (int i = 0; i < n_robots; i++) {       /* robot i: serial0 + i, the i-th of --ids (else none) */
        int id = -1;
        if (id_list && *id_list) {
            id = atoi(id_list);
            id_list = strchr(id_list, ',');
            id_list = id_list ? id_list + 1 : NULL;
        }
        if (chip_load(&chips[i], names[i], elf, serial0 + (uint32_t)i, id))
            return 1;
        chips[i].is_robot = 1;
    }
    n_chips = n_robots;
    if (rfctl_elf) {
        if (chip_load(&chips[n_robots], "rfctl", rfctl_elf, 0xFFFFFFFFUL, -1))
            return 1;
        n_chips = n_robots + 1;
        host = &chips[n_robots];
        radio = 1;
    }
    host->bridged = 1;
    if (radio)
        for (int i = 0; i < n_chips; i++)
            sx_attach(&chips[i]);
    for (int i = 0; i < n_robots; i++) {
        chip_t *c = &chips[i];
        enc_external(c);                       /* the encoders hold their lines low */
        for (int m = 0; m < NM; m++) {
            c->enc_irq[m] = avr_io_getirq(c->avr, AVR_IOCTL_IOPORT_GETIRQ('C'), m);
            avr_raise_irq(c->enc_irq[m], 0);
        }
        avr_cycle_timer_register_usec(c->avr, (uint32_t)ENC_TICK_US, enc_tick, c);
    }

    pty_master = posix_openpt(O_RDWR | O_NOCTTY);
    if (pty_master < 0 || grantpt(pty_master) || unlockpt(pty_master)) {
        perror("hsp_sim: pty");
        return 1;
    }
    const char *slave_name = ptsname(pty_master);
    pty_slave = open(slave_name, O_RDWR | O_NOCTTY);    /* held open so the master never sees EIO */
    struct termios t;
    tcgetattr(pty_slave, &t);
    cfmakeraw(&t);
    tcsetattr(pty_slave, TCSANOW, &t);
    fcntl(pty_master, F_SETFL, fcntl(pty_master, F_GETFL) | O_NONBLOCK);
    fcntl(0, F_SETFL, fcntl(0, F_GETFL) | O_NONBLOCK);
    signal(SIGTERM, on_signal);
    signal(SIGINT, on_signal);
    signal(SIGPIPE, SIG_IGN);

    fprintf(jout, "{\"port\": \"%s\", \"pid\": %d, \"freq\": %u, \"speed\": %g, \"enc_rate\": %g, \"baud\": %g, "
            "\"chips\": %d, \"radio\": %d, \"uart\": \"%s\", \"robots\": %d}\n",
            slave_name, (int)getpid(), (unsigned)robot->avr->frequency, speed, enc_rate, baud, n_chips, radio,
            host->name, n_robots);
    fflush(jout);

    wall0 = wall();
    int state = cpu_Running;
    const avr_cycle_count_t slice = 800;       /* 50 us: the chips run in lockstep slices */
    avr_cycle_count_t target = 0;
    while (!quit_flag) {
        for (int k = 0; k < 5 && state != cpu_Done && state != cpu_Crashed; k++) {
            target += slice;
            for (int i = 0; i < n_chips; i++) {
                int st = chip_run(&chips[i], target);
                if (st == cpu_Done || st == cpu_Crashed) {
                    fprintf(stderr, "hsp_sim: %s firmware stopped (state %d) at pc 0x%x\n", chips[i].name, st,
                            chips[i].avr->pc);
                    state = st;
                }
            }
        }
        if (state == cpu_Done || state == cpu_Crashed)
            break;
        if (host->tx_len)
            flush_tx(host);
        double ahead = speed > 0 ? sim_s_of(robot) / speed - (wall() - wall0) : 0;
        poll_io(ahead > 0 ? (ahead < 0.005 ? ahead : 0.005) : 0);
    }
    flush_tx(host);
    return state == cpu_Crashed ? 1 : 0;
}
