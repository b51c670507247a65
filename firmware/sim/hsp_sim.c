/* hsp_sim: the robot firmware under simavr (libsimavr 1.6), its UART bridged to a pty, its four
 * encoders simulated.
 *
 *   hsp_sim [--speed S] [--enc-rate R] [--baud B] [--no-auto] firmware.elf
 *
 * Prints one JSON line {"port": "/dev/pts/N", "pid": ..., "freq": ...} on stdout, then runs the
 * ATmega328P at 16 MHz. The pty carries the firmware's UART both ways, one byte per 10 bit times
 * at B baud (57600) into the chip, so hsp_lib.link.RobotLink talks to it unchanged.
 * --speed S paces simulated time to at most S x wall time (1 = real time, 0 = as fast as it goes).
 *
 * Encoders: every 20 us of simulated time the harness reads each motor's PWM duty straight from the
 * timer registers (OCR0A/OCR0B/OCR1AL/OCR1BL, counted only while the COM bits connect the pin) and
 * its DIR pin, and toggles that encoder's channel A (PC0..PC3) at R x duty/255 pulses per second
 * (R = 2000 by default, the paper's N20 at PWM 255: about 2070 counts per 30 cm at 27 cm/s).
 *
 * Commands on stdin, one per line; each answers one JSON line on stdout:
 *   s            state: cycles, simulated and wall seconds, duty/dir per motor, rising edges per
 *                motor (total and signed by the DIR pin) and the simulated time of each motor's last
 *                one, resets seen (pc back at 0),
 *                UART bytes in/out
 *   auto 0|1     switch the PWM-driven encoder model off/on (off: motors run without pulses)
 *   pulse M N    raise N pulses on encoder M (0-3) now, whatever the PWM
 *   q            quit
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/select.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "avr_ioport.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_elf.h"
#include "sim_irq.h"
#include "sim_cycle_timers.h"
#include "sim_time.h"

#define NM 4
#define RXQ 8192

static avr_t *avr;
static int pty_master = -1, pty_slave = -1;
static volatile sig_atomic_t quit_flag;

/* host -> firmware bytes */
static uint8_t rxq[RXQ];
static unsigned rxq_head, rxq_tail;
static int uart_xon = 1;
static avr_irq_t *uart_in_irq;
static unsigned long uart_in_bytes, uart_out_bytes;
static uint8_t txbuf[RXQ];
static unsigned tx_len;

/* encoders */
static avr_irq_t *enc_irq[NM];
static int enc_level[NM];
static double enc_phase[NM];                 /* half periods accumulated */
static long enc_rises[NM], enc_signed[NM], enc_pending[NM];
static double enc_t_rise[NM];                /* simulated time of the last rising edge */
static int auto_enc = 1;
static double enc_rate = 2000.0;            /* pulses / s at duty 255 */
static const double ENC_TICK_US = 20.0;

static double wall0;
static FILE *jout;                          /* the JSON channel (stdout; simavr's chatter goes to stderr) */
static unsigned long resets;          /* the pc back at 0 after the start: a reset */

static double wall(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static double sim_s(void)
{
    return (double)avr->cycle / (double)avr->frequency;
}

/* ---------------------------------------------------------------------------- motor registers */
/* data-space addresses of the ATmega328P's registers */
#define R_PORTB 0x25
#define R_PORTD 0x2B
#define R_TCCR0A 0x44
#define R_OCR0A 0x47
#define R_OCR0B 0x48
#define R_TCCR1A 0x80
#define R_OCR1AL 0x88
#define R_OCR1BL 0x8A

static int duty(int m)
{
    uint8_t *d = avr->data;
    switch (m) {
    case 0: return (d[R_TCCR0A] & 0x80) ? d[R_OCR0A] : 0;
    case 1: return (d[R_TCCR0A] & 0x20) ? d[R_OCR0B] : 0;
    case 2: return (d[R_TCCR1A] & 0x80) ? d[R_OCR1AL] : 0;
    default: return (d[R_TCCR1A] & 0x20) ? d[R_OCR1BL] : 0;
    }
}

/* +1 wheel forward (DIR low), -1 backward */
static int dir(int m)
{
    uint8_t *d = avr->data;
    int hi;
    switch (m) {
    case 0: hi = d[R_PORTD] & (1 << 4); break;
    case 1: hi = d[R_PORTD] & (1 << 7); break;
    case 2: hi = d[R_PORTB] & (1 << 0); break;
    default: hi = d[R_PORTD] & (1 << 3); break;
    }
    return hi ? -1 : 1;
}

static void enc_set(int m, int level)
{
    enc_level[m] = enc_irq[m]->value != 0;   /* the firmware's pull-up write may have raised the pin */
    if (level == enc_level[m])
        return;
    enc_level[m] = level;
    if (level) {
        enc_rises[m]++;
        enc_t_rise[m] = sim_s();
        enc_signed[m] += dir(m);
    }
    avr_raise_irq(enc_irq[m], level);
}

static avr_cycle_count_t enc_tick(avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)param;
    for (int m = 0; m < NM; m++) {
        double rate = 0;                     /* pulses per second now */
        if (enc_pending[m] > 0 || (enc_level[m] && !auto_enc))
            rate = enc_rate;
        else if (auto_enc)
            rate = enc_rate * duty(m) / 255.0;
        if (rate <= 0) {
            enc_phase[m] = 0;
            continue;
        }
        enc_phase[m] += 2.0 * rate * ENC_TICK_US * 1e-6;
        if (enc_phase[m] >= 1.0) {
            enc_phase[m] -= 1.0;
            if (!(enc_irq[m]->value != 0)) {
                enc_set(m, 1);
                if (enc_pending[m] > 0)
                    enc_pending[m]--;
            } else {
                enc_set(m, 0);
            }
        }
    }
    return when + avr_usec_to_cycles(a, ENC_TICK_US);
}

