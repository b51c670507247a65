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
 * Timer2 makes the 1 ms tick (tick.c, both images). Both boards share this map (the RF controller
 * uses only UART + SX1278). The simavr harness (sim/hsp_sim.c) reads the same pins and registers.
 */
#ifndef HSP_BOARD_H
#define HSP_BOARD_H

#include <avr/io.h>

#define N_MOTORS 4

/* motors: PWM pin (an output compare of Timer0 or Timer1, fast PWM 8 bit) and DIR pin (low = wheel
 * forward); the PWM register and its COM bit of each motor are named too */
#define M0_PWM_PORT      PORTD             /* front-left: OC0A */
#define M0_PWM_DDR       DDRD
#define M0_PWM_BIT       PD6
#define M0_OCR           OCR0A
#define M0_TCCRA         TCCR0A
#define M0_COM           COM0A1
#define M0_DIR_PORT      PORTD
#define M0_DIR_DDR       DDRD
#define M0_DIR_BIT       PD4

#define M1_PWM_PORT      PORTD             /* front-right: OC0B */
#define M1_PWM_DDR       DDRD
#define M1_PWM_BIT       PD5
#define M1_OCR           OCR0B
#define M1_TCCRA         TCCR0A
#define M1_COM           COM0B1
#define M1_DIR_PORT      PORTD
#define M1_DIR_DDR       DDRD
#define M1_DIR_BIT       PD7

#define M2_PWM_PORT      PORTB             /* rear-left: OC1A */
#define M2_PWM_DDR       DDRB
#define M2_PWM_BIT       PB1
#define M2_OCR           OCR1AL
#define M2_TCCRA         TCCR1A
#define M2_COM           COM1A1
#define M2_DIR_PORT      PORTB
#define M2_DIR_DDR       DDRB
#define M2_DIR_BIT       PB0

#define M3_PWM_PORT      PORTB             /* rear-right: OC1B */
#define M3_PWM_DDR       DDRB
#define M3_PWM_BIT       PB2
#define M3_OCR           OCR1BL
#define M3_TCCRA         TCCR1A
#define M3_COM           COM1B1
#define M3_DIR_PORT      PORTD
#define M3_DIR_DDR       DDRD
#define M3_DIR_BIT       PD3

/* SX1278 */
#define RADIO_NSS_PORT   PORTC
#define RADIO_NSS_DDR    DDRC
#define RADIO_NSS_BIT    PC4
#define RADIO_RST_PORT   PORTC
#define RADIO_RST_DDR    DDRC
#define RADIO_RST_BIT    PC5
#define RADIO_DIO0_PIN   PIND
#define RADIO_DIO0_BIT   PD2

/* encoders: channel A of motor i on PCi (PCINT8 + i, pin-change interrupt group 1) */
#define ENC_PIN          PINC
#define ENC_PORT         PORTC
#define ENC_DDR          DDRC
#define ENC_MASK         0x0F
#define ENC_PCMSK        PCMSK1
#define ENC_PCIE         PCIE1

#ifndef UART_BAUD
#define UART_BAUD 57600UL
#endif

#endif
