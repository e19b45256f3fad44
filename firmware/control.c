/* control.c -- the light state machine. */
#include "firmware/control.h"

#include <util/atomic.h>

#include "firmware/leds.h"
#include "firmware/report.h"
#include "firmware/safety.h"
#include "firmware/serial.h"
#include "firmware/settings.h"
#include "firmware/stage.h"
#include "firmware/trigger.h"

#define SYNC_EDGE_CLOSED 0x01u
#define SYNC_EDGE_OPENED 0x02u

static volatile uint8_t state = PROTO_STATE_IDLE;
static volatile uint8_t channel = PROTO_NO_CHANNEL; /* lit (LIT) or armed (ARMED, SYNC_LIT) */
static volatile uint8_t sync_edges;
static uint8_t last_channel = PROTO_NO_CHANNEL;
static uint32_t last_on_time_ms;
static uint32_t total_on_time_ms;
static uint16_t faults;

static uint8_t lit_channel(void) {
  const uint8_t s = state;
  return s == PROTO_STATE_LIT || s == PROTO_STATE_SYNC_LIT ? channel : PROTO_NO_CHANNEL;
}

/* Blanks and books the lighting that is ending, if any. */
static void end_lighting(void) {
  leds_blank();
  const uint8_t lit = lit_channel();
  if (lit != PROTO_NO_CHANNEL) {
    safety_thermal_update(lit, true);
    last_on_time_ms = safety_on_time_ms();
    total_on_time_ms += last_on_time_ms;
    last_channel = lit;
  }
  safety_set_armed(false);
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    state = PROTO_STATE_IDLE;
    channel = PROTO_NO_CHANNEL;
    sync_edges = 0;
  }
}

void control_init(void) {
  leds_all_off();
  end_lighting();
}

void control_all_off(void) {
  end_lighting();
  leds_load(PROTO_NO_CHANNEL);
}

proto_error_t control_set_led(uint8_t ch) {
  /* Already lit: nothing changes, in particular the on-time keeps counting (a host cannot defeat
   * the maximum on-time by repeating SET_LED). */
  if (state == PROTO_STATE_LIT && channel == ch && leds_enabled()) return PROTO_OK;
  if (stage_moving()) return PROTO_ERR_INTERLOCK; /* no exposure while the object turns */
  /* Book the time up to now (lit or dark) before judging; a refused command changes nothing. */
  safety_thermal_update(lit_channel(), true);
  if (!safety_thermal_ok(ch)) return PROTO_ERR_TOO_HOT;
  end_lighting();
  leds_load(ch);
  ATOMIC_BLOCK(ATOMIC_FORCEON) {
    /* An all-off byte or a safety cut that arrived while we were shifting supersedes this
     * command: the outputs stay blanked and control_poll / commands_poll finish the job. */
    if (serial_rt_pending() == 0 && safety_cuts_pending() == 0) {
      safety_start_on_time();
      channel = ch;
      state = PROTO_STATE_LIT;
      leds_unblank();
    }
  }
  return PROTO_OK;
}

proto_error_t control_arm(uint8_t ch) {
  if (state == PROTO_STATE_ARMED && channel == ch) return PROTO_OK;
  if (trigger_sync_closed()) return PROTO_ERR_BUSY;
  if (stage_moving()) return PROTO_ERR_INTERLOCK;
  /* The sync edge comes later, in an interrupt: up to 8 ms of dark time before it may be booked
   * as lit by the next update, which errs on the safe side. */
  safety_thermal_update(lit_channel(), true);
  if (!safety_thermal_ok(ch)) return PROTO_ERR_TOO_HOT;
  end_lighting();
  leds_load(ch); /* latched behind /OE: the sync interrupt only has to unblank */
  ATOMIC_BLOCK(ATOMIC_FORCEON) {
    channel = ch;
    state = PROTO_STATE_ARMED;
    safety_set_armed(true);
  }
  return PROTO_OK;
}