/* ---------------------------------------------------------------------------- UART <-> pty */
static double baud = 57600.0;

static void uart_out_cb(avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)param;
    uart_out_bytes++;
    if (tx_len < sizeof txbuf)
        txbuf[tx_len++] = (uint8_t)value;
}

static void xon_cb(avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)value; (void)param;
    uart_xon = 1;
}

static void xoff_cb(avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)value; (void)param;
    uart_xon = 0;
}

static avr_cycle_count_t uart_feed(avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)param;
    if (rxq_head != rxq_tail && uart_xon) {
        uint8_t b = rxq[rxq_tail];
        rxq_tail = (rxq_tail + 1) % RXQ;
        uart_in_bytes++;
        avr_raise_irq(uart_in_irq, b);
    }
    return when + avr_usec_to_cycles(a, 10.0 * 1e6 / baud);
}

static void flush_tx(void)
{
    unsigned off = 0;
    while (off < tx_len) {
        ssize_t w = write(pty_master, txbuf + off, tx_len - off);
        if (w <= 0)
            break;                           /* nobody reading and the pty full: drop the rest */
        off += (unsigned)w;
    }
    tx_len = 0;
}

static void read_pty(void)
{
    uint8_t buf[512];
    ssize_t n = read(pty_master, buf, sizeof buf);
    for (ssize_t i = 0; i < n; i++) {
        unsigned next = (rxq_head + 1) % RXQ;
        if (next == rxq_tail)
            break;
        rxq[rxq_head] = buf[i];
        rxq_head = next;
    }
}

/* ---------------------------------------------------------------------------- commands */
static void print_state(void)
{
    double w = wall() - wall0, s = sim_s();
    fprintf(jout, "{\"ev\": \"state\", \"cycle\": %llu, \"sim_s\": %.6f, \"wall_s\": %.6f, \"speed\": %.4f, "
           "\"duty\": [%d, %d, %d, %d], \"dir\": [%d, %d, %d, %d], \"rises\": [%ld, %ld, %ld, %ld], "
           "\"signed\": [%ld, %ld, %ld, %ld], \"resets\": %lu, \"uart_in\": %lu, \"uart_out\": %lu, "
           "\"auto\": %d, \"pending\": %ld, \"t_rise\": [%.6f, %.6f, %.6f, %.6f]}\n",
           (unsigned long long)avr->cycle, s, w, w > 0 ? s / w : 0.0,
           duty(0), duty(1), duty(2), duty(3), dir(0), dir(1), dir(2), dir(3),
           enc_rises[0], enc_rises[1], enc_rises[2], enc_rises[3],
           enc_signed[0], enc_signed[1], enc_signed[2], enc_signed[3], resets,
           uart_in_bytes, uart_out_bytes, auto_enc,
           enc_pending[0] + enc_pending[1] + enc_pending[2] + enc_pending[3],
           enc_t_rise[0], enc_t_rise[1], enc_t_rise[2], enc_t_rise[3]);
    fflush(jout);
}

static char cmdbuf[256];
static size_t cmdlen;

