/* leds.c -- bit-banged 74HC595 chain (about 60 us for 64 bits at 16 MHz). */
#include "firmware/leds.h"

#include <avr/io.h>

#include "firmware/protocol/protocol.h"

#define SR_BIT(b) ((uint8_t)(1u << (b)))

void leds_init(void) {
  /* /OE first: drive it high before making it an output so it never glitches low. */
  PINS_SR_PORT |= SR_BIT(PINS_SR_OE_BIT);
  PINS_SR_DDR |= SR_BIT(PINS_SR_OE_BIT);
  PINS_SR_PORT &= (uint8_t) ~(SR_BIT(PINS_SR_DATA_BIT) | SR_BIT(PINS_SR_CLOCK_BIT) | SR_BIT(PINS_SR_LATCH_BIT) |
                              SR_BIT(PINS_SR_CLR_BIT));
  PINS_SR_DDR |=
      SR_BIT(PINS_SR_DATA_BIT) | SR_BIT(PINS_SR_CLOCK_BIT) | SR_BIT(PINS_SR_LATCH_BIT) | SR_BIT(PINS_SR_CLR_BIT);
  /* /SRCLR was driven low above: the shift stages are clear. Release it and latch the zeros. */
  PINS_SR_PORT |= SR_BIT(PINS_SR_CLR_BIT);
  leds_load(PROTO_NO_CHANNEL);
}

void leds_load(uint8_t channel) {
  /* Channel 63 first: after 64 clocks it sits in QH of the last register. Each pin changes with
   * its own sbi/cbi so that data is stable before the clock edge. */
  for (int8_t bit = PINS_CHAIN_BITS - 1; bit >= 0; --bit) {
    if ((uint8_t)bit == channel) {
      PINS_SR_PORT |= SR_BIT(PINS_SR_DATA_BIT);
    } else {
      PINS_SR_PORT &= (uint8_t)~SR_BIT(PINS_SR_DATA_BIT);
    }
    PINS_SR_PORT |= SR_BIT(PINS_SR_CLOCK_BIT);
    PINS_SR_PORT &= (uint8_t)~SR_BIT(PINS_SR_CLOCK_BIT);
  }
  PINS_SR_PORT &= (uint8_t)~SR_BIT(PINS_SR_DATA_BIT);
  PINS_SR_PORT |= SR_BIT(PINS_SR_LATCH_BIT);
  PINS_SR_PORT &= (uint8_t)~SR_BIT(PINS_SR_LATCH_BIT);
}

void leds_all_off(void) {
  leds_blank();
  leds_load(PROTO_NO_CHANNEL);
}
