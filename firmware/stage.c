/* stage.c -- the turntable's stepper: Timer2 trapezoid, homing, the stop on faults. */
#include "firmware/stage.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

#include "firmware/control.h"
#include "firmware/pins.h"
#include "firmware/report.h"
#include "firmware/safety.h"
#include "firmware/settings.h"

#define STAGE_BIT(b) ((uint8_t)(1u << (b)))
/* One step in the Q24 phase accumulator. */
#define STAGE_ONE (1ul << 24)

enum { MODE_IDLE = 0, MODE_MOVE, MODE_HOME_BACKOFF, MODE_HOME_SEEK };

static volatile uint8_t mode = MODE_IDLE;
static volatile int32_t position;
static volatile uint8_t homed;
static volatile uint8_t result = PROTO_STAGE_RESULT_NONE;
static volatile uint8_t result_pending; /* a motion ended: stage_poll reports it */
static int32_t target;
static uint32_t home_started_ms;

/* Interrupt state. */
static uint32_t speed;     /* Q24 steps per tick */
static uint32_t cruise;    /* Q24 */
static uint32_t accel;     /* Q24 per tick */
static uint32_t creep;     /* Q24: the slowest speed of a deceleration */
static uint32_t phase;     /* Q24 */
static int32_t remaining;  /* steps left of a move; of a homing seek: steps before giving up */
static int32_t ramp_steps; /* steps taken while accelerating */
static int8_t direction;   /* +1 or -1 */
static uint8_t decelerating;
static uint8_t step_high;

static bool switch_closed(void) {
  return (PINS_STAGE_PIN & STAGE_BIT(PINS_STAGE_HOME_BIT)) == 0;
}

static void motor_enable(bool on) {
  if (on) {
    PINS_STAGE_PORT &= (uint8_t)~STAGE_BIT(PINS_STAGE_ENABLE_BIT);
  } else {
    PINS_STAGE_PORT |= STAGE_BIT(PINS_STAGE_ENABLE_BIT);
  }
}

static void set_direction(int8_t dir) {
  direction = dir;
  if (dir > 0) {
    PINS_STAGE_PORT |= STAGE_BIT(PINS_STAGE_DIR_BIT);
  } else {
    PINS_STAGE_PORT &= (uint8_t)~STAGE_BIT(PINS_STAGE_DIR_BIT);
  }
}

static void timer_stop(void) {
  TIMSK2 = 0;
  TCCR2B = 0;
}

/* Speeds in steps/s to Q24 steps per 10 kHz tick: 2^24 / 10^4 = 1677.72. */
static uint32_t speed_q24(uint16_t sps) {
  return (uint32_t)sps * 1678ul;
}

/* Starts the ramp from rest in `dir` towards `cruise_sps`; interrupts off. */
static void start_ramp(int8_t dir, uint16_t cruise_sps) {
  set_direction(dir);
  cruise = speed_q24(cruise_sps);
  /* steps/s^2 to Q24 per tick^2: 2^24 / 10^8 = 0.16777 = 10995 / 2^16. */
  accel = (uint32_t)(((uint32_t)settings.stage_accel_sps2 * 10995ul) >> 16);
  if (accel == 0) accel = 1;
  /* A deceleration ends no slower than the speed one step of acceleration reaches, sqrt(2 a), so
   * that the last steps of a move do not crawl. */
  const uint32_t two_a = 2ul * settings.stage_accel_sps2;
  uint16_t root = 1;
  while ((uint32_t)(root + 1) * (root + 1) <= two_a) ++root;
  creep = speed_q24(root);
  speed = 0;
  phase = 0;
  ramp_steps = 0;
  decelerating = 0;
}

static void finish(uint8_t why) {
  timer_stop();
  PINS_STAGE_PORT &= (uint8_t)~STAGE_BIT(PINS_STAGE_STEP_BIT);
  step_high = 0;
  speed = 0;
  mode = MODE_IDLE;
  result = why;
  result_pending = 1;
}

void stage_init(void) {
  PINS_STAGE_PORT |= STAGE_BIT(PINS_STAGE_ENABLE_BIT); /* /ENABLE high before it becomes an output */
  PINS_STAGE_PORT &= (uint8_t) ~(STAGE_BIT(PINS_STAGE_STEP_BIT) | STAGE_BIT(PINS_STAGE_DIR_BIT));
  PINS_STAGE_DDR |= STAGE_BIT(PINS_STAGE_STEP_BIT) | STAGE_BIT(PINS_STAGE_DIR_BIT) | STAGE_BIT(PINS_STAGE_ENABLE_BIT);
  PINS_STAGE_DDR &= (uint8_t)~STAGE_BIT(PINS_STAGE_HOME_BIT);
  PINS_STAGE_PORT |= STAGE_BIT(PINS_STAGE_HOME_BIT); /* pull-up: an open switch reads high */
  timer_stop();
  TCCR2A = _BV(WGM21); /* CTC on OCR2A */
  OCR2A = (uint8_t)(F_CPU / 8ul / PROTO_STAGE_TICK_HZ - 1ul);
}

static void timer_start(void) {
  TCNT2 = 0;
  TIFR2 = _BV(OCF2A);
  TIMSK2 = _BV(OCIE2A);
  TCCR2B = _BV(CS21); /* prescaler 8: 16 MHz / 8 / 200 = 10 kHz */
}

static proto_error_t may_start(void) {
  if (mode != MODE_IDLE) return PROTO_ERR_BUSY;
  if (!control_dark()) return PROTO_ERR_INTERLOCK;
  return PROTO_OK;
}

