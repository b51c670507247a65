/* SX1276/77/78 (Semtech datasheet rev. 7, "LoRa mode register map", section 6.4) in LoRa mode at
 * 433 MHz, on the ATmega328P's SPI (mode 0, MSB first, F_CPU/4). Explicit header, CRC on,
 * SF7 / BW 250 kHz / CR 4/5, sync word 0x12, preamble 8, PA_BOOST +17 dBm (Ra-02 modules).
 * BW 250 kHz rather than the common 125 kHz: a status round trip (14-byte query, 56-byte reply
 * in protocol version 2) then spends 77 ms on air instead of 154 ms (about 0.11 s end to end in the
 * two-chip simulation), well inside the host link's 0.25 s reply timeout, and a shared channel
 * polled among several robots gives each twice the commands (docs/protocol.md); the arena is a few
 * metres, so the 3 dB of sensitivity given up do not matter.
 * One packet carries one protocol frame line. Non-blocking: radio_poll() reports a received
 * packet or a finished transmission; after a transmission the radio listens again. */
#ifndef HSP_SX1278_H
#define HSP_SX1278_H
#include <stdint.h>

/* registers (LoRa mode) */
#define SX_REG_FIFO              0x00
#define SX_REG_OP_MODE           0x01
#define SX_REG_FRF_MSB           0x06
#define SX_REG_FRF_MID           0x07
#define SX_REG_FRF_LSB           0x08
#define SX_REG_PA_CONFIG         0x09
#define SX_REG_OCP               0x0B
#define SX_REG_LNA               0x0C
#define SX_REG_FIFO_ADDR_PTR     0x0D
#define SX_REG_FIFO_TX_BASE      0x0E
#define SX_REG_FIFO_RX_BASE      0x0F
#define SX_REG_FIFO_RX_CURRENT   0x10
#define SX_REG_IRQ_FLAGS_MASK    0x11
#define SX_REG_IRQ_FLAGS         0x12
#define SX_REG_RX_NB_BYTES       0x13
#define SX_REG_PKT_RSSI          0x1A
#define SX_REG_MODEM_CONFIG1     0x1D
#define SX_REG_MODEM_CONFIG2     0x1E
#define SX_REG_PREAMBLE_MSB      0x20
#define SX_REG_PREAMBLE_LSB      0x21
#define SX_REG_PAYLOAD_LENGTH    0x22
#define SX_REG_MODEM_CONFIG3     0x26
#define SX_REG_SYNC_WORD         0x39
#define SX_REG_DIO_MAPPING1      0x40
#define SX_REG_VERSION           0x42
#define SX_REG_PA_DAC            0x4D

/* RegOpMode: LongRangeMode (bit 7), LowFrequencyModeOn (bit 3, the 433 MHz band), Mode (bits 2-0) */
#define SX_LORA                  0x80
#define SX_LF                    0x08
#define SX_MODE_SLEEP            0x00
#define SX_MODE_STDBY            0x01
#define SX_MODE_TX               0x03
#define SX_MODE_RX_CONTINUOUS    0x05

/* RegIrqFlags */
#define SX_IRQ_RX_DONE           0x40
#define SX_IRQ_PAYLOAD_CRC_ERROR 0x20
#define SX_IRQ_TX_DONE           0x08

#define SX_VERSION               0x12
#define SX_FREQ_HZ               433000000UL

enum { RADIO_NONE = 0, RADIO_RX = 1, RADIO_TX_DONE = 2, RADIO_RX_BAD = 3 };

uint8_t radio_init(void);                             /* 1 when an SX127x answers RegVersion 0x12 */
uint8_t radio_present(void);
uint8_t radio_busy(void);                             /* a transmission is in progress */
uint8_t radio_send(const uint8_t *p, uint8_t n);      /* 0 if busy or absent */
/* RADIO_RX: *n bytes in buf (up to cap); RADIO_TX_DONE; RADIO_RX_BAD (payload CRC error); RADIO_NONE */
uint8_t radio_poll(uint8_t *buf, uint8_t cap, uint8_t *n);
uint8_t sx_read(uint8_t reg);
void sx_write(uint8_t reg, uint8_t v);

#endif
