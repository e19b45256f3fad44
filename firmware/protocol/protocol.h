/*
 * protocol.h -- the light controller's serial protocol: the one header shared by the AVR firmware
 * and the host driver. Plain C99, no dependency beyond <stddef.h>/<stdint.h>, builds on avr-gcc
 * and on the host. The prose specification is docs/protocol.md; this header is normative for the
 * numeric values.
 *
 * Wire format (summary):
 *   frame   = COBS(packet || crc16_le(packet)) 0x00
 *   request = seq:u8  command:u8  payload...
 *   reply   = seq:u8  type:u8 (ACK | ERROR)  command:u8  payload...
 *   event   = seq:u8  type:u8 (EVENT)  event:u8  payload...
 * All multi-byte integers are little-endian, the CRC included. The CRC is CRC-16/CCITT-FALSE
 * (poly 0x1021, init 0xFFFF, no reflection, xorout 0; check value 0x29B1 for "123456789").
 * The real-time all-off byte PROTO_RT_ALL_OFF is recognised at a frame boundary (first byte after a
 * 0x00 delimiter); hosts send "00 FF" so that it takes effect whatever state the line is in.
 */
#ifndef M23_FIRMWARE_PROTOCOL_PROTOCOL_H_
#define M23_FIRMWARE_PROTOCOL_PROTOCOL_H_

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* ---------------------------------------------------------------------------------------------
 * Constants
 * ------------------------------------------------------------------------------------------- */

/** Protocol version, reported by HELLO; bumped on any incompatible change of this header. */
#define PROTO_VERSION 1u

/** Serial line: 115200 baud, 8 data bits, no parity, 1 stop bit, no flow control. */
#define PROTO_BAUD 115200ul

/** Largest decoded packet, CRC included (seq + type + payload + 2 CRC bytes). */
#define PROTO_MAX_PACKET 64u
/** Largest packet without its CRC: what the encode/build functions may produce. */
#define PROTO_MAX_PACKET_NO_CRC (PROTO_MAX_PACKET - 2u)
/** Largest encoded frame on the wire: COBS adds one byte per 254, plus the 0x00 delimiter. */
#define PROTO_MAX_FRAME (PROTO_MAX_PACKET + 1u + 1u)
/** Smallest valid decoded packet: seq, type/command and the CRC. */
#define PROTO_MIN_PACKET 4u

/** Frame delimiter. COBS guarantees it never occurs inside a frame. */
#define PROTO_DELIMITER 0x00u
/** Real-time all-off byte: acted on in the receive interrupt when it arrives at a frame boundary.
 *  A COBS frame of at most 254 bytes can never begin with 0xFF, so this is unambiguous. */
#define PROTO_RT_ALL_OFF 0xFFu

/** Channels the firmware can drive: eight daisy-chained 74HC595. */
#define PROTO_MAX_CHANNELS 64u
/** Channel value meaning "none" in status and events. */
#define PROTO_NO_CHANNEL 0xFFu

/** Sequence number 0 is "unsequenced": never de-duplicated. Hosts use 1..255 for requests. */
#define PROTO_SEQ_UNSEQUENCED 0u

/** Heat level (per mille of the thermal capacity) below which a channel that was cut for heat
 *  may be lit again; a channel at or above it is refused with PROTO_ERR_TOO_HOT. */
#define PROTO_THERMAL_RELIGHT_PERMILLE 900u

/* ---------------------------------------------------------------------------------------------
 * Codes
 * ------------------------------------------------------------------------------------------- */

