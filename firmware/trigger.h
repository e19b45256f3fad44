/*
 * trigger.h -- camera-side signals: the flash and shutter-release outputs (timed pulses, ended
 * by the 1 kHz tick) and the X-sync input (INT0, both edges), which lights an armed LED.
 */
#ifndef M23_FIRMWARE_TRIGGER_H_
#define M23_FIRMWARE_TRIGGER_H_

#include <stdbool.h>
#include <stdint.h>

/** Outputs low and driven, X-sync input with pull-up, INT0 on any edge. */
void trigger_init(void);
/** Starts (or restarts) a pulse of duration_ms on PROTO_OUTPUT_FLASH or _SHUTTER. */
void trigger_pulse(uint8_t output, uint16_t duration_ms);
/** Called by the 1 kHz tick interrupt: ends pulses. */
void trigger_tick(void);
/** PROTO_OUTPUT_BIT_* of the outputs now high, plus PROTO_OUTPUT_BIT_SYNC_CLOSED. */
uint8_t trigger_outputs(void);
/** True if the X-sync contact is closed now (honours the SYNC_ACTIVE_LOW setting). */
bool trigger_sync_closed(void);

#endif /* M23_FIRMWARE_TRIGGER_H_ */
