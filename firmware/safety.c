/* safety.c -- watchdog, 1 kHz tick (max on-time, comms watchdog), thermal budget. */
#include "firmware/safety.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/wdt.h>
#include <util/atomic.h>

#include "firmware/leds.h"
#include "firmware/protocol/protocol.h"
#include "firmware/settings.h"
#include "firmware/stage.h"
#include "firmware/trigger.h"

static volatile uint32_t uptime_ms;
static volatile uint32_t on_time_ms;
static volatile uint16_t silence_ms;
static volatile uint8_t armed;
static volatile uint8_t cuts;

/* Heat per channel in microseconds-of-light: +1000 per lit ms, -duty_permille per ms always,
 * so the steady state allows exactly duty_permille/1000 on-time; the cap is the capacity. */
static uint32_t heat[PROTO_MAX_CHANNELS];
static uint32_t thermal_last_ms;

/* Runs before main, with interrupts off: a watchdog reset leaves the watchdog running at its
 * shortest period, so it must be stopped before the C runtime spends time on .data/.bss. */
static uint8_t saved_mcusr __attribute__((section(".noinit")));
void safety_early(void) __attribute__((naked, used, section(".init3")));
void safety_early(void) {
  saved_mcusr = MCUSR;
  MCUSR = 0;
  wdt_disable();
}

uint8_t safety_reset_cause(void) {
  return saved_mcusr;
}

void safety_init(void) {
  /* Timer1, CTC on OCR1A, prescaler 8: 16 MHz / 8 / 2000 = 1 kHz exactly. */
  TCCR1A = 0;
  TCCR1B = _BV(WGM12) | _BV(CS11);
  OCR1A = (uint16_t)(F_CPU / 8ul / 1000ul - 1ul);
  TIMSK1 = _BV(OCIE1A);
  wdt_enable(WDTO_120MS);
}

void safety_feed(void) {
  wdt_reset();
}

ISR(TIMER1_COMPA_vect) {
  ++uptime_ms;
  if (silence_ms != 0xFFFFu) ++silence_ms;
  if (leds_enabled()) {
    if (++on_time_ms >= settings.max_on_ms) {
      leds_blank();
      cuts |= SAFETY_CUT_MAX_ON;
    }
  }
  /* "Silent longer than the timeout": the count starts at the first tick after the frame, so
   * '>' cuts between timeout and timeout + 1 ms of silence, never before. */
  if (silence_ms > settings.comms_timeout_ms) {
    if (leds_enabled() || armed) {
      leds_blank();
      armed = 0;
      cuts |= SAFETY_CUT_COMMS;
    }
    stage_halt(PROTO_STAGE_RESULT_COMMS_TIMEOUT); /* nothing if the stage is at rest */
  }
  trigger_tick();
}

uint32_t safety_uptime_ms(void) {
  uint32_t v;
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    v = uptime_ms;
  }
  return v;
}

void safety_host_alive(void) {
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    silence_ms = 0;
  }
}

void safety_set_armed(bool on) {
  armed = on ? 1 : 0;
}

void safety_start_on_time(void) {
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    on_time_ms = 0;
  }
}

uint32_t safety_on_time_ms(void) {
  uint32_t v;
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    v = on_time_ms;
  }
  return v;
}

uint8_t safety_take_cuts(void) {
  uint8_t v;
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    v = cuts;
    cuts = 0;
  }
  return v;
}

uint8_t safety_cuts_pending(void) {
  return cuts;
}

static uint32_t capacity_heat(void) {
  return settings.thermal_capacity_ms * 1000ul;
}

bool safety_thermal_update(uint8_t lit_channel, bool force) {
  const uint32_t now = safety_uptime_ms();
  const uint32_t elapsed = now - thermal_last_ms;
  if (elapsed < 8 && lit_channel == PROTO_NO_CHANNEL && !force) return false; /* batch cooling */
  thermal_last_ms = now;
  const uint32_t cool = elapsed * settings.duty_permille;
  const uint32_t cap = capacity_heat();
  for (uint8_t ch = 0; ch < PROTO_MAX_CHANNELS; ++ch) {
    heat[ch] = heat[ch] > cool ? heat[ch] - cool : 0;
  }
  if (lit_channel >= PROTO_MAX_CHANNELS) return false;
  const uint32_t add = elapsed * 1000ul;
  heat[lit_channel] = heat[lit_channel] + add < cap ? heat[lit_channel] + add : cap;
  return heat[lit_channel] >= cap;
}

uint16_t safety_heat_permille(uint8_t channel) {
  if (channel >= PROTO_MAX_CHANNELS) return 0;
  const uint32_t cap = capacity_heat();
  const uint32_t h = heat[channel] < cap ? heat[channel] : cap;
  /* h / cap * 1000 without overflow: cap >= 10000, so (cap / 1000) >= 10. */
  return (uint16_t)(h / (cap / 1000ul));
}

bool safety_thermal_ok(uint8_t channel) {
  return safety_heat_permille(channel) < PROTO_THERMAL_RELIGHT_PERMILLE;
}

uint8_t safety_hottest(uint16_t* permille) {
  uint8_t best = 0;
  for (uint8_t ch = 1; ch < PROTO_MAX_CHANNELS; ++ch) {
    if (heat[ch] > heat[best]) best = ch;
  }
  *permille = safety_heat_permille(best);
  return best;
}