/** Request command codes (byte 1 of a request; byte 2 of its reply). */
typedef enum proto_command {
  PROTO_CMD_HELLO = 0x01,             /**< payload: none. Reply: proto_hello_t. */
  PROTO_CMD_SET_LED = 0x02,           /**< payload: channel:u8. Lights it, all others off. */
  PROTO_CMD_ALL_OFF = 0x03,           /**< payload: none. Everything off, disarms. */
  PROTO_CMD_ARM = 0x04,               /**< payload: channel:u8. Light it during the next X-sync. */
  PROTO_CMD_PULSE = 0x05,             /**< payload: output:u8 duration_ms:u16. */
  PROTO_CMD_STATUS = 0x06,            /**< payload: flags:u8 (PROTO_STATUS_FLAG_*). */
  PROTO_CMD_SETTINGS_GET = 0x07,      /**< payload: key:u8 index:u8. Reply: key index value:i32. */
  PROTO_CMD_SETTINGS_SET = 0x08,      /**< payload: key:u8 index:u8 value:i32. Working copy. */
  PROTO_CMD_SETTINGS_SAVE = 0x09,     /**< payload: none. Writes the working copy to EEPROM. */
  PROTO_CMD_SETTINGS_DEFAULTS = 0x0A, /**< payload: none. Working copy := defaults (not saved). */
  PROTO_CMD_CHANNEL_STATUS = 0x0B,    /**< payload: channel:u8. Reply: proto_channel_status_t. */
  PROTO_CMD_STAGE_HOME = 0x0C,        /**< payload: none. Starts homing the turntable. */
  PROTO_CMD_STAGE_MOVE = 0x0D,        /**< payload: target:i32 (steps, absolute). Starts a move. */
  PROTO_CMD_STAGE_STATUS = 0x0E       /**< payload: none. Reply: proto_stage_status_t. */
} proto_command_t;

/** Packet type byte of replies and events (byte 1). Disjoint from the command codes. */
typedef enum proto_type {
  PROTO_TYPE_ACK = 0x80,   /**< command executed; byte 2 = command, then its reply payload. */
  PROTO_TYPE_ERROR = 0x81, /**< command refused; byte 2 = command (0 if unknown), byte 3 = code. */
  PROTO_TYPE_EVENT = 0x82  /**< unsolicited; byte 0 = event counter, byte 2 = proto_event_t. */
} proto_type_t;

/** Error codes, carried by ERROR replies (grbl's "error:N"). 0 is success in the C API. */
typedef enum proto_error {
  PROTO_OK = 0,
  PROTO_ERR_FRAME = 1,           /**< COBS decoding failed or the packet is shorter than 4 bytes. */
  PROTO_ERR_CRC = 2,             /**< CRC mismatch; the seq in the reply is best effort. */
  PROTO_ERR_OVERSIZE = 3,        /**< more than PROTO_MAX_FRAME bytes before a delimiter. */
  PROTO_ERR_RX_OVERFLOW = 4,     /**< receive buffer overflowed while this frame arrived. */
  PROTO_ERR_UNKNOWN_COMMAND = 5, /**< command code not in proto_command_t. */
  PROTO_ERR_LENGTH = 6,          /**< payload length wrong for the command. */
  PROTO_ERR_CHANNEL = 7,         /**< channel >= configured channel count. */
  PROTO_ERR_ARGUMENT = 8,        /**< argument out of range (pulse output or duration). */
  PROTO_ERR_TOO_HOT = 9,         /**< thermal budget of the channel is spent; retry later. */
  PROTO_ERR_SETTING_KEY = 10,    /**< unknown settings key or index out of range. */
  PROTO_ERR_SETTING_VALUE = 11,  /**< settings value out of its documented range (never clamped). */
  PROTO_ERR_EEPROM = 12,         /**< EEPROM write did not verify. */
  PROTO_ERR_BUSY = 13,           /**< ARM while the X-sync contact is closed; a stage command while it moves. */
  PROTO_ERR_INTERLOCK = 14,      /**< a stage move while a LED is lit or armed, or lighting while it moves. */
  PROTO_ERR_NOT_HOMED = 15       /**< STAGE_MOVE before the turntable was homed (or after it lost home). */
} proto_error_t;

/** Event codes (byte 2 of an EVENT packet). */
typedef enum proto_event {
  PROTO_EVENT_BOOT = 0x01,       /**< sent once after every reset; payload = proto_hello_t. */
  PROTO_EVENT_SAFETY_OFF = 0x02, /**< a safety cut turned the LED off; proto_safety_event_t. */
  PROTO_EVENT_SYNC = 0x03,       /**< X-sync contact changed while armed/lit; proto_sync_event_t. */
  PROTO_EVENT_STAGE = 0x04       /**< a stage move or homing ended; proto_stage_event_t. */
} proto_event_t;

