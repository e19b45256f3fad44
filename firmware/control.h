/*
 * control.h -- the light state machine (proto_state_t): which channel is lit or armed, the
 * on-time counters, sticky faults. Commands, the X-sync interrupt and the safety cuts all go
 * through it, so "one LED at a time" and the bookkeeping have one owner.
 */
#ifndef M23_FIRMWARE_CONTROL_H_
#define M23_FIRMWARE_CONTROL_H_

#include <stdbool.h>
#include <stdint.h>

#include "firmware/protocol/protocol.h"

/** Everything off and idle. */
void control_init(void);
/** Lights channel (checked < channel_count by the caller), all others off. PROTO_OK,
 *  PROTO_ERR_TOO_HOT or PROTO_ERR_INTERLOCK (the stage moves). */
proto_error_t control_set_led(uint8_t channel);
/** Everything off, disarmed. */
void control_all_off(void);
/** Loads channel and waits for the X-sync contact. PROTO_OK, PROTO_ERR_TOO_HOT,
 *  PROTO_ERR_BUSY (contact already closed) or PROTO_ERR_INTERLOCK (the stage moves). */
proto_error_t control_arm(uint8_t channel);
/** Called from the INT0 interrupt on every X-sync edge. */
void control_sync_isr(bool closed);
/** Main-loop work: safety cuts, X-sync edges, thermal budget; sends the events. */
void control_poll(void);
/** Settings changed: turns off a channel that no longer exists. */
void control_settings_changed(void);

/** Sticky faults (PROTO_FAULT_*). */
void control_raise_fault(uint16_t faults);
void control_clear_faults(void);
/** Fills the light part of a status: state, channel, armed channel, on-time counters, faults,
 *  heat. */
void control_fill_status(proto_status_t* status);
/** True when no LED is lit or armed (the stage may move). */
bool control_dark(void);
/** True when nothing is pending for control_poll (the main loop may sleep). */
bool control_idle(void);

#endif /* M23_FIRMWARE_CONTROL_H_ */