void control_sync_isr(bool closed) {
  if (closed && state == PROTO_STATE_ARMED) {
    if (serial_rt_pending() == 0 && safety_cuts_pending() == 0) {
      safety_start_on_time();
      leds_unblank();
      state = PROTO_STATE_SYNC_LIT;
      sync_edges |= SYNC_EDGE_CLOSED;
    }
  } else if (!closed && state == PROTO_STATE_SYNC_LIT) {
    leds_blank();
    sync_edges |= SYNC_EDGE_OPENED;
  }
}

static void send_safety_event(uint8_t reason, uint8_t ch, uint32_t on_time_ms) {
  const proto_safety_event_t e = {reason, ch, on_time_ms};
  uint8_t payload[PROTO_SAFETY_EVENT_SIZE];
  report_event(PROTO_EVENT_SAFETY_OFF, payload, (uint8_t)proto_encode_safety_event(&e, payload));
}

static void send_sync_event(uint8_t closed, uint8_t ch, uint32_t on_time_ms) {
  const proto_sync_event_t e = {closed, ch, on_time_ms};
  uint8_t payload[PROTO_SYNC_EVENT_SIZE];
  report_event(PROTO_EVENT_SYNC, payload, (uint8_t)proto_encode_sync_event(&e, payload));
}

void control_poll(void) {
  const uint8_t cuts = safety_take_cuts();
  if (cuts) {
    const uint8_t ch = channel;
    const uint32_t on_ms = safety_on_time_ms();
    control_all_off();
    if (cuts & SAFETY_CUT_MAX_ON) {
      control_raise_fault(PROTO_FAULT_MAX_ON_TIME);
      send_safety_event(PROTO_CUT_MAX_ON_TIME, ch, on_ms);
    }
    if (cuts & SAFETY_CUT_COMMS) {
      control_raise_fault(PROTO_FAULT_COMMS_TIMEOUT);
      send_safety_event(PROTO_CUT_COMMS_TIMEOUT, ch, on_ms);
    }
  }

  uint8_t edges;
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    edges = sync_edges;
    sync_edges = 0;
  }
  if (edges & SYNC_EDGE_CLOSED) send_sync_event(1, channel, 0);
  if (edges & SYNC_EDGE_OPENED) {
    const uint8_t ch = channel;
    control_all_off(); /* books the on-time */
    send_sync_event(0, ch, last_on_time_ms);
  }

  const uint8_t lit = lit_channel();
  if (safety_thermal_update(lit, false)) {
    const uint32_t on_ms = safety_on_time_ms();
    control_all_off();
    control_raise_fault(PROTO_FAULT_THERMAL);
    send_safety_event(PROTO_CUT_THERMAL, lit, on_ms);
  }
}

void control_settings_changed(void) {
  const uint8_t ch = channel;
  if (ch != PROTO_NO_CHANNEL && ch >= settings.channel_count) control_all_off();
}

void control_raise_fault(uint16_t f) {
  faults |= f;
}
void control_clear_faults(void) {
  faults = 0;
}

void control_fill_status(proto_status_t* s) {
  const uint8_t st = state;
  s->state = st;
  s->channel = lit_channel();
  s->armed_channel = st == PROTO_STATE_ARMED || st == PROTO_STATE_SYNC_LIT ? channel : PROTO_NO_CHANNEL;
  s->on_time_ms = s->channel != PROTO_NO_CHANNEL ? safety_on_time_ms() : 0;
  s->last_on_time_ms = last_on_time_ms;
  s->total_on_time_ms = total_on_time_ms + s->on_time_ms;
  s->faults = faults;
  const uint8_t heat_ch = s->channel != PROTO_NO_CHANNEL ? s->channel : last_channel;
  s->heat_permille = heat_ch != PROTO_NO_CHANNEL ? safety_heat_permille(heat_ch) : 0;
  s->hottest_channel = safety_hottest(&s->hottest_permille);
}

bool control_dark(void) {
  return state == PROTO_STATE_IDLE;
}

bool control_idle(void) {
  return safety_cuts_pending() == 0 && sync_edges == 0;
}