/** Fault bits (sticky, reported by STATUS, cleared with PROTO_STATUS_FLAG_CLEAR_FAULTS). */
typedef enum proto_fault {
  PROTO_FAULT_COMMS_TIMEOUT = 1u << 0,      /**< host silent longer than comms_timeout_ms while lit. */
  PROTO_FAULT_MAX_ON_TIME = 1u << 1,        /**< a LED reached max_on_ms and was cut by the timer. */
  PROTO_FAULT_THERMAL = 1u << 2,            /**< a LED was cut because its heat budget ran out. */
  PROTO_FAULT_RX_OVERFLOW = 1u << 3,        /**< receive ring or UART overran; bytes were lost. */
  PROTO_FAULT_FRAME_ERROR = 1u << 4,        /**< a frame failed COBS/CRC/length checks. */
  PROTO_FAULT_SETTINGS_DEFAULTED = 1u << 5, /**< EEPROM settings invalid at boot: defaults used. */
  PROTO_FAULT_WATCHDOG_RESET = 1u << 6,     /**< last reset was caused by the AVR watchdog. */
  PROTO_FAULT_BROWNOUT_RESET = 1u << 7,     /**< last reset was caused by brown-out. */
  PROTO_FAULT_STAGE_HOME = 1u << 8,         /**< homing failed: timeout, or no home switch in a turn. */
  PROTO_FAULT_STAGE_HALTED = 1u << 9        /**< a stage motion was stopped short (comms loss, all-off). */
} proto_fault_t;

/** Capability bits reported by HELLO. */
typedef enum proto_capability {
  PROTO_CAP_FLASH = 1u << 0,      /**< flash trigger output. */
  PROTO_CAP_SHUTTER = 1u << 1,    /**< shutter release output. */
  PROTO_CAP_XSYNC = 1u << 2,      /**< X-sync input and ARM. */
  PROTO_CAP_RT_ALL_OFF = 1u << 3, /**< real-time all-off byte. */
  PROTO_CAP_THERMAL = 1u << 4,    /**< duty-cycle thermal budget. */
  PROTO_CAP_SETTINGS = 1u << 5,   /**< EEPROM settings. */
  PROTO_CAP_STAGE = 1u << 6       /**< a stepper turntable with a home switch (STAGE_*). */
} proto_capability_t;

/** Pulse outputs (PULSE payload byte 0). */
typedef enum proto_output { PROTO_OUTPUT_FLASH = 0, PROTO_OUTPUT_SHUTTER = 1 } proto_output_t;

/** Light state reported by STATUS. */
typedef enum proto_state {
  PROTO_STATE_IDLE = 0,    /**< all LEDs off, nothing armed. */
  PROTO_STATE_LIT = 1,     /**< one LED lit by SET_LED. */
  PROTO_STATE_ARMED = 2,   /**< a LED is loaded and waits for the X-sync contact. */
  PROTO_STATE_SYNC_LIT = 3 /**< the armed LED is lit while the X-sync contact is closed. */
} proto_state_t;

/** STATUS request flags. */
#define PROTO_STATUS_FLAG_CLEAR_FAULTS 0x01u

/** Bits of proto_status_t.outputs. */
#define PROTO_OUTPUT_BIT_FLASH 0x01u
#define PROTO_OUTPUT_BIT_SHUTTER 0x02u
#define PROTO_OUTPUT_BIT_SYNC_CLOSED 0x04u

/** Safety cut reasons (proto_safety_event_t.reason). */
typedef enum proto_cut_reason {
  PROTO_CUT_COMMS_TIMEOUT = 1,
  PROTO_CUT_MAX_ON_TIME = 2,
  PROTO_CUT_THERMAL = 3
} proto_cut_reason_t;

/** Turntable state (proto_stage_status_t.state). */
typedef enum proto_stage_state {
  PROTO_STAGE_IDLE = 0,   /**< not moving (motor enabled and holding once it has moved). */
  PROTO_STAGE_MOVING = 1, /**< a STAGE_MOVE in progress. */
  PROTO_STAGE_HOMING = 2  /**< a STAGE_HOME in progress. */
} proto_stage_state_t;

/** How the last stage motion ended (proto_stage_status_t.last_result, proto_stage_event_t). */
typedef enum proto_stage_result {
  PROTO_STAGE_RESULT_NONE = 0,           /**< no motion since reset. */
  PROTO_STAGE_RESULT_DONE = 1,           /**< at the target; or homed (position 0 at the switch). */
  PROTO_STAGE_RESULT_HOME_TIMEOUT = 2,   /**< homing took longer than STAGE_HOME_TIMEOUT_MS. */
  PROTO_STAGE_RESULT_HOME_NOT_FOUND = 3, /**< no home switch within 1.125 turns (STAGE_STEPS_PER_REV). */
  PROTO_STAGE_RESULT_COMMS_TIMEOUT = 4,  /**< the host fell silent during the motion: motor off. */
  PROTO_STAGE_RESULT_ALL_OFF = 5         /**< ALL_OFF (command or real-time byte) stopped it: motor off. */
} proto_stage_result_t;

