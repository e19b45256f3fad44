/* commands.c -- request execution and replies. */
#include "firmware/commands.h"

#include <avr/io.h>

#include "firmware/control.h"
#include "firmware/protocol/protocol.h"
#include "firmware/report.h"
#include "firmware/safety.h"
#include "firmware/serial.h"
#include "firmware/settings.h"
#include "firmware/stage.h"
#include "firmware/trigger.h"
#include "firmware/version.h"

static proto_deframer_t deframer;
static uint8_t packet[PROTO_MAX_PACKET];

/* The last reply, for retries. */
static uint8_t reply[PROTO_MAX_PACKET_NO_CRC];
static uint8_t reply_len;
static uint8_t cached_seq;
static uint16_t cached_crc;
static uint8_t cache_valid;

static uint16_t frame_errors;
static uint16_t overflows_seen;

static uint32_t boot_count;
static uint8_t reset_cause;
static uint8_t settings_defaulted;

void commands_init(uint32_t count, uint8_t cause, bool defaulted) {
  proto_deframer_init(&deframer);
  boot_count = count;
  reset_cause = cause;
  settings_defaulted = defaulted ? 1 : 0;
  if (defaulted) control_raise_fault(PROTO_FAULT_SETTINGS_DEFAULTED);
  if (cause & _BV(WDRF)) control_raise_fault(PROTO_FAULT_WATCHDOG_RESET);
  if (cause & _BV(BORF)) control_raise_fault(PROTO_FAULT_BROWNOUT_RESET);
}

static uint8_t fill_hello(uint8_t* out) {
  const proto_hello_t h = {
      PROTO_VERSION,
      FW_VERSION_MAJOR,
      FW_VERSION_MINOR,
      FW_VERSION_PATCH,
      settings.channel_count,
      PROTO_MAX_CHANNELS,
      PROTO_CAP_FLASH | PROTO_CAP_SHUTTER | PROTO_CAP_XSYNC | PROTO_CAP_RT_ALL_OFF | PROTO_CAP_THERMAL |
          PROTO_CAP_SETTINGS | PROTO_CAP_STAGE,
      boot_count,
      reset_cause,
      settings_defaulted,
  };
  return (uint8_t)proto_encode_hello(&h, out);
}

void commands_send_boot(void) {
  uint8_t payload[PROTO_HELLO_SIZE];
  report_event(PROTO_EVENT_BOOT, payload, fill_hello(payload));
}

static void reply_ack(uint8_t seq, uint8_t cmd, const uint8_t* payload, uint8_t len) {
  reply_len = (uint8_t)proto_build_ack(reply, seq, cmd, payload, len);
}

static void reply_error(uint8_t seq, uint8_t cmd, uint8_t code) {
  reply_len = (uint8_t)proto_build_error(reply, seq, cmd, code);
}

