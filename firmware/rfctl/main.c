/* hsp-kit RF controller firmware (ATmega328P, 16 MHz): the USB serial <-> radio bridge of the
 * paper's Section 4.2. The host (hsp_lib.robot.link.RobotLink) talks 57600 8N1 to the board's USB serial
 * chip; every complete frame line it sends (cut by the shared frame reader, so stray bytes and
 * over-long lines never go on air) becomes one LoRa packet, and every LoRa packet received is
 * written back to the host unchanged. The controller does not check CRCs: the robot answers a
 * damaged frame with N C, and the host ignores damaged replies, so both ends see the real link.
 *
 * The channel is shared and half duplex, and the controller schedules it by polling: it sends one
 * frame, then keeps the channel quiet until the reply that frame asks for has come (a robot-type
 * packet with the frame's sequence and id; any id for a configuration frame, which names the robot
 * by its serial) or the reply window has passed (REPLY_WINDOW_MS after its own
 * transmission ended: a robot's turnaround and the longest reply's time on air, docs/protocol.md),
 * and only then sends the next queued frame. A robot transmits only in answer to a frame addressed
 * to it, so no two robots ever transmit at once; a robot switched off costs one window per frame
 * to it and holds up nobody else. X (every robot) asks for no reply: the next frame follows after
 * GUARD_MS.
 * Lines starting with '#' are diagnostics for a terminal; the host's frame reader skips them. */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/pgmspace.h>
#include <avr/sleep.h>
#include <avr/wdt.h>
#include <stdint.h>
#include "board.h"
#include "hsp_proto.h"
#include "sx1278.h"
#include "tick.h"
#include "uart.h"

#define QUEUE 6                                   /* frames waiting for the channel */
#ifndef REPLY_WINDOW_MS
#define REPLY_WINDOW_MS 80UL                      /* turnaround + the longest reply (64 bytes: 59 ms on air) */
#endif
#ifndef GUARD_MS
#define GUARD_MS 2UL                              /* quiet time after a frame that asks for no reply */
#endif

static uint8_t q_buf[QUEUE][HSP_MAX_FRAME], q_len[QUEUE], q_head, q_count;
static hsp_reader_t reader;

/* the channel: free, sending a frame, or waiting for its reply until `until` */
enum { CH_FREE = 0, CH_SENDING = 1, CH_WAITING = 2 };
static uint8_t ch_state, ch_wants_reply, ch_id;
static uint16_t ch_seq;
static uint32_t ch_until;

/* queue a frame line; an emergency stop (type X) goes ahead of every frame waiting */
static void enqueue(const uint8_t *p, uint8_t n)
{
    uint8_t slot, i, urgent = n > HSP_OFF_TYPE && p[HSP_OFF_TYPE] == 'X';
    if (q_count == QUEUE) {                       /* full: one frame makes room (the host re-sends it) */
        if (!urgent)
            q_head = (uint8_t)((q_head + 1) % QUEUE);   /* the oldest: it is stale */
        q_count--;                                /* (an X drops the newest instead) */
    }
    if (urgent) {
        q_head = (uint8_t)((q_head + QUEUE - 1) % QUEUE);
        slot = q_head;
    } else {
        slot = (uint8_t)((q_head + q_count) % QUEUE);
    }
    for (i = 0; i < n; i++)
        q_buf[slot][i] = p[i];
    q_len[slot] = n;
    q_count++;
}

int main(void)
{
    uint8_t rbuf[HSP_MAX_FRAME + 8], rn;
    uint8_t have_radio;

    MCUSR = 0;
    wdt_disable();
    tick_init();                                  /* the 1 ms wake-up tick (shared with the robot) */
    uart_init();
    hsp_reader_init(&reader);
    sei();
    have_radio = radio_init();
    if (have_radio)
        uart_puts_P(PSTR("# hsp-kit rf controller: SX1278 ok, 433 MHz LoRa SF7 BW250\n"));
    else
        uart_puts_P(PSTR("# hsp-kit rf controller: no SX1278 answered (check wiring)\n"));
    wdt_enable(WDTO_500MS);
    set_sleep_mode(SLEEP_MODE_IDLE);

    for (;;) {
        int16_t c;
        uint8_t budget = 32;                      /* bytes per pass: no input stream starves the watchdog */
        wdt_reset();
        while (budget-- && (c = uart_getc()) >= 0) {
            uint8_t n = hsp_reader_feed(&reader, (uint8_t)c);
            if (n) {
                if (have_radio)
                    enqueue(reader.buf, n);
                else
                    uart_puts_P(PSTR("# no radio: frame dropped\n"));
            }
        }
        switch (radio_poll(rbuf, sizeof rbuf, &rn)) {
        case RADIO_RX: {
            uint8_t id;
            uint16_t seq;
            char type;
            uart_write(rbuf, rn);
            /* the reply we wait for ends the wait (header only: a damaged reply waits out the window) */
            if (ch_state == CH_WAITING && hsp_parse_header(rbuf, rn, &id, &seq, &type) && seq == ch_seq &&
                (id == ch_id || ch_id == HSP_BROADCAST) && (type == 'A' || type == 'N' || type == 'R'))
                ch_state = CH_FREE;
            break;
        }
        case RADIO_TX_DONE:
            if (ch_state == CH_SENDING) {
                ch_state = CH_WAITING;
                ch_until = millis() + (ch_wants_reply ? REPLY_WINDOW_MS : GUARD_MS);
            }
            break;
        default:
            break;
        }
        if (ch_state == CH_WAITING && (int32_t)(millis() - ch_until) >= 0)
            ch_state = CH_FREE;                   /* no reply in the window: the host re-sends */
        if (ch_state == CH_FREE && q_count && !radio_busy()) {
            char type = 0;
            if (!hsp_parse_header(q_buf[q_head], q_len[q_head], &ch_id, &ch_seq, &type))
                ch_seq = 0;
            ch_wants_reply = type != 'X';         /* an unreadable header: wait as for a reply */
            if (radio_send(q_buf[q_head], q_len[q_head]))
                ch_state = CH_SENDING;
            q_head = (uint8_t)((q_head + 1) % QUEUE);
            q_count--;
        }
        /* idle until the next interrupt (UART byte, the 1 ms tick) unless there is work */
        cli();
        if (!uart_rx_pending() && !(have_radio && (RADIO_DIO0_PIN & _BV(RADIO_DIO0_BIT)))) {
            sleep_enable();
            sei();
            sleep_cpu();
            sleep_disable();
        }
        sei();
    }
}