/** Steps the firmware can issue per second at most (one step per two 10 kHz ticks). */
#define PROTO_STAGE_TICK_HZ 10000ul
#define PROTO_STAGE_MAX_SPS 5000
/** Largest |target| of a STAGE_MOVE, steps (2^30: the position never overflows). */
#define PROTO_STAGE_MAX_TARGET 1073741824l

/* ---------------------------------------------------------------------------------------------
 * Settings: key, index range, unit, default, valid range. Values travel as i32.
 * ------------------------------------------------------------------------------------------- */

typedef enum proto_setting_key {
  PROTO_SETTING_CHANNEL_COUNT = 1,         /**< index 0; channels installed. */
  PROTO_SETTING_COMMS_TIMEOUT_MS = 2,      /**< index 0; host silence that turns a lit LED off. */
  PROTO_SETTING_MAX_ON_MS = 3,             /**< index 0; longest time one LED may stay lit. */
  PROTO_SETTING_DUTY_PERMILLE = 4,         /**< index 0; sustainable duty cycle per channel. */
  PROTO_SETTING_THERMAL_CAPACITY_MS = 5,   /**< index 0; on-time a cold channel may bank. */
  PROTO_SETTING_MAX_PULSE_MS = 6,          /**< index 0; longest flash/shutter pulse. */
  PROTO_SETTING_SYNC_ACTIVE_LOW = 7,       /**< index 0; 1: X-sync contact closes to ground. */
  PROTO_SETTING_LED_AZIMUTH_CDEG = 8,      /**< index = channel; nominal direction, 1/100 deg. */
  PROTO_SETTING_LED_ELEVATION_CDEG = 9,    /**< index = channel; nominal direction, 1/100 deg. */
  PROTO_SETTING_STAGE_STEPS_PER_REV = 10,  /**< index 0; motor steps per turn of the turntable. */
  PROTO_SETTING_STAGE_MAX_SPEED_SPS = 11,  /**< index 0; cruise speed of a move, steps/s. */
  PROTO_SETTING_STAGE_ACCEL_SPS2 = 12,     /**< index 0; acceleration and deceleration, steps/s^2. */
  PROTO_SETTING_STAGE_HOME_SPEED_SPS = 13, /**< index 0; speed while seeking the home switch. */
  PROTO_SETTING_STAGE_HOME_TIMEOUT_MS = 14 /**< index 0; longest homing. */
} proto_setting_key_t;

#define PROTO_SETTING_KEY_FIRST 1
#define PROTO_SETTING_KEY_LAST 14

#define PROTO_DEFAULT_CHANNEL_COUNT 64
#define PROTO_MIN_CHANNEL_COUNT 1
#define PROTO_MAX_CHANNEL_COUNT 64
#define PROTO_DEFAULT_COMMS_TIMEOUT_MS 1000
#define PROTO_MIN_COMMS_TIMEOUT_MS 50
#define PROTO_MAX_COMMS_TIMEOUT_MS 60000
#define PROTO_DEFAULT_MAX_ON_MS 5000
#define PROTO_MIN_MAX_ON_MS 1
#define PROTO_MAX_MAX_ON_MS 60000
#define PROTO_DEFAULT_DUTY_PERMILLE 250
#define PROTO_MIN_DUTY_PERMILLE 1
#define PROTO_MAX_DUTY_PERMILLE 1000
#define PROTO_DEFAULT_THERMAL_CAPACITY_MS 20000
#define PROTO_MIN_THERMAL_CAPACITY_MS 10
#define PROTO_MAX_THERMAL_CAPACITY_MS 600000
#define PROTO_DEFAULT_MAX_PULSE_MS 2000
#define PROTO_MIN_MAX_PULSE_MS 1
#define PROTO_MAX_MAX_PULSE_MS 60000
#define PROTO_DEFAULT_SYNC_ACTIVE_LOW 1
#define PROTO_DEFAULT_LED_ELEVATION_CDEG 3000
#define PROTO_MIN_LED_AZIMUTH_CDEG 0
#define PROTO_MAX_LED_AZIMUTH_CDEG 35999
#define PROTO_MIN_LED_ELEVATION_CDEG (-9000)
#define PROTO_MAX_LED_ELEVATION_CDEG 9000
/* Defaults: a 200-step motor at 16 microsteps driving the turntable directly. */
#define PROTO_DEFAULT_STAGE_STEPS_PER_REV 3200
#define PROTO_MIN_STAGE_STEPS_PER_REV 8
#define PROTO_MAX_STAGE_STEPS_PER_REV 1000000
#define PROTO_DEFAULT_STAGE_MAX_SPEED_SPS 1600
#define PROTO_MIN_STAGE_SPEED_SPS 10
#define PROTO_DEFAULT_STAGE_ACCEL_SPS2 3200
#define PROTO_MIN_STAGE_ACCEL_SPS2 100
#define PROTO_MAX_STAGE_ACCEL_SPS2 100000
#define PROTO_DEFAULT_STAGE_HOME_SPEED_SPS 400
#define PROTO_DEFAULT_STAGE_HOME_TIMEOUT_MS 20000
#define PROTO_MIN_STAGE_HOME_TIMEOUT_MS 100
#define PROTO_MAX_STAGE_HOME_TIMEOUT_MS 600000