static void execute(const proto_request_t* r) {
  uint8_t out[PROTO_MAX_PACKET_NO_CRC - 3];
  uint8_t n = 0;
  proto_error_t e = PROTO_OK;
  switch (r->command) {
    case PROTO_CMD_HELLO: n = fill_hello(out); break;
    case PROTO_CMD_SET_LED:
      e = control_set_led(r->arg.set_led.channel);
      out[n++] = r->arg.set_led.channel;
      break;
    case PROTO_CMD_ALL_OFF:
      control_all_off();
      stage_halt(PROTO_STAGE_RESULT_ALL_OFF);
      break;
    case PROTO_CMD_ARM:
      e = control_arm(r->arg.arm.channel);
      out[n++] = r->arg.arm.channel;
      break;
    case PROTO_CMD_PULSE:
      trigger_pulse(r->arg.pulse.output, r->arg.pulse.duration_ms);
      out[n++] = r->arg.pulse.output;
      proto_put_u16(out + 1, r->arg.pulse.duration_ms);
      n = 3;
      break;
    case PROTO_CMD_STATUS: {
      proto_status_t s;
      control_fill_status(&s);
      s.outputs = trigger_outputs();
      s.uptime_ms = safety_uptime_ms();
      s.rx_overflows = serial_rx_overflows();
      s.frame_errors = frame_errors;
      s.rt_all_off_count = serial_rt_count();
      n = (uint8_t)proto_encode_status(&s, out);
      if (r->arg.status.flags & PROTO_STATUS_FLAG_CLEAR_FAULTS) control_clear_faults();
      break;
    }
    case PROTO_CMD_SETTINGS_GET: {
      proto_setting_t s = {r->arg.settings_get.key, r->arg.settings_get.index, 0};
      e = settings_get(s.key, s.index, &s.value);
      n = (uint8_t)proto_encode_setting(&s, out);
      break;
    }
    case PROTO_CMD_SETTINGS_SET:
      e = settings_set(r->arg.settings_set.key, r->arg.settings_set.index, r->arg.settings_set.value);
      if (e == PROTO_OK) control_settings_changed();
      n = (uint8_t)proto_encode_setting(&r->arg.settings_set, out);
      break;
    case PROTO_CMD_SETTINGS_SAVE: e = settings_save(); break;
    case PROTO_CMD_SETTINGS_DEFAULTS:
      settings_defaults();
      control_settings_changed();
      break;
    case PROTO_CMD_CHANNEL_STATUS: {
      const proto_channel_status_t s = {r->arg.channel_status.channel,
                                        safety_heat_permille(r->arg.channel_status.channel),
                                        safety_thermal_ok(r->arg.channel_status.channel) ? 1 : 0};
      n = (uint8_t)proto_encode_channel_status(&s, out);
      break;
    }
    case PROTO_CMD_STAGE_HOME: e = stage_home(); break;
    case PROTO_CMD_STAGE_MOVE:
      e = stage_move(r->arg.stage_move.target);
      proto_put_u32(out, (uint32_t)r->arg.stage_move.target);
      n = 4;
      break;
    case PROTO_CMD_STAGE_STATUS: {
      proto_stage_status_t s;
      stage_fill_status(&s);
      n = (uint8_t)proto_encode_stage_status(&s, out);
      break;
    }
    default: e = PROTO_ERR_UNKNOWN_COMMAND; break;
  }
  if (e == PROTO_OK) {
    reply_ack(r->seq, r->command, out, n);
  } else {
    reply_error(r->seq, r->command, e);
  }
}

static void handle_packet(uint8_t len) {
  const uint16_t crc = proto_crc16(packet, len);
  const uint8_t seq = packet[0];
  if (seq != PROTO_SEQ_UNSEQUENCED && cache_valid && seq == cached_seq && crc == cached_crc) {
    report_packet(reply, reply_len); /* a retry: same answer, not executed again */
    return;
  }
  proto_request_t r;
  proto_error_t e = proto_parse_request(packet, len, &r);
  if (e == PROTO_OK) {
    const proto_limits_t limits = {settings.channel_count, settings.max_pulse_ms};
    e = proto_check_request(&r, &limits);
  }
  if (e == PROTO_OK) {
    execute(&r);
  } else {
    reply_error(seq, packet[1], e);
  }
  cached_seq = seq;
  cached_crc = crc;
  cache_valid = seq != PROTO_SEQ_UNSEQUENCED;
  report_packet(reply, reply_len);
}

/* True (and the error reply sent) if bytes were lost since the previous frame ended. */
static bool lost_bytes(uint8_t seq, uint8_t cmd) {
  const uint16_t now = serial_rx_overflows();
  if (now == overflows_seen) return false;
  overflows_seen = now;
  control_raise_fault(PROTO_FAULT_RX_OVERFLOW);
  uint8_t p[4];
  report_packet(p, (uint8_t)proto_build_error(p, seq, cmd, PROTO_ERR_RX_OVERFLOW));
  return true;
}

void commands_poll(void) {
  uint8_t byte;
  while (serial_read(&byte)) {
    uint8_t len = 0;
    switch (proto_deframer_push(&deframer, byte, packet, &len)) {
      case PROTO_DEFRAME_NONE: continue;
      case PROTO_DEFRAME_RT_ALL_OFF:
        serial_rt_consumed();
        control_all_off();
        stage_halt(PROTO_STAGE_RESULT_ALL_OFF);
        continue;
      case PROTO_DEFRAME_ERROR: {
        ++frame_errors;
        control_raise_fault(PROTO_FAULT_FRAME_ERROR);
        if (lost_bytes(deframer.error_seq, 0)) return;
        uint8_t p[4];
        report_packet(p, (uint8_t)proto_build_error(p, deframer.error_seq, 0, deframer.error));
        return;
      }
      case PROTO_DEFRAME_PACKET:
        if (lost_bytes(packet[0], packet[1])) return;
        safety_host_alive();
        handle_packet(len);
        return;
    }
  }
  /* An all-off byte the interrupt acted on but could not queue (ring full): finish it here. */
  if (serial_rt_pending() && !serial_rx_available()) {
    control_all_off();
    while (serial_rt_pending()) serial_rt_consumed();
  }
}
