/* messages.c -- request/reply layouts: the pure encode, parse and check functions. */
#include "firmware/protocol/protocol.h"

int proto_request_payload_size(uint8_t command) {
  switch (command) {
    case PROTO_CMD_HELLO: return 0;
    case PROTO_CMD_SET_LED: return 1;
    case PROTO_CMD_ALL_OFF: return 0;
    case PROTO_CMD_ARM: return 1;
    case PROTO_CMD_PULSE: return 3;
    case PROTO_CMD_STATUS: return 1;
    case PROTO_CMD_SETTINGS_GET: return 2;
    case PROTO_CMD_SETTINGS_SET: return 6;
    case PROTO_CMD_SETTINGS_SAVE: return 0;
    case PROTO_CMD_SETTINGS_DEFAULTS: return 0;
    case PROTO_CMD_CHANNEL_STATUS: return 1;
    case PROTO_CMD_STAGE_HOME: return 0;
    case PROTO_CMD_STAGE_MOVE: return 4;
    case PROTO_CMD_STAGE_STATUS: return 0;
    default: return -1;
  }
}

size_t proto_encode_request(const proto_request_t* r, uint8_t* packet, size_t packet_cap) {
  const int payload = proto_request_payload_size(r->command);
  if (payload < 0 || packet_cap < (size_t)payload + 2) return 0;
  packet[0] = r->seq;
  packet[1] = r->command;
  uint8_t* p = packet + 2;
  switch (r->command) {
    case PROTO_CMD_SET_LED: p[0] = r->arg.set_led.channel; break;
    case PROTO_CMD_ARM: p[0] = r->arg.arm.channel; break;
    case PROTO_CMD_PULSE:
      p[0] = r->arg.pulse.output;
      proto_put_u16(p + 1, r->arg.pulse.duration_ms);
      break;
    case PROTO_CMD_STATUS: p[0] = r->arg.status.flags; break;
    case PROTO_CMD_SETTINGS_GET:
      p[0] = r->arg.settings_get.key;
      p[1] = r->arg.settings_get.index;
      break;
    case PROTO_CMD_SETTINGS_SET: proto_encode_setting(&r->arg.settings_set, p); break;
    case PROTO_CMD_CHANNEL_STATUS: p[0] = r->arg.channel_status.channel; break;
    case PROTO_CMD_STAGE_MOVE: proto_put_u32(p, (uint32_t)r->arg.stage_move.target); break;
    default: break;
  }
  return (size_t)payload + 2;
}

proto_error_t proto_parse_request(const uint8_t* packet, size_t len, proto_request_t* r) {
  if (len < 2) return PROTO_ERR_FRAME;
  r->seq = packet[0];
  r->command = packet[1];
  const int payload = proto_request_payload_size(r->command);
  if (payload < 0) return PROTO_ERR_UNKNOWN_COMMAND;
  if (len - 2 != (size_t)payload) return PROTO_ERR_LENGTH;
  const uint8_t* p = packet + 2;
  switch (r->command) {
    case PROTO_CMD_SET_LED: r->arg.set_led.channel = p[0]; break;
    case PROTO_CMD_ARM: r->arg.arm.channel = p[0]; break;
    case PROTO_CMD_PULSE:
      r->arg.pulse.output = p[0];
      r->arg.pulse.duration_ms = proto_get_u16(p + 1);
      break;
    case PROTO_CMD_STATUS: r->arg.status.flags = p[0]; break;
    case PROTO_CMD_SETTINGS_GET:
      r->arg.settings_get.key = p[0];
      r->arg.settings_get.index = p[1];
      break;
    case PROTO_CMD_SETTINGS_SET: proto_decode_setting(p, 6, &r->arg.settings_set); break;
    case PROTO_CMD_CHANNEL_STATUS: r->arg.channel_status.channel = p[0]; break;
    case PROTO_CMD_STAGE_MOVE: r->arg.stage_move.target = (int32_t)proto_get_u32(p); break;
    default: break;
  }
  return PROTO_OK;
}

static proto_error_t check_key_index(uint8_t key, uint8_t index) {
  if (key < PROTO_SETTING_KEY_FIRST || key > PROTO_SETTING_KEY_LAST) return PROTO_ERR_SETTING_KEY;
  const int per_channel = key == PROTO_SETTING_LED_AZIMUTH_CDEG || key == PROTO_SETTING_LED_ELEVATION_CDEG;
  if (per_channel ? index >= PROTO_MAX_CHANNELS : index != 0) return PROTO_ERR_SETTING_KEY;
  return PROTO_OK;
}

