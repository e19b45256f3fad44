/* report.c -- outgoing frames. */
#include "firmware/report.h"

#include "firmware/protocol/protocol.h"
#include "firmware/serial.h"

static uint8_t event_counter;

void report_packet(const uint8_t* packet, uint8_t len) {
  uint8_t frame[PROTO_MAX_FRAME + 1];
  frame[0] = PROTO_DELIMITER;
  const size_t n = proto_frame_encode(packet, len, frame + 1, sizeof frame - 1);
  if (n) serial_write(frame, (uint8_t)(n + 1));
}

void report_event(uint8_t event, const uint8_t* payload, uint8_t payload_len) {
  uint8_t packet[PROTO_MAX_PACKET_NO_CRC];
  event_counter = event_counter == 255 ? 1 : (uint8_t)(event_counter + 1);
  const size_t n = proto_build_event(packet, event_counter, event, payload, payload_len);
  if (n) report_packet(packet, (uint8_t)n);
}
