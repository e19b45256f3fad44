/* framing.c -- frame encoder and the byte-stream deframer shared by firmware and host. */
#include "firmware/protocol/protocol.h"

size_t proto_frame_encode(const uint8_t* packet, size_t len, uint8_t* frame, size_t frame_cap) {
  uint8_t with_crc[PROTO_MAX_PACKET];
  if (len > PROTO_MAX_PACKET_NO_CRC || frame_cap < 1) return 0;
  for (size_t i = 0; i < len; ++i) with_crc[i] = packet[i];
  proto_put_u16(with_crc + len, proto_crc16(packet, len));
  const size_t n = proto_cobs_encode(with_crc, len + 2, frame, frame_cap - 1);
  if (n == 0) return 0;
  frame[n] = PROTO_DELIMITER;
  return n + 1;
}

void proto_deframer_init(proto_deframer_t* d) {
  d->len = 0;
  d->oversize = 0;
  d->error = PROTO_OK;
  d->error_seq = 0;
}

static proto_deframe_result_t finish_frame(proto_deframer_t* d, uint8_t* packet, uint8_t* packet_len) {
  const uint8_t len = d->len;
  const uint8_t oversize = d->oversize;
  d->len = 0;
  d->oversize = 0;
  d->error_seq = 0;
  if (oversize) {
    d->error = PROTO_ERR_OVERSIZE;
    return PROTO_DEFRAME_ERROR;
  }
  if (len == 0) return PROTO_DEFRAME_NONE; /* "00 00": empty frame, used to resynchronise */
  const int n = proto_cobs_decode(d->buf, len, packet, PROTO_MAX_PACKET);
  if (n < 0) {
    d->error = n == -1 && len > PROTO_MAX_PACKET ? PROTO_ERR_OVERSIZE : PROTO_ERR_FRAME;
    return PROTO_DEFRAME_ERROR;
  }
  if (n >= 1) d->error_seq = packet[0];
  if ((size_t)n < PROTO_MIN_PACKET) {
    d->error = PROTO_ERR_FRAME;
    return PROTO_DEFRAME_ERROR;
  }
  const uint16_t crc = proto_get_u16(packet + n - 2);
  if (proto_crc16(packet, (size_t)n - 2) != crc) {
    d->error = PROTO_ERR_CRC;
    return PROTO_DEFRAME_ERROR;
  }
  *packet_len = (uint8_t)(n - 2);
  d->error = PROTO_OK;
  return PROTO_DEFRAME_PACKET;
}

proto_deframe_result_t proto_deframer_push(proto_deframer_t* d, uint8_t byte, uint8_t* packet, uint8_t* packet_len) {
  if (byte == PROTO_DELIMITER) return finish_frame(d, packet, packet_len);
  if (byte == PROTO_RT_ALL_OFF && d->len == 0 && !d->oversize) return PROTO_DEFRAME_RT_ALL_OFF;
  if (d->len >= sizeof d->buf) {
    d->oversize = 1; /* keep discarding until the delimiter, then report once */
    return PROTO_DEFRAME_NONE;
  }
  d->buf[d->len++] = byte;
  return PROTO_DEFRAME_NONE;
}