/** Default azimuth of a channel: evenly spaced around the ring, channel 0 at 0 degrees. */
int32_t proto_default_azimuth_cdeg(uint8_t channel, uint8_t channel_count);

/** Checks a settings write: PROTO_OK, PROTO_ERR_SETTING_KEY (unknown key, or index out of range
 *  for per-channel keys, or index != 0 for scalar keys) or PROTO_ERR_SETTING_VALUE. */
proto_error_t proto_setting_check(uint8_t key, uint8_t index, int32_t value);

/* ---------------------------------------------------------------------------------------------
 * Message payloads (decoded form). Wire layouts are given field by field with byte offsets.
 * ------------------------------------------------------------------------------------------- */

/** HELLO reply and BOOT event payload, 14 bytes. */
typedef struct proto_hello {
  uint8_t protocol_version;   /**< [0] PROTO_VERSION of the firmware. */
  uint8_t fw_major;           /**< [1] firmware version, semantic versioning. */
  uint8_t fw_minor;           /**< [2] */
  uint8_t fw_patch;           /**< [3] */
  uint8_t channel_count;      /**< [4] configured channels (setting CHANNEL_COUNT). */
  uint8_t max_channels;       /**< [5] PROTO_MAX_CHANNELS of the build. */
  uint16_t capabilities;      /**< [6] PROTO_CAP_* bits. */
  uint32_t boot_count;        /**< [8] resets since the EEPROM was initialised; changes = reset. */
  uint8_t reset_cause;        /**< [12] MCUSR at boot: 1 power-on, 2 external, 4 brown-out, 8 WDT. */
  uint8_t settings_defaulted; /**< [13] 1 if the EEPROM settings were invalid at boot. */
} proto_hello_t;
#define PROTO_HELLO_SIZE 14u

/** STATUS reply payload, 33 bytes. */
typedef struct proto_status {
  uint8_t state;             /**< [0] proto_state_t. */
  uint8_t channel;           /**< [1] lit channel, PROTO_NO_CHANNEL if none. */
  uint8_t armed_channel;     /**< [2] armed channel, PROTO_NO_CHANNEL if none. */
  uint8_t outputs;           /**< [3] PROTO_OUTPUT_BIT_*. */
  uint32_t on_time_ms;       /**< [4] how long the lit LED has been on. */
  uint32_t last_on_time_ms;  /**< [8] duration of the previous lighting. */
  uint32_t total_on_time_ms; /**< [12] all lightings since boot. */
  uint16_t faults;           /**< [16] sticky PROTO_FAULT_* bits. */
  uint16_t heat_permille;    /**< [18] heat of the lit (or last lit) channel, 1000 = capacity. */
  uint8_t hottest_channel;   /**< [20] hottest channel. */
  uint16_t hottest_permille; /**< [21] its heat. */
  uint32_t uptime_ms;        /**< [23] ms since reset. */
  uint16_t rx_overflows;     /**< [27] bytes lost to ring/UART overrun since boot. */
  uint16_t frame_errors;     /**< [29] frames rejected (COBS, CRC, length) since boot. */
  uint16_t rt_all_off_count; /**< [31] real-time all-off bytes received since boot. */
} proto_status_t;
#define PROTO_STATUS_SIZE 33u

