/* cobs_crc.c -- CRC-16/CCITT-FALSE and COBS (Cheshire & Baker, 1999) for the light protocol. */
#include "firmware/protocol/protocol.h"

uint16_t proto_crc16_update(uint16_t crc, uint8_t byte) {
  /* Bitwise form: 8 shifts per byte, small enough for the AVR and fast enough at 115200 baud. */
  crc ^= (uint16_t)((uint16_t)byte << 8);
  for (uint8_t i = 0; i < 8; ++i) {
    if (crc & 0x8000u) {
      crc = (uint16_t)(((unsigned)crc << 1) ^ 0x1021u);
    } else {
      crc = (uint16_t)(crc << 1);
    }
  }
  return crc;
}

uint16_t proto_crc16(const uint8_t* data, size_t len) {
  uint16_t crc = PROTO_CRC16_INIT;
  for (size_t i = 0; i < len; ++i) crc = proto_crc16_update(crc, data[i]);
  return crc;
}

size_t proto_cobs_encode(const uint8_t* in, size_t len, uint8_t* out, size_t out_cap) {
  if (out_cap == 0) return 0;
  size_t code_pos = 0; /* where the current block's code byte goes */
  size_t o = 1;
  uint8_t code = 1;
  for (size_t i = 0; i < len; ++i) {
    if (in[i] == 0) {
      out[code_pos] = code;
      if (o >= out_cap) return 0;
      code_pos = o++;
      code = 1;
      continue;
    }
    if (o >= out_cap) return 0;
    out[o++] = in[i];
    if (++code == 0xFF) {
      /* A full block of 254 non-zero bytes: it carries no implicit zero. */
      out[code_pos] = code;
      if (o >= out_cap) return 0;
      code_pos = o++;
      code = 1;
    }
  }
  out[code_pos] = code;
  return o;
}

int proto_cobs_decode(const uint8_t* in, size_t len, uint8_t* out, size_t out_cap) {
  size_t i = 0;
  size_t o = 0;
  while (i < len) {
    const uint8_t code = in[i++];
    if (code == 0) return -1;
    for (uint8_t k = 1; k < code; ++k) {
      if (i >= len || in[i] == 0 || o >= out_cap) return -1;
      out[o++] = in[i++];
    }
    /* Every block but the last and the full ones ends with an implicit zero. */
    if (code != 0xFF && i < len) {
      if (o >= out_cap) return -1;
      out[o++] = 0;
    }
  }
  return (int)o;
}
