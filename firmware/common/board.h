/* Pin map of the hsp-kit boards (ATmega328P, 16 MHz external crystal). docs/firmware.md draws it.
 *
 * Robot: four DC motors (N20 with hall encoders) on omni wheels, each driven through one H-bridge
 * channel as PWM + DIR (TB6612FNG: PWMx = PWM, INx1 = DIR, INx2 = DIR inverted, STBY high), and the
 * encoders' channel A on PORTC (pin-change interrupts). Motor order: 0 front-left, 1 front-right,
 * 2 rear-left, 3 rear-right.
 *
 *   motor   PWM pin (timer)      DIR pin   encoder A
 *   0 FL    PD6 OC0A (Timer0)    PD4       PC0 PCINT8
 *   1 FR    PD5 OC0B (Timer0)    PD7       PC1 PCINT9
 *   2 RL    PB1 OC1A (Timer1)    PB0       PC2 PCINT10
 *   3 RR    PB2 OC1B (Timer1)    PD3       PC3 PCINT11
 *
 * SX1278 (Ra-02) on SPI: SCK PB5, MISO PB4, MOSI PB3, NSS PC4, RESET PC5, DIO0 PD2. UART PD0/PD1.
 * Timer2 makes the 1 ms tick. Both boards share this map (the RF controller uses only UART + SX1278).
 */
#ifndef HSP_BOARD_H
#define HSP_BOARD_H

#include <avr/io.h>

#define N_MOTORS 4

/* SX1278 */
#define RADIO_NSS_PORT   PORTC
#define RADIO_NSS_DDR    DDRC
#define RADIO_NSS_BIT    PC4
#define RADIO_RST_PORT   PORTC
#define RADIO_RST_DDR    DDRC
#define RADIO_RST_BIT    PC5
#define RADIO_DIO0_PIN   PIND
#define RADIO_DIO0_BIT   PD2

/* encoders: channel A of motor i on PCi */
#define ENC_PIN          PINC
#define ENC_PORT         PORTC
#define ENC_DDR          DDRC
#define ENC_MASK         0x0F

#ifndef UART_BAUD
#define UART_BAUD 57600UL
#endif

#endif