proto_error_t proto_check_request(const proto_request_t* r, const proto_limits_t* limits) {
  switch (r->command) {
    case PROTO_CMD_SET_LED: return r->arg.set_led.channel < limits->channel_count ? PROTO_OK : PROTO_ERR_CHANNEL;
    case PROTO_CMD_ARM: return r->arg.arm.channel < limits->channel_count ? PROTO_OK : PROTO_ERR_CHANNEL;
    case PROTO_CMD_CHANNEL_STATUS:
      return r->arg.channel_status.channel < limits->channel_count ? PROTO_OK : PROTO_ERR_CHANNEL;
    case PROTO_CMD_PULSE:
      if (r->arg.pulse.output != PROTO_OUTPUT_FLASH && r->arg.pulse.output != PROTO_OUTPUT_SHUTTER)
        return PROTO_ERR_ARGUMENT;
      if (r->arg.pulse.duration_ms == 0 || r->arg.pulse.duration_ms > limits->max_pulse_ms) return PROTO_ERR_ARGUMENT;
      return PROTO_OK;
    case PROTO_CMD_STAGE_MOVE:
      return r->arg.stage_move.target >= -PROTO_STAGE_MAX_TARGET && r->arg.stage_move.target <= PROTO_STAGE_MAX_TARGET
                 ? PROTO_OK
                 : PROTO_ERR_ARGUMENT;
    case PROTO_CMD_SETTINGS_GET: return check_key_index(r->arg.settings_get.key, r->arg.settings_get.index);
    case PROTO_CMD_SETTINGS_SET:
      return proto_setting_check(r->arg.settings_set.key, r->arg.settings_set.index, r->arg.settings_set.value);
    default: return PROTO_OK;
  }
}

int32_t proto_default_azimuth_cdeg(uint8_t channel, uint8_t channel_count) {
  if (channel_count == 0) return 0;
  return (int32_t)((uint32_t)channel * 36000ul / channel_count);
}

proto_error_t proto_setting_check(uint8_t key, uint8_t index, int32_t value) {
  const proto_error_t e = check_key_index(key, index);
  if (e != PROTO_OK) return e;
  int32_t lo = 0;
  int32_t hi = 0;
  switch (key) {
    case PROTO_SETTING_CHANNEL_COUNT:
      lo = PROTO_MIN_CHANNEL_COUNT;
      hi = PROTO_MAX_CHANNEL_COUNT;
      break;
    case PROTO_SETTING_COMMS_TIMEOUT_MS:
      lo = PROTO_MIN_COMMS_TIMEOUT_MS;
      hi = PROTO_MAX_COMMS_TIMEOUT_MS;
      break;
    case PROTO_SETTING_MAX_ON_MS:
      lo = PROTO_MIN_MAX_ON_MS;
      hi = PROTO_MAX_MAX_ON_MS;
      break;
    case PROTO_SETTING_DUTY_PERMILLE:
      lo = PROTO_MIN_DUTY_PERMILLE;
      hi = PROTO_MAX_DUTY_PERMILLE;
      break;
    case PROTO_SETTING_THERMAL_CAPACITY_MS:
      lo = PROTO_MIN_THERMAL_CAPACITY_MS;
      hi = PROTO_MAX_THERMAL_CAPACITY_MS;
      break;
    case PROTO_SETTING_MAX_PULSE_MS:
      lo = PROTO_MIN_MAX_PULSE_MS;
      hi = PROTO_MAX_MAX_PULSE_MS;
      break;
    case PROTO_SETTING_SYNC_ACTIVE_LOW:
      lo = 0;
      hi = 1;
      break;
    case PROTO_SETTING_LED_AZIMUTH_CDEG:
      lo = PROTO_MIN_LED_AZIMUTH_CDEG;
      hi = PROTO_MAX_LED_AZIMUTH_CDEG;
      break;
    case PROTO_SETTING_LED_ELEVATION_CDEG:
      lo = PROTO_MIN_LED_ELEVATION_CDEG;
      hi = PROTO_MAX_LED_ELEVATION_CDEG;
      break;
    case PROTO_SETTING_STAGE_STEPS_PER_REV:
      lo = PROTO_MIN_STAGE_STEPS_PER_REV;
      hi = PROTO_MAX_STAGE_STEPS_PER_REV;
      break;
    case PROTO_SETTING_STAGE_MAX_SPEED_SPS:
    case PROTO_SETTING_STAGE_HOME_SPEED_SPS:
      lo = PROTO_MIN_STAGE_SPEED_SPS;
      hi = PROTO_STAGE_MAX_SPS;
      break;
    case PROTO_SETTING_STAGE_ACCEL_SPS2:
      lo = PROTO_MIN_STAGE_ACCEL_SPS2;
      hi = PROTO_MAX_STAGE_ACCEL_SPS2;
      break;
    case PROTO_SETTING_STAGE_HOME_TIMEOUT_MS:
      lo = PROTO_MIN_STAGE_HOME_TIMEOUT_MS;
      hi = PROTO_MAX_STAGE_HOME_TIMEOUT_MS;
      break;
    default: return PROTO_ERR_SETTING_KEY;
  }
  return value < lo || value > hi ? PROTO_ERR_SETTING_VALUE : PROTO_OK;
}

