/*
 * commands.h -- the protocol subsystem of the firmware: reads the receive ring through the
 * shared deframer, parses requests with the pure functions of firmware/protocol, executes them
 * and answers every one with ACK or ERROR. A retry (same seq, same bytes) gets the cached reply
 * again without executing twice, so pulses are never doubled by a retry.
 */
#ifndef M23_FIRMWARE_COMMANDS_H_
#define M23_FIRMWARE_COMMANDS_H_

#include <stdbool.h>
#include <stdint.h>

/** Boot facts reported by HELLO and the BOOT event. */
void commands_init(uint32_t boot_count, uint8_t reset_cause, bool settings_defaulted);
/** Sends the BOOT event. */
void commands_send_boot(void);
/** Handles received bytes: at most one complete frame per call. */
void commands_poll(void);

#endif /* M23_FIRMWARE_COMMANDS_H_ */
