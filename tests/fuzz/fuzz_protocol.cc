// The light controller's protocol code (firmware/protocol, the same C the firmware runs and the
// host driver links) on arbitrary bytes: the stream deframer, then every packet parsed as the
// firmware parses requests and as the host parses replies. A request that parses re-encodes to
// the same packet.
#include <cstddef>
#include <cstdint>
#include <cstring>

extern "C" {
#include "firmware/protocol/protocol.h"
}
#include "tests/fuzz/fuzz_util.h"

namespace {

void ParsePacket(const uint8_t* packet, size_t len) {
  proto_request_t request;
  if (proto_parse_request(packet, len, &request) == PROTO_OK) {
    proto_limits_t limits;
    std::memset(&limits, 0, sizeof limits);
    limits.channel_count = 64;
    limits.max_pulse_ms = 1000;
    (void)proto_check_request(&request, &limits);
    uint8_t again[PROTO_MAX_PACKET];
    const size_t n = proto_encode_request(&request, again, sizeof again);
    if (n != len || std::memcmp(again, packet, len) != 0) m23::fuzz::Fail("a parsed request re-encodes differently");
  }
  proto_reply_t reply;
  if (proto_parse_reply(packet, len, &reply) == PROTO_OK) {
    proto_hello_t hello;
    proto_status_t status;
    proto_channel_status_t channel;
    proto_setting_t setting;
    proto_safety_event_t safety;
    proto_sync_event_t sync;
    (void)proto_decode_hello(reply.payload, reply.payload_len, &hello);
    (void)proto_decode_status(reply.payload, reply.payload_len, &status);
    (void)proto_decode_channel_status(reply.payload, reply.payload_len, &channel);
    (void)proto_decode_setting(reply.payload, reply.payload_len, &setting);
    (void)proto_decode_safety_event(reply.payload, reply.payload_len, &safety);
    (void)proto_decode_sync_event(reply.payload, reply.payload_len, &sync);
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  // Packets as they come out of the deframer (past the CRC, which random bytes rarely pass)...
  if (size <= PROTO_MAX_PACKET) ParsePacket(data, size);
  // ...and the byte stream through the deframer.
  proto_deframer_t deframer;
  proto_deframer_init(&deframer);
  uint8_t packet[PROTO_MAX_PACKET];
  for (size_t i = 0; i < size; ++i) {
    uint8_t len = 0;
    if (proto_deframer_push(&deframer, data[i], packet, &len) == PROTO_DEFRAME_PACKET) {
      if (len > PROTO_MAX_PACKET) m23::fuzz::Fail("the deframer returned a packet longer than PROTO_MAX_PACKET");
      ParsePacket(packet, len);
    }
  }
  return 0;
}
