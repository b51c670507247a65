/* Interrupt-driven UART0: 128-byte receive ring (filled by USART_RX_vect), 128-byte transmit ring
 * (drained by USART_UDRE_vect). At 57600 baud and 16 MHz, U2X gives UBRR 34 (57143 baud, -0.8 %). */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/pgmspace.h>
#include "board.h"
#include "uart.h"

#define RING 128                                /* power of two */
static volatile uint8_t rx_buf[RING], tx_buf[RING];
static volatile uint8_t rx_head, rx_tail, tx_head, tx_tail, rx_over;

void uart_init(void)
{
    uint16_t ubrr = (uint16_t)((F_CPU + UART_BAUD * 4UL) / (UART_BAUD * 8UL) - 1UL);
    UBRR0H = (uint8_t)(ubrr >> 8);
    UBRR0L = (uint8_t)ubrr;
    UCSR0A = _BV(U2X0);
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
    UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
}

ISR(USART_RX_vect)
{
    uint8_t c = UDR0;
    uint8_t next = (uint8_t)((rx_head + 1) & (RING - 1));
    if (next == rx_tail) {
        rx_over++;                               /* ring full: the byte is lost (a frame will fail its CRC) */
        return;
    }
    rx_buf[rx_head] = c;
    rx_head = next;
}

ISR(USART_UDRE_vect)
{
    if (tx_head == tx_tail) {
        UCSR0B &= (uint8_t)~_BV(UDRIE0);
        return;
    }
    UDR0 = tx_buf[tx_tail];
    tx_tail = (uint8_t)((tx_tail + 1) & (RING - 1));
}

int16_t uart_getc(void)
{
    uint8_t c;
    if (rx_head == rx_tail)
        return -1;
    c = rx_buf[rx_tail];
    rx_tail = (uint8_t)((rx_tail + 1) & (RING - 1));
    return c;
}

uint8_t uart_rx_pending(void)
{
    return rx_head != rx_tail;
}

uint8_t uart_rx_overflows(void)
{
    return rx_over;
}

void uart_putc(uint8_t c)
{
    uint8_t next = (uint8_t)((tx_head + 1) & (RING - 1));
    while (next == tx_tail)
        ;                                        /* the UDRE interrupt makes room */
    tx_buf[tx_head] = c;
    tx_head = next;
    UCSR0B |= _BV(UDRIE0);
}

void uart_write(const uint8_t *p, uint8_t n)
{
    while (n--)
        uart_putc(*p++);
}

void uart_puts_P(const char *s)
{
    char c;
    while ((c = (char)pgm_read_byte(s++)))
        uart_putc((uint8_t)c);
}
