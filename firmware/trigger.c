/* trigger.c -- flash / shutter pulses and the X-sync interrupt. */
#include "firmware/trigger.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

#include "firmware/control.h"
#include "firmware/pins.h"
#include "firmware/protocol/protocol.h"
#include "firmware/settings.h"

#define TRIG_BIT(b) ((uint8_t)(1u << (b)))

static volatile uint16_t flash_ms_left;
static volatile uint16_t shutter_ms_left;

void trigger_init(void) {
  PINS_TRIG_PORT &= (uint8_t) ~(TRIG_BIT(PINS_FLASH_BIT) | TRIG_BIT(PINS_SHUTTER_BIT));
  PINS_TRIG_DDR |= TRIG_BIT(PINS_FLASH_BIT) | TRIG_BIT(PINS_SHUTTER_BIT);
  PINS_TRIG_DDR &= (uint8_t)~TRIG_BIT(PINS_SYNC_BIT);
  PINS_TRIG_PORT |= TRIG_BIT(PINS_SYNC_BIT);                            /* pull-up: an open contact reads high */
  EICRA = (uint8_t)((EICRA & ~(_BV(ISC01) | _BV(ISC00))) | _BV(ISC00)); /* any edge */
  EIFR = _BV(INTF0);
  EIMSK |= _BV(INT0);
}

void trigger_pulse(uint8_t output, uint16_t duration_ms) {
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    if (output == PROTO_OUTPUT_FLASH) {
      flash_ms_left = duration_ms;
      PINS_TRIG_PORT |= TRIG_BIT(PINS_FLASH_BIT);
    } else if (output == PROTO_OUTPUT_SHUTTER) {
      shutter_ms_left = duration_ms;
      PINS_TRIG_PORT |= TRIG_BIT(PINS_SHUTTER_BIT);
    }
  }
}

void trigger_tick(void) {
  if (flash_ms_left && --flash_ms_left == 0) PINS_TRIG_PORT &= (uint8_t)~TRIG_BIT(PINS_FLASH_BIT);
  if (shutter_ms_left && --shutter_ms_left == 0) {
    PINS_TRIG_PORT &= (uint8_t)~TRIG_BIT(PINS_SHUTTER_BIT);
  }
}

bool trigger_sync_closed(void) {
  const bool high = (PINS_TRIG_PIN & TRIG_BIT(PINS_SYNC_BIT)) != 0;
  return settings.sync_active_low ? !high : high;
}

uint8_t trigger_outputs(void) {
  uint8_t v = 0;
  if (PINS_TRIG_PORT & TRIG_BIT(PINS_FLASH_BIT)) v |= PROTO_OUTPUT_BIT_FLASH;
  if (PINS_TRIG_PORT & TRIG_BIT(PINS_SHUTTER_BIT)) v |= PROTO_OUTPUT_BIT_SHUTTER;
  if (trigger_sync_closed()) v |= PROTO_OUTPUT_BIT_SYNC_CLOSED;
  return v;
}

ISR(INT0_vect) {
  control_sync_isr(trigger_sync_closed());
}
