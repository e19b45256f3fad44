/*
 * leds.h -- the LED channels: up to 64 constant-current drivers behind daisy-chained 74HC595.
 * One-at-a-time is true by construction: the only way to light a channel is leds_load(), which
 * shifts a one-hot pattern through the whole chain. The chain's /OE line is the master switch:
 * leds_blank() (safe from any interrupt, one instruction) turns every channel off at once.
 */
#ifndef M23_FIRMWARE_LEDS_H_
#define M23_FIRMWARE_LEDS_H_

#include <stdbool.h>
#include <stdint.h>

#include "firmware/pins.h"

/** Drives /OE high (dark), clears the chain; first thing after reset. */
void leds_init(void);

/** Shifts a one-hot pattern for channel (or all zeros for PROTO_NO_CHANNEL) into the chain and
 *  latches it; the outputs stay as they are (blanked unless already enabled). */
void leds_load(uint8_t channel);

/** Blanks every channel (drives /OE high). Interrupt-safe single instruction. */
static inline void leds_blank(void) {
  PINS_SR_PORT |= (uint8_t)(1u << PINS_SR_OE_BIT);
}

/** Enables the latched pattern (drives /OE low). Interrupt-safe single instruction. */
static inline void leds_unblank(void) {
  PINS_SR_PORT &= (uint8_t) ~(1u << PINS_SR_OE_BIT);
}

/** True if the outputs are enabled (a channel may be lit). */
static inline bool leds_enabled(void) {
  return (PINS_SR_PORT & (uint8_t)(1u << PINS_SR_OE_BIT)) == 0;
}

/** Blanks, then clears the chain: every channel off. */
void leds_all_off(void);

#endif /* M23_FIRMWARE_LEDS_H_ */