static void command(const char *c)
{
    int m, v;
    long n;
    if (!strcmp(c, "s")) {
        print_state();
    } else if (sscanf(c, "auto %d", &v) == 1) {
        auto_enc = v != 0;
        fprintf(jout, "{\"ev\": \"ok\", \"auto\": %d}\n", auto_enc);
    } else if (sscanf(c, "pulse %d %ld", &m, &n) == 2 && m >= 0 && m < NM && n >= 0) {
        enc_pending[m] += n;
        fprintf(jout, "{\"ev\": \"ok\", \"pulse\": [%d, %ld]}\n", m, n);
    } else if (!strcmp(c, "q")) {
        quit_flag = 1;
        fprintf(jout, "{\"ev\": \"bye\"}\n");
    } else {
        fprintf(jout, "{\"ev\": \"error\", \"command\": \"%.40s\"}\n", c);
    }
    fflush(jout);
}

static void read_stdin(void)
{
    char buf[256];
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
    FD_SET(pty_master, &r);
    tv.tv_sec = 0;
    tv.tv_usec = timeout_s > 0 ? (long)(timeout_s * 1e6) : 0;
    if (select(pty_master + 1, &r, NULL, NULL, &tv) > 0) {
        if (FD_ISSET(pty_master, &r))
            read_pty();
        if (FD_ISSET(0, &r))
            read_stdin();
    }
}

/* simavr 1.6's default sleep hook usleep()s through the firmware's SLEEP in wall time; the
 * pacing in main() does that job (or, at --speed 0, nothing does), so skip the cycles at once */
static void sleep_hook(avr_t *a, avr_cycle_count_t how_long)
{
    (void)a; (void)how_long;
}

static void on_signal(int s)
{
    (void)s;
    quit_flag = 1;
}

int main(int argc, char **argv)
{
    double speed = 1.0;
    const char *elf = NULL;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--speed") && i + 1 < argc)
            speed = atof(argv[++i]);
        else if (!strcmp(argv[i], "--enc-rate") && i + 1 < argc)
            enc_rate = atof(argv[++i]);
        else if (!strcmp(argv[i], "--baud") && i + 1 < argc)
            baud = atof(argv[++i]);
        else if (!strcmp(argv[i], "--no-auto"))
            auto_enc = 0;
        else
            elf = argv[i];
    }
    if (!elf) {
        fprintf(stderr, "usage: %s [--speed S] [--enc-rate R] [--baud B] [--no-auto] firmware.elf\n", argv[0]);
        return 2;
    }

    int jfd = dup(1);                          /* JSON on the real stdout ... */
    dup2(2, 1);                                /* ... simavr's printf()s to stderr */
    jout = fdopen(jfd, "w");
    elf_firmware_t fw;
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(elf, &fw) != 0) {
        fprintf(stderr, "hsp_sim: cannot read %s\n", elf);
        return 1;
    }
    strcpy(fw.mmcu, "atmega328p");
    fw.frequency = 16000000;
    avr = avr_make_mcu_by_name(fw.mmcu);
    if (!avr) {
        fprintf(stderr, "hsp_sim: simavr has no atmega328p\n");
        return 1;
    }
    avr_init(avr);
    avr->log = LOG_WARNING;
    avr_load_firmware(avr, &fw);
    avr->frequency = fw.frequency;
    avr->sleep = sleep_hook;

    uint32_t flags = 0;
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    uart_in_irq = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), uart_out_cb, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON), xon_cb, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF), xoff_cb, NULL);
    for (int m = 0; m < NM; m++) {
        enc_irq[m] = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('C'), m);
        avr_raise_irq(enc_irq[m], 0);
    }
    avr_cycle_timer_register_usec(avr, (uint32_t)ENC_TICK_US, enc_tick, NULL);
    avr_cycle_timer_register_usec(avr, 200, uart_feed, NULL);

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

    fprintf(jout, "{\"port\": \"%s\", \"pid\": %d, \"freq\": %u, \"speed\": %g, \"enc_rate\": %g, \"baud\": %g}\n",
           slave_name, (int)getpid(), (unsigned)avr->frequency, speed, enc_rate, baud);
    fflush(jout);

    wall0 = wall();
    int state = cpu_Running;
    int at_zero = 0;
    while (!quit_flag) {
        for (int k = 0; k < 4000; k++) {
            state = avr_run(avr);
            if (avr->pc == 0) {
                if (!at_zero)
                    resets++;
                at_zero = 1;
            } else {
                at_zero = 0;
            }
            if (state == cpu_Done || state == cpu_Crashed)
                break;
        }
        if (state == cpu_Done || state == cpu_Crashed) {
            fprintf(stderr, "hsp_sim: firmware stopped (state %d) at pc 0x%x\n", state, avr->pc);
            break;
        }
        if (tx_len)
            flush_tx();
        double ahead = speed > 0 ? sim_s() / speed - (wall() - wall0) : 0;
        poll_io(ahead > 0 ? (ahead < 0.005 ? ahead : 0.005) : 0);
    }
    flush_tx();
    return state == cpu_Crashed ? 1 : 0;
}
