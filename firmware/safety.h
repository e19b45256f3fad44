/*
 * safety.h -- everything that turns LEDs off without being asked:
 *  - the AVR watchdog (120 ms; the main loop feeds it, a hang resets the chip and reset is dark);
 *  - the 1 kHz Timer1 tick, a hardware timer whose interrupt enforces the maximum on-time and the
 *    comms watchdog by blanking /OE directly, whatever the main loop is doing (the comms watchdog
 *    also stops a turning stage and switches its motor off: stage.h);
 *  - the duty-cycle thermal budget (a leaky bucket per channel, updated from the main loop).
 * Cuts made in interrupts are reported to the main loop through safety_take_cuts().
 */
#ifndef M23_FIRMWARE_SAFETY_H_
#define M23_FIRMWARE_SAFETY_H_

#include <stdbool.h>
#include <stdint.h>

/** Cut bits returned by safety_take_cuts(). */
#define SAFETY_CUT_MAX_ON 0x01u
#define SAFETY_CUT_COMMS 0x02u

/** Saves and clears the reset cause (MCUSR); call first in main. Returns MCUSR. */
uint8_t safety_reset_cause(void);
/** Starts the 1 kHz tick and the watchdog. */
void safety_init(void);
/** Feeds the AVR watchdog. */
void safety_feed(void);

/** Milliseconds since reset. */
uint32_t safety_uptime_ms(void);
/** A valid frame arrived: restarts the comms watchdog. */
void safety_host_alive(void);
/** Marks whether the comms watchdog guards an armed (not yet lit) LED too. */
void safety_set_armed(bool armed);
/** A lighting starts now: restarts the on-time counter. Call with the outputs still blanked. */
void safety_start_on_time(void);
/** Milliseconds the outputs have been enabled in the current lighting. */
uint32_t safety_on_time_ms(void);
/** Returns and clears the cuts made by the tick interrupt (SAFETY_CUT_*). */
uint8_t safety_take_cuts(void);
/** Non-zero while a cut is waiting for the main loop: the outputs must stay blanked. */
uint8_t safety_cuts_pending(void);

/** Advances the thermal model to now; lit_channel is PROTO_NO_CHANNEL if none is lit. While
 *  nothing is lit, updates are batched (every 8 ms) unless force is set; call with force before
 *  a lighting starts so that the idle time before it is not booked as lit. Returns true if the
 *  lit channel has just spent its whole budget (the caller turns it off). */
bool safety_thermal_update(uint8_t lit_channel, bool force);
/** Heat of a channel, per mille of its capacity (saturates at 1000). */
uint16_t safety_heat_permille(uint8_t channel);
/** True if the channel is below PROTO_THERMAL_RELIGHT_PERMILLE and may be lit. */
bool safety_thermal_ok(uint8_t channel);
/** Hottest channel and its heat, per mille. */
uint8_t safety_hottest(uint16_t* permille);

#endif /* M23_FIRMWARE_SAFETY_H_ */
