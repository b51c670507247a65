/* SX1278 LoRa driver (see sx1278.h). DIO0 is mapped to RxDone while listening and to TxDone while
 * sending (RegDioMapping1 bits 7-6 = 00 / 01), so polling that pin costs no SPI traffic. */
#include <avr/io.h>
#include <util/delay.h>
#include "board.h"
#include "sx1278.h"

static uint8_t present, tx_busy;

static uint8_t spi_xfer(uint8_t v)
{
    uint16_t guard = 0;
    SPDR = v;
    while (!(SPSR & _BV(SPIF)))
        if (++guard == 0)                             /* no SPI clock: never hang the main loop */
            break;
    return SPDR;
}

uint8_t sx_read(uint8_t reg)
{
    uint8_t v;
    RADIO_NSS_PORT &= (uint8_t)~_BV(RADIO_NSS_BIT);
    spi_xfer(reg & 0x7F);
    v = spi_xfer(0x00);
    RADIO_NSS_PORT |= _BV(RADIO_NSS_BIT);
    return v;
}

void sx_write(uint8_t reg, uint8_t v)
{
    RADIO_NSS_PORT &= (uint8_t)~_BV(RADIO_NSS_BIT);
    spi_xfer(reg | 0x80);
    spi_xfer(v);
    RADIO_NSS_PORT |= _BV(RADIO_NSS_BIT);
}

static void listen(void)
{
    sx_write(SX_REG_DIO_MAPPING1, 0x00);               /* DIO0 = RxDone */
    sx_write(SX_REG_FIFO_ADDR_PTR, 0x00);
    sx_write(SX_REG_OP_MODE, SX_LORA | SX_LF | SX_MODE_RX_CONTINUOUS);
}

uint8_t radio_init(void)
{
    uint32_t frf = (uint32_t)(((uint64_t)SX_FREQ_HZ << 19) / 32000000ULL);   /* 0x6C4000 (reset: 0x6C8000, 434 MHz) */

    /* SPI master, mode 0, F_CPU/4; SS (PB2) is an output (motor 3's PWM), so master mode holds */
    DDRB |= _BV(PB3) | _BV(PB5) | _BV(PB2);
    DDRB &= (uint8_t)~_BV(PB4);
    RADIO_NSS_DDR |= _BV(RADIO_NSS_BIT);
    RADIO_NSS_PORT |= _BV(RADIO_NSS_BIT);
    SPCR = _BV(SPE) | _BV(MSTR);

    RADIO_RST_DDR |= _BV(RADIO_RST_BIT);              /* reset: low >= 100 us, then 5 ms */
    RADIO_RST_PORT &= (uint8_t)~_BV(RADIO_RST_BIT);
    _delay_us(150);
    RADIO_RST_PORT |= _BV(RADIO_RST_BIT);
    _delay_ms(6);

    present = sx_read(SX_REG_VERSION) == SX_VERSION;
    if (!present)
        return 0;
    sx_write(SX_REG_OP_MODE, SX_LF | SX_MODE_SLEEP);  /* LongRangeMode changes only in sleep */
    sx_write(SX_REG_OP_MODE, SX_LORA | SX_LF | SX_MODE_SLEEP);
    sx_write(SX_REG_FRF_MSB, (uint8_t)(frf >> 16));
    sx_write(SX_REG_FRF_MID, (uint8_t)(frf >> 8));
    sx_write(SX_REG_FRF_LSB, (uint8_t)frf);
    sx_write(SX_REG_FIFO_TX_BASE, 0x00);
    sx_write(SX_REG_FIFO_RX_BASE, 0x00);
    sx_write(SX_REG_LNA, 0x23);                       /* G1, LNA boost on */
    sx_write(SX_REG_MODEM_CONFIG1, 0x82);             /* BW 250 kHz, CR 4/5, explicit header */
    sx_write(SX_REG_MODEM_CONFIG2, 0x74);             /* SF7, RX payload CRC on */
    sx_write(SX_REG_MODEM_CONFIG3, 0x04);             /* AGC on, no low data rate optimisation */
    sx_write(SX_REG_PREAMBLE_MSB, 0x00);
    sx_write(SX_REG_PREAMBLE_LSB, 0x08);
    sx_write(SX_REG_SYNC_WORD, 0x12);                 /* private network */
    sx_write(SX_REG_PA_CONFIG, 0x8F);                 /* PA_BOOST, +17 dBm */
    sx_write(SX_REG_OCP, 0x2B);                       /* 100 mA */
    sx_write(SX_REG_IRQ_FLAGS_MASK, 0x00);
    sx_write(SX_REG_IRQ_FLAGS, 0xFF);
    sx_write(SX_REG_OP_MODE, SX_LORA | SX_LF | SX_MODE_STDBY);
    listen();
    return 1;
}

uint8_t radio_present(void)
{
    return present;
}

uint8_t radio_busy(void)
{
    return tx_busy;
}

uint8_t radio_send(const uint8_t *p, uint8_t n)
{
    if (!present || tx_busy)
        return 0;
    sx_write(SX_REG_OP_MODE, SX_LORA | SX_LF | SX_MODE_STDBY);
    sx_write(SX_REG_FIFO_ADDR_PTR, 0x00);
    RADIO_NSS_PORT &= (uint8_t)~_BV(RADIO_NSS_BIT);   /* burst write into the FIFO */
    spi_xfer(SX_REG_FIFO | 0x80);
    {
        uint8_t i;
        for (i = 0; i < n; i++)
            spi_xfer(p[i]);
    }
    RADIO_NSS_PORT |= _BV(RADIO_NSS_BIT);
    sx_write(SX_REG_PAYLOAD_LENGTH, n);
    sx_write(SX_REG_IRQ_FLAGS, 0xFF);
    sx_write(SX_REG_DIO_MAPPING1, 0x40);               /* DIO0 = TxDone */
    sx_write(SX_REG_OP_MODE, SX_LORA | SX_LF | SX_MODE_TX);
    tx_busy = 1;
    return 1;
}

uint8_t radio_poll(uint8_t *buf, uint8_t cap, uint8_t *n)
{
    uint8_t flags, len, i;
    *n = 0;
    if (!present || !(RADIO_DIO0_PIN & _BV(RADIO_DIO0_BIT)))
        return RADIO_NONE;
    flags = sx_read(SX_REG_IRQ_FLAGS);
    sx_write(SX_REG_IRQ_FLAGS, flags);                 /* clear what we saw */
    if (tx_busy) {
        if (!(flags & SX_IRQ_TX_DONE))
            return RADIO_NONE;
        tx_busy = 0;
        listen();
        return RADIO_TX_DONE;
    }
    if (!(flags & SX_IRQ_RX_DONE))
        return RADIO_NONE;
    if (flags & SX_IRQ_PAYLOAD_CRC_ERROR)
        return RADIO_RX_BAD;
    len = sx_read(SX_REG_RX_NB_BYTES);
    sx_write(SX_REG_FIFO_ADDR_PTR, sx_read(SX_REG_FIFO_RX_CURRENT));
    RADIO_NSS_PORT &= (uint8_t)~_BV(RADIO_NSS_BIT);   /* burst read out of the FIFO */
    spi_xfer(SX_REG_FIFO & 0x7F);
    for (i = 0; i < len; i++) {
        uint8_t c = spi_xfer(0x00);
        if (i < cap)
            buf[i] = c;
    }
    RADIO_NSS_PORT |= _BV(RADIO_NSS_BIT);
    *n = len < cap ? len : cap;
    return RADIO_RX;
}
