/* The 1 ms tick both images use (Timer2, CTC), and the reset-time set-up they share. */
#ifndef HSP_TICK_H
#define HSP_TICK_H
#include <stdint.h>

/* Timer2 CTC at 1 kHz (16 MHz / 64 / 250), and INT0/INT1 (unused) on rising edges: sensing them on
 * edges instead of the reset default "low level" changes nothing on the chip, and keeps simavr 1.6
 * from polling a low pin every cycle (its level-trigger emulation runs even with the interrupt
 * masked). Call with interrupts off. */
void tick_init(void);

/* milliseconds since tick_init (wraps after 49 days) */
uint32_t millis(void);

#endif