/* --- replies ----------------------------------------------------------------------------- */

static size_t build3(uint8_t* packet, uint8_t seq, uint8_t type, uint8_t code, const uint8_t* payload,
                     size_t payload_len) {
  if (payload_len + 3 > PROTO_MAX_PACKET_NO_CRC) return 0;
  packet[0] = seq;
  packet[1] = type;
  packet[2] = code;
  for (size_t i = 0; i < payload_len; ++i) packet[3 + i] = payload[i];
  return payload_len + 3;
}

size_t proto_build_ack(uint8_t* packet, uint8_t seq, uint8_t command, const uint8_t* payload, size_t payload_len) {
  return build3(packet, seq, PROTO_TYPE_ACK, command, payload, payload_len);
}

size_t proto_build_error(uint8_t* packet, uint8_t seq, uint8_t command, uint8_t error) {
  return build3(packet, seq, PROTO_TYPE_ERROR, command, &error, 1);
}

size_t proto_build_event(uint8_t* packet, uint8_t counter, uint8_t event, const uint8_t* payload, size_t payload_len) {
  return build3(packet, counter, PROTO_TYPE_EVENT, event, payload, payload_len);
}

proto_error_t proto_parse_reply(const uint8_t* packet, size_t len, proto_reply_t* reply) {
  if (len < 3) return PROTO_ERR_FRAME;
  reply->seq = packet[0];
  reply->type = packet[1];
  reply->code = packet[2];
  reply->error = PROTO_OK;
  reply->payload = packet + 3;
  reply->payload_len = len - 3;
  switch (reply->type) {
    case PROTO_TYPE_ACK:
    case PROTO_TYPE_EVENT: return PROTO_OK;
    case PROTO_TYPE_ERROR:
      if (len < 4) return PROTO_ERR_FRAME;
      reply->error = packet[3];
      reply->payload = packet + 4;
      reply->payload_len = len - 4;
      return PROTO_OK;
    default: return PROTO_ERR_FRAME;
  }
}

/* --- payloads ---------------------------------------------------------------------------- */

size_t proto_encode_hello(const proto_hello_t* h, uint8_t* out) {
  out[0] = h->protocol_version;
  out[1] = h->fw_major;
  out[2] = h->fw_minor;
  out[3] = h->fw_patch;
  out[4] = h->channel_count;
  out[5] = h->max_channels;
  proto_put_u16(out + 6, h->capabilities);
  proto_put_u32(out + 8, h->boot_count);
  out[12] = h->reset_cause;
  out[13] = h->settings_defaulted;
  return PROTO_HELLO_SIZE;
}

proto_error_t proto_decode_hello(const uint8_t* in, size_t len, proto_hello_t* h) {
  if (len != PROTO_HELLO_SIZE) return PROTO_ERR_LENGTH;
  h->protocol_version = in[0];
  h->fw_major = in[1];
  h->fw_minor = in[2];
  h->fw_patch = in[3];
  h->channel_count = in[4];
  h->max_channels = in[5];
  h->capabilities = proto_get_u16(in + 6);
  h->boot_count = proto_get_u32(in + 8);
  h->reset_cause = in[12];
  h->settings_defaulted = in[13];
  return PROTO_OK;
}

size_t proto_encode_status(const proto_status_t* s, uint8_t* out) {
  out[0] = s->state;
  out[1] = s->channel;
  out[2] = s->armed_channel;
  out[3] = s->outputs;
  proto_put_u32(out + 4, s->on_time_ms);
  proto_put_u32(out + 8, s->last_on_time_ms);
  proto_put_u32(out + 12, s->total_on_time_ms);
  proto_put_u16(out + 16, s->faults);
  proto_put_u16(out + 18, s->heat_permille);
  out[20] = s->hottest_channel;
  proto_put_u16(out + 21, s->hottest_permille);
  proto_put_u32(out + 23, s->uptime_ms);
  proto_put_u16(out + 27, s->rx_overflows);
  proto_put_u16(out + 29, s->frame_errors);
  proto_put_u16(out + 31, s->rt_all_off_count);
  return PROTO_STATUS_SIZE;
}

