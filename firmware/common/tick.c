/* The 1 ms tick of both images (see tick.h). */
#include <avr/interrupt.h>
#include <avr/io.h>
#include "tick.h"

static volatile uint32_t ms_now;

ISR(TIMER2_COMPA_vect)
{
    ms_now++;
}

void tick_init(void)
{
    EICRA = _BV(ISC01) | _BV(ISC00) | _BV(ISC11) | _BV(ISC10);
    TCCR2A = _BV(WGM21);                           /* CTC, /64, 250: 1 kHz */
    TCCR2B = _BV(CS22);
    OCR2A = 249;
    TIMSK2 = _BV(OCIE2A);
}

uint32_t millis(void)
{
    uint32_t t;
    uint8_t s = SREG;
    cli();
    t = ms_now;
    SREG = s;
    return t;
}
