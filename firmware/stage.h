/*
 * stage.h -- the turntable: a stepper motor behind a STEP/DIR driver, and a home switch (pins.h).
 *
 * Motion comes from Timer2, a 10 kHz tick that runs only while the stage moves. Each tick adds the
 * speed to a phase accumulator (Q24 fixed point, steps per tick) and issues a step when it wraps;
 * the STEP line goes low again on the next tick, so a step pulse is 100 us and the top speed is
 * one step per two ticks (PROTO_STAGE_MAX_SPS). The speed follows a trapezoid: it grows by the
 * acceleration every tick up to the cruise speed, and a move starts to slow down when the steps
 * left are no more than the steps it took to reach its speed (a triangle for short moves), so the
 * interrupt needs no multiplication or division.
 *
 * Homing seeks the switch in the negative direction at the homing speed (first backing off in the
 * positive direction while the switch is already closed) and sets the position to 0 at the step
 * where it closes. It fails after STAGE_HOME_TIMEOUT_MS or 1.125 turns without the switch.
 *
 * Safety: the driver is disabled (pull-up on /ENABLE) through reset and until the first motion;
 * a motion stopped short (comms watchdog, ALL_OFF) disables it and clears "homed", since a motor
 * stopped at speed may have slipped. Moves need a homed stage and no LED lit or armed; lighting
 * needs a stage at rest (control.c asks stage_moving()).
 */
#ifndef M23_FIRMWARE_STAGE_H_
#define M23_FIRMWARE_STAGE_H_

#include <stdbool.h>
#include <stdint.h>

#include "firmware/protocol/protocol.h"

/** Pins: STEP and DIR low, /ENABLE high (motor off), HOME input with pull-up. Timer2 stopped. */
void stage_init(void);
/** Starts homing. PROTO_OK, PROTO_ERR_BUSY (moving) or PROTO_ERR_INTERLOCK (a LED lit or armed). */
proto_error_t stage_home(void);
/** Starts a move to an absolute position in steps. PROTO_OK, PROTO_ERR_BUSY, PROTO_ERR_INTERLOCK
 *  or PROTO_ERR_NOT_HOMED. A move to the current position succeeds at once. */
proto_error_t stage_move(int32_t target);
/** Stops a motion at once, motor off, home lost (result PROTO_STAGE_RESULT_*). Interrupt-safe;
 *  does nothing when the stage is at rest. */
void stage_halt(uint8_t result);
/** True while a move or homing runs. Interrupt-safe. */
bool stage_moving(void);
/** Main-loop work: the homing timeout; sends the STAGE event and raises faults when a motion ends. */
void stage_poll(void);
/** Fills a STAGE_STATUS reply. */
void stage_fill_status(proto_stage_status_t* status);
/** True when nothing is pending for stage_poll (the main loop may sleep). */
bool stage_idle(void);

#endif /* M23_FIRMWARE_STAGE_H_ */