/** CHANNEL_STATUS reply payload, 4 bytes. */
typedef struct proto_channel_status {
  uint8_t channel;        /**< [0] */
  uint16_t heat_permille; /**< [1] 1000 = thermal capacity spent. */
  uint8_t lightable;      /**< [3] 1 if SET_LED would be accepted now. */
} proto_channel_status_t;
#define PROTO_CHANNEL_STATUS_SIZE 4u

/** SETTINGS_GET/SET reply payload (and SET request payload), 6 bytes. */
typedef struct proto_setting {
  uint8_t key;   /**< [0] proto_setting_key_t. */
  uint8_t index; /**< [1] channel for per-channel keys, else 0. */
  int32_t value; /**< [2] */
} proto_setting_t;
#define PROTO_SETTING_SIZE 6u

/** STAGE_STATUS reply payload, 15 bytes. */
typedef struct proto_stage_status {
  uint8_t state;       /**< [0] proto_stage_state_t. */
  uint8_t homed;       /**< [1] 1 once homing succeeded; 0 after a reset or a motion stopped short. */
  uint8_t enabled;     /**< [2] 1 while the motor driver is enabled (holding). */
  uint8_t home_switch; /**< [3] 1 while the home switch is closed. */
  uint8_t last_result; /**< [4] proto_stage_result_t of the last motion. */
  int32_t position;    /**< [5] steps counted since homing (0 = the home switch). */
  int32_t target;      /**< [9] target of the current or last move. */
  uint16_t speed_sps;  /**< [13] speed now, steps/s. */
} proto_stage_status_t;
#define PROTO_STAGE_STATUS_SIZE 15u

/** STAGE event payload, 5 bytes. */
typedef struct proto_stage_event {
  uint8_t result;   /**< [0] proto_stage_result_t. */
  int32_t position; /**< [1] position where the motion ended, steps. */
} proto_stage_event_t;
#define PROTO_STAGE_EVENT_SIZE 5u

/** SAFETY_OFF event payload, 6 bytes. */
typedef struct proto_safety_event {
  uint8_t reason;      /**< [0] proto_cut_reason_t. */
  uint8_t channel;     /**< [1] channel that was lit. */
  uint32_t on_time_ms; /**< [2] how long it had been lit. */
} proto_safety_event_t;
#define PROTO_SAFETY_EVENT_SIZE 6u

/** SYNC event payload, 6 bytes. */
typedef struct proto_sync_event {
  uint8_t closed;      /**< [0] 1 contact closed (LED lit), 0 opened (LED off). */
  uint8_t channel;     /**< [1] armed channel. */
  uint32_t on_time_ms; /**< [2] on opening: how long the LED was lit; 0 on closing. */
} proto_sync_event_t;
#define PROTO_SYNC_EVENT_SIZE 6u

/** A parsed request. */
typedef struct proto_request {
  uint8_t seq;     /**< 0 = unsequenced, else 1..255. */
  uint8_t command; /**< proto_command_t. */
  union {
    struct {
      uint8_t channel;
    } set_led;
    struct {
      uint8_t channel;
    } arm;
    struct {
      uint8_t output;
      uint16_t duration_ms;
    } pulse;
    struct {
      uint8_t flags;
    } status;
    struct {
      uint8_t key;
      uint8_t index;
    } settings_get;
    proto_setting_t settings_set;
    struct {
      uint8_t channel;
    } channel_status;
    struct {
      int32_t target;
    } stage_move;
  } arg;
} proto_request_t;

/** A parsed reply or event. payload points into the packet passed to proto_parse_reply. */
typedef struct proto_reply {
  uint8_t seq;            /**< echo of the request's seq (events: event counter). */
  uint8_t type;           /**< proto_type_t. */
  uint8_t code;           /**< ACK/ERROR: the command; EVENT: proto_event_t. */
  uint8_t error;          /**< ERROR: proto_error_t; else PROTO_OK. */
  const uint8_t* payload; /**< ACK/EVENT payload (ERROR: after the error code). */
  size_t payload_len;
} proto_reply_t;

