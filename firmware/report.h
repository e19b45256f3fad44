/*
 * report.h -- everything the firmware sends: frames a packet (CRC, COBS, delimiter) and writes
 * it; events carry their own counter in the seq byte.
 */
#ifndef M23_FIRMWARE_REPORT_H_
#define M23_FIRMWARE_REPORT_H_

#include <stdint.h>

/** Sends a packet (without CRC). Every frame is preceded by a delimiter, so the host's deframer
 *  resynchronises after line noise. */
void report_packet(const uint8_t* packet, uint8_t len);
/** Sends an EVENT with the next event counter (1..255, wrapping, 0 skipped). */
void report_event(uint8_t event, const uint8_t* payload, uint8_t payload_len);

#endif /* M23_FIRMWARE_REPORT_H_ */