proto_error_t stage_home(void) {
  const proto_error_t e = may_start();
  if (e != PROTO_OK) return e;
  ATOMIC_BLOCK(ATOMIC_FORCEON) {
    homed = 0;
    motor_enable(true);
    const bool closed = switch_closed();
    start_ramp(closed ? 1 : -1, settings.stage_home_speed_sps);
    /* Give up after 1.125 turns of seeking (a switch that never closes). */
    remaining = (int32_t)(settings.stage_steps_per_rev + settings.stage_steps_per_rev / 8u);
    target = 0;
    mode = closed ? MODE_HOME_BACKOFF : MODE_HOME_SEEK;
    result_pending = 0;
    timer_start();
  }
  home_started_ms = safety_uptime_ms();
  return PROTO_OK;
}

proto_error_t stage_move(int32_t to) {
  const proto_error_t e = may_start();
  if (e != PROTO_OK) return e;
  if (!homed) return PROTO_ERR_NOT_HOMED;
  ATOMIC_BLOCK(ATOMIC_FORCEON) {
    target = to;
    const int32_t distance = to - position;
    motor_enable(true);
    if (distance == 0) {
      finish(PROTO_STAGE_RESULT_DONE);
    } else {
      start_ramp(distance > 0 ? 1 : -1, settings.stage_max_speed_sps);
      remaining = distance > 0 ? distance : -distance;
      mode = MODE_MOVE;
      timer_start();
    }
  }
  return PROTO_OK;
}

void stage_halt(uint8_t why) {
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    if (mode != MODE_IDLE) {
      finish(why);
      motor_enable(false);
      homed = 0;
    }
  }
}

bool stage_moving(void) {
  return mode != MODE_IDLE;
}

ISR(TIMER2_COMPA_vect) {
  if (step_high) {
    PINS_STAGE_PORT &= (uint8_t)~STAGE_BIT(PINS_STAGE_STEP_BIT);
    step_high = 0;
  }
  const uint8_t m = mode;
  if (m == MODE_HOME_SEEK && switch_closed()) {
    position = 0;
    homed = 1;
    finish(PROTO_STAGE_RESULT_DONE);
    return;
  }
  if (m == MODE_HOME_BACKOFF && !switch_closed()) {
    start_ramp(-1, settings.stage_home_speed_sps);
    mode = MODE_HOME_SEEK;
    return;
  }
  if (decelerating) {
    speed = speed > creep + accel ? speed - accel : creep;
  } else if (speed < cruise) {
    speed += accel;
    if (speed > cruise) speed = cruise;
  }
  phase += speed;
  if (phase < STAGE_ONE) return;
  phase -= STAGE_ONE;
  PINS_STAGE_PORT |= STAGE_BIT(PINS_STAGE_STEP_BIT);
  step_high = 1;
  position += direction;
  if (!decelerating && speed < cruise) ++ramp_steps;
  if (--remaining <= 0) {
    if (m == MODE_MOVE) {
      finish(PROTO_STAGE_RESULT_DONE);
    } else {
      finish(PROTO_STAGE_RESULT_HOME_NOT_FOUND);
      motor_enable(false);
    }
    return;
  }
  if (m == MODE_MOVE && remaining <= ramp_steps) decelerating = 1;
}

void stage_poll(void) {
  if (mode == MODE_HOME_BACKOFF || mode == MODE_HOME_SEEK) {
    if (safety_uptime_ms() - home_started_ms > settings.stage_home_timeout_ms) {
      ATOMIC_BLOCK(ATOMIC_FORCEON) {
        if (mode != MODE_IDLE) {
          finish(PROTO_STAGE_RESULT_HOME_TIMEOUT);
          motor_enable(false);
        }
      }
    }
  }
  uint8_t why = PROTO_STAGE_RESULT_NONE;
  int32_t at = 0;
  ATOMIC_BLOCK(ATOMIC_FORCEON) {
    if (result_pending) {
      result_pending = 0;
      why = result;
      at = position;
    }
  }
  if (why == PROTO_STAGE_RESULT_NONE) return;
  if (why == PROTO_STAGE_RESULT_HOME_TIMEOUT || why == PROTO_STAGE_RESULT_HOME_NOT_FOUND) {
    control_raise_fault(PROTO_FAULT_STAGE_HOME);
  } else if (why != PROTO_STAGE_RESULT_DONE) {
    control_raise_fault(why == PROTO_STAGE_RESULT_COMMS_TIMEOUT ? PROTO_FAULT_STAGE_HALTED | PROTO_FAULT_COMMS_TIMEOUT
                                                                : PROTO_FAULT_STAGE_HALTED);
  }
  const proto_stage_event_t e = {why, at};
  uint8_t payload[PROTO_STAGE_EVENT_SIZE];
  report_event(PROTO_EVENT_STAGE, payload, (uint8_t)proto_encode_stage_event(&e, payload));
}

void stage_fill_status(proto_stage_status_t* s) {
  ATOMIC_BLOCK(ATOMIC_FORCEON) {
    const uint8_t m = mode;
    s->state = m == MODE_IDLE ? PROTO_STAGE_IDLE : m == MODE_MOVE ? PROTO_STAGE_MOVING : PROTO_STAGE_HOMING;
    s->position = position;
    s->homed = homed;
    s->last_result = result;
    /* Q24 per tick back to steps/s: * 10^4 / 2^24. */
    s->speed_sps = (uint16_t)((speed >> 8) * 10000ul >> 16);
  }
  s->target = target;
  s->enabled = (PINS_STAGE_PORT & STAGE_BIT(PINS_STAGE_ENABLE_BIT)) == 0;
  s->home_switch = switch_closed() ? 1 : 0;
}

bool stage_idle(void) {
  return result_pending == 0;
}