/** Limits a request is checked against (from the firmware's settings). */
typedef struct proto_limits {
  uint8_t channel_count; /**< channels accepted: 0 .. channel_count-1. */
  uint16_t max_pulse_ms; /**< longest pulse accepted. */
} proto_limits_t;

/* ---------------------------------------------------------------------------------------------
 * Little-endian helpers
 * ------------------------------------------------------------------------------------------- */

static inline void proto_put_u16(uint8_t* p, uint16_t v) {
  p[0] = (uint8_t)v;
  p[1] = (uint8_t)(v >> 8);
}
static inline void proto_put_u32(uint8_t* p, uint32_t v) {
  p[0] = (uint8_t)v;
  p[1] = (uint8_t)(v >> 8);
  p[2] = (uint8_t)(v >> 16);
  p[3] = (uint8_t)(v >> 24);
}
static inline uint16_t proto_get_u16(const uint8_t* p) {
  return (uint16_t)(p[0] | ((uint16_t)p[1] << 8));
}
static inline uint32_t proto_get_u32(const uint8_t* p) {
  return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

/* ---------------------------------------------------------------------------------------------
 * CRC and COBS
 * ------------------------------------------------------------------------------------------- */

/** Initial value of CRC-16/CCITT-FALSE. */
#define PROTO_CRC16_INIT 0xFFFFu
/** Feeds one byte into a running CRC-16/CCITT-FALSE. */
uint16_t proto_crc16_update(uint16_t crc, uint8_t byte);
/** CRC-16/CCITT-FALSE of a buffer. */
uint16_t proto_crc16(const uint8_t* data, size_t len);

/** COBS-encodes len bytes (no delimiter appended). Returns the encoded length, or 0 if it would
 *  not fit in out_cap bytes. Encoded output never contains 0x00. */
size_t proto_cobs_encode(const uint8_t* in, size_t len, uint8_t* out, size_t out_cap);
/** COBS-decodes len bytes (delimiter excluded). Returns the decoded length, or -1 for an invalid
 *  encoding (a 0x00 byte, a code running past the end) or if it would not fit in out_cap. */
int proto_cobs_decode(const uint8_t* in, size_t len, uint8_t* out, size_t out_cap);

/* ---------------------------------------------------------------------------------------------
 * Framing
 * ------------------------------------------------------------------------------------------- */

/** Builds a frame from a packet without CRC (len <= PROTO_MAX_PACKET_NO_CRC): appends the CRC,
 *  COBS-encodes and appends the delimiter. Returns the frame length, 0 if it does not fit. */
size_t proto_frame_encode(const uint8_t* packet, size_t len, uint8_t* frame, size_t frame_cap);

/** Result of feeding one byte to the deframer. */
typedef enum proto_deframe_result {
  PROTO_DEFRAME_NONE = 0,       /**< byte consumed, no frame complete yet (also: empty frame). */
  PROTO_DEFRAME_PACKET = 1,     /**< a valid packet is in the output buffer (CRC stripped). */
  PROTO_DEFRAME_RT_ALL_OFF = 2, /**< a real-time all-off byte at a frame boundary. */
  PROTO_DEFRAME_ERROR = 3       /**< a frame was rejected; see proto_deframer_t.error. */
} proto_deframe_result_t;

/** Stream deframer state. Initialise with proto_deframer_init. */
typedef struct proto_deframer {
  uint8_t buf[PROTO_MAX_FRAME]; /**< encoded bytes of the frame being received. */
  uint8_t len;                  /**< bytes in buf. */
  uint8_t oversize;             /**< 1 once the frame exceeded PROTO_MAX_FRAME. */
  uint8_t error;                /**< after PROTO_DEFRAME_ERROR: proto_error_t. */
  uint8_t error_seq;            /**< after PROTO_DEFRAME_ERROR: seq if it could be read, else 0. */
} proto_deframer_t;

void proto_deframer_init(proto_deframer_t* d);
/** Feeds one received byte. On PROTO_DEFRAME_PACKET, packet[0..*packet_len) holds the packet
 *  without its CRC; packet must hold PROTO_MAX_PACKET bytes. */
proto_deframe_result_t proto_deframer_push(proto_deframer_t* d, uint8_t byte, uint8_t* packet, uint8_t* packet_len);

/* ---------------------------------------------------------------------------------------------
 * Requests (host builds, firmware parses) -- pure functions
 * ------------------------------------------------------------------------------------------- */

/** Expected request payload length of a command, or -1 if the command is unknown. */
int proto_request_payload_size(uint8_t command);

/** Serialises a request into packet (without CRC). Returns its length, 0 if unknown command. */
size_t proto_encode_request(const proto_request_t* request, uint8_t* packet, size_t packet_cap);

/** Parses a packet (CRC already stripped) into a request: checks the command and the payload
 *  length only. Returns PROTO_OK, PROTO_ERR_FRAME, PROTO_ERR_UNKNOWN_COMMAND or PROTO_ERR_LENGTH. */
proto_error_t proto_parse_request(const uint8_t* packet, size_t len, proto_request_t* request);

/** Checks a parsed request's arguments against the device limits: PROTO_ERR_CHANNEL,
 *  PROTO_ERR_ARGUMENT, PROTO_ERR_SETTING_KEY, PROTO_ERR_SETTING_VALUE or PROTO_OK. */
proto_error_t proto_check_request(const proto_request_t* request, const proto_limits_t* limits);

/* ---------------------------------------------------------------------------------------------
 * Replies and events (firmware builds, host parses)
 * ------------------------------------------------------------------------------------------- */

/** ACK packet (without CRC) into packet (PROTO_MAX_PACKET_NO_CRC bytes); returns its length, 0 if
 *  the payload is too long. */
size_t proto_build_ack(uint8_t* packet, uint8_t seq, uint8_t command, const uint8_t* payload, size_t payload_len);
/** ERROR packet without CRC (seq, type, command, code). Returns 4. */
size_t proto_build_error(uint8_t* packet, uint8_t seq, uint8_t command, uint8_t error);
/** EVENT packet; returns its length, 0 if the payload is too long. */
size_t proto_build_event(uint8_t* packet, uint8_t counter, uint8_t event, const uint8_t* payload, size_t payload_len);

/** Parses a reply/event packet (CRC stripped). PROTO_OK, PROTO_ERR_FRAME (too short or not a
 *  reply type). */
proto_error_t proto_parse_reply(const uint8_t* packet, size_t len, proto_reply_t* reply);

/** Payload encoders: write the fixed-size layout, return its size. */
size_t proto_encode_hello(const proto_hello_t* hello, uint8_t* out);
size_t proto_encode_status(const proto_status_t* status, uint8_t* out);
size_t proto_encode_channel_status(const proto_channel_status_t* status, uint8_t* out);
size_t proto_encode_setting(const proto_setting_t* setting, uint8_t* out);
size_t proto_encode_safety_event(const proto_safety_event_t* event, uint8_t* out);
size_t proto_encode_sync_event(const proto_sync_event_t* event, uint8_t* out);
size_t proto_encode_stage_status(const proto_stage_status_t* status, uint8_t* out);
size_t proto_encode_stage_event(const proto_stage_event_t* event, uint8_t* out);

/** Payload decoders: PROTO_OK or PROTO_ERR_LENGTH if len is not the layout's size. */
proto_error_t proto_decode_hello(const uint8_t* in, size_t len, proto_hello_t* hello);
proto_error_t proto_decode_status(const uint8_t* in, size_t len, proto_status_t* status);
proto_error_t proto_decode_channel_status(const uint8_t* in, size_t len, proto_channel_status_t* status);
proto_error_t proto_decode_setting(const uint8_t* in, size_t len, proto_setting_t* setting);
proto_error_t proto_decode_safety_event(const uint8_t* in, size_t len, proto_safety_event_t* event);
proto_error_t proto_decode_sync_event(const uint8_t* in, size_t len, proto_sync_event_t* event);
proto_error_t proto_decode_stage_status(const uint8_t* in, size_t len, proto_stage_status_t* status);
proto_error_t proto_decode_stage_event(const uint8_t* in, size_t len, proto_stage_event_t* event);

/** Short English names for logs and messages ("CRC", "TOO_HOT", ...); "?" if unknown. Host
 *  only: defined in names.c, which the firmware does not link (strings would cost AVR RAM). */
const char* proto_error_name(uint8_t error);
const char* proto_command_name(uint8_t command);
const char* proto_stage_result_name(uint8_t result);

#ifdef __cplusplus
}
#endif

#endif /* M23_FIRMWARE_PROTOCOL_PROTOCOL_H_ */
