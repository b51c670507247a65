/* hsp-kit RF controller firmware (ATmega328P, 16 MHz): the USB serial <-> radio bridge of the
 * paper's Section 4.2. The host (hsp_lib.robot.link.RobotLink) talks 57600 8N1 to the board's USB serial
 * chip; every complete frame line it sends (cut by the shared frame reader, so stray bytes and
 * over-long lines never go on air) becomes one LoRa packet, and every LoRa packet received is
 * written back to the host unchanged. The controller does not check CRCs or ids: the robot answers
 * a damaged frame with N C, and the host ignores damaged replies, so both ends see the real link.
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

#define QUEUE 2                                   /* frames waiting for the transmitter */

static uint8_t q_buf[QUEUE][HSP_MAX_FRAME], q_len[QUEUE], q_head, q_count;
static hsp_reader_t reader;

static void enqueue(const uint8_t *p, uint8_t n)
{
    uint8_t slot, i;
    if (q_count == QUEUE) {                       /* full: the oldest is stale (the host re-sends) */
        q_head = (uint8_t)((q_head + 1) % QUEUE);
        q_count--;
    }
    slot = (uint8_t)((q_head + q_count) % QUEUE);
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
        case RADIO_RX:
            uart_write(rbuf, rn);
            break;
        default:
            break;
        }
        if (q_count && !radio_busy()) {
            radio_send(q_buf[q_head], q_len[q_head]);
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
