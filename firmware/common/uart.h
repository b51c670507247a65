/* Interrupt-driven UART0 with receive and transmit rings (ATmega328P). */
#ifndef HSP_UART_H
#define HSP_UART_H
#include <stdint.h>

void uart_init(void);                                   /* UART_BAUD, 8N1, U2X */
int16_t uart_getc(void);                                /* -1 when nothing arrived */
uint8_t uart_rx_pending(void);
void uart_putc(uint8_t c);                              /* waits while the transmit ring is full */
void uart_write(const uint8_t *p, uint8_t n);
void uart_puts_P(const char *progmem_s);
uint8_t uart_rx_overflows(void);

#endif