proto_error_t proto_decode_status(const uint8_t* in, size_t len, proto_status_t* s) {
  if (len != PROTO_STATUS_SIZE) return PROTO_ERR_LENGTH;
  s->state = in[0];
  s->channel = in[1];
  s->armed_channel = in[2];
  s->outputs = in[3];
  s->on_time_ms = proto_get_u32(in + 4);
  s->last_on_time_ms = proto_get_u32(in + 8);
  s->total_on_time_ms = proto_get_u32(in + 12);
  s->faults = proto_get_u16(in + 16);
  s->heat_permille = proto_get_u16(in + 18);
  s->hottest_channel = in[20];
  s->hottest_permille = proto_get_u16(in + 21);
  s->uptime_ms = proto_get_u32(in + 23);
  s->rx_overflows = proto_get_u16(in + 27);
  s->frame_errors = proto_get_u16(in + 29);
  s->rt_all_off_count = proto_get_u16(in + 31);
  return PROTO_OK;
}

size_t proto_encode_channel_status(const proto_channel_status_t* s, uint8_t* out) {
  out[0] = s->channel;
  proto_put_u16(out + 1, s->heat_permille);
  out[3] = s->lightable;
  return PROTO_CHANNEL_STATUS_SIZE;
}

proto_error_t proto_decode_channel_status(const uint8_t* in, size_t len, proto_channel_status_t* s) {
  if (len != PROTO_CHANNEL_STATUS_SIZE) return PROTO_ERR_LENGTH;
  s->channel = in[0];
  s->heat_permille = proto_get_u16(in + 1);
  s->lightable = in[3];
  return PROTO_OK;
}

size_t proto_encode_setting(const proto_setting_t* s, uint8_t* out) {
  out[0] = s->key;
  out[1] = s->index;
  proto_put_u32(out + 2, (uint32_t)s->value);
  return PROTO_SETTING_SIZE;
}

proto_error_t proto_decode_setting(const uint8_t* in, size_t len, proto_setting_t* s) {
  if (len != PROTO_SETTING_SIZE) return PROTO_ERR_LENGTH;
  s->key = in[0];
  s->index = in[1];
  s->value = (int32_t)proto_get_u32(in + 2);
  return PROTO_OK;
}

static size_t encode_u8_u8_u32(uint8_t a, uint8_t b, uint32_t c, uint8_t* out) {
  out[0] = a;
  out[1] = b;
  proto_put_u32(out + 2, c);
  return 6;
}

size_t proto_encode_safety_event(const proto_safety_event_t* e, uint8_t* out) {
  return encode_u8_u8_u32(e->reason, e->channel, e->on_time_ms, out);
}

size_t proto_encode_sync_event(const proto_sync_event_t* e, uint8_t* out) {
  return encode_u8_u8_u32(e->closed, e->channel, e->on_time_ms, out);
}

proto_error_t proto_decode_safety_event(const uint8_t* in, size_t len, proto_safety_event_t* e) {
  if (len != PROTO_SAFETY_EVENT_SIZE) return PROTO_ERR_LENGTH;
  e->reason = in[0];
  e->channel = in[1];
  e->on_time_ms = proto_get_u32(in + 2);
  return PROTO_OK;
}

proto_error_t proto_decode_sync_event(const uint8_t* in, size_t len, proto_sync_event_t* e) {
  if (len != PROTO_SYNC_EVENT_SIZE) return PROTO_ERR_LENGTH;
  e->closed = in[0];
  e->channel = in[1];
  e->on_time_ms = proto_get_u32(in + 2);
  return PROTO_OK;
}

size_t proto_encode_stage_status(const proto_stage_status_t* s, uint8_t* out) {
  out[0] = s->state;
  out[1] = s->homed;
  out[2] = s->enabled;
  out[3] = s->home_switch;
  out[4] = s->last_result;
  proto_put_u32(out + 5, (uint32_t)s->position);
  proto_put_u32(out + 9, (uint32_t)s->target);
  proto_put_u16(out + 13, s->speed_sps);
  return PROTO_STAGE_STATUS_SIZE;
}

proto_error_t proto_decode_stage_status(const uint8_t* in, size_t len, proto_stage_status_t* s) {
  if (len != PROTO_STAGE_STATUS_SIZE) return PROTO_ERR_LENGTH;
  s->state = in[0];
  s->homed = in[1];
  s->enabled = in[2];
  s->home_switch = in[3];
  s->last_result = in[4];
  s->position = (int32_t)proto_get_u32(in + 5);
  s->target = (int32_t)proto_get_u32(in + 9);
  s->speed_sps = proto_get_u16(in + 13);
  return PROTO_OK;
}

size_t proto_encode_stage_event(const proto_stage_event_t* e, uint8_t* out) {
  out[0] = e->result;
  proto_put_u32(out + 1, (uint32_t)e->position);
  return PROTO_STAGE_EVENT_SIZE;
}

proto_error_t proto_decode_stage_event(const uint8_t* in, size_t len, proto_stage_event_t* e) {
  if (len != PROTO_STAGE_EVENT_SIZE) return PROTO_ERR_LENGTH;
  e->result = in[0];
  e->position = (int32_t)proto_get_u32(in + 1);
  return PROTO_OK;
}
