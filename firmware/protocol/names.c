/* names.c -- names of codes for host logs and error messages. Not linked into the firmware. */
#include "firmware/protocol/protocol.h"

const char* proto_error_name(uint8_t error) {
  switch (error) {
    case PROTO_OK: return "OK";
    case PROTO_ERR_FRAME: return "FRAME";
    case PROTO_ERR_CRC: return "CRC";
    case PROTO_ERR_OVERSIZE: return "OVERSIZE";
    case PROTO_ERR_RX_OVERFLOW: return "RX_OVERFLOW";
    case PROTO_ERR_UNKNOWN_COMMAND: return "UNKNOWN_COMMAND";
    case PROTO_ERR_LENGTH: return "LENGTH";
    case PROTO_ERR_CHANNEL: return "CHANNEL";
    case PROTO_ERR_ARGUMENT: return "ARGUMENT";
    case PROTO_ERR_TOO_HOT: return "TOO_HOT";
    case PROTO_ERR_SETTING_KEY: return "SETTING_KEY";
    case PROTO_ERR_SETTING_VALUE: return "SETTING_VALUE";
    case PROTO_ERR_EEPROM: return "EEPROM";
    case PROTO_ERR_BUSY: return "BUSY";
    case PROTO_ERR_INTERLOCK: return "INTERLOCK";
    case PROTO_ERR_NOT_HOMED: return "NOT_HOMED";
    default: return "?";
  }
}

const char* proto_command_name(uint8_t command) {
  switch (command) {
    case PROTO_CMD_HELLO: return "HELLO";
    case PROTO_CMD_SET_LED: return "SET_LED";
    case PROTO_CMD_ALL_OFF: return "ALL_OFF";
    case PROTO_CMD_ARM: return "ARM";
    case PROTO_CMD_PULSE: return "PULSE";
    case PROTO_CMD_STATUS: return "STATUS";
    case PROTO_CMD_SETTINGS_GET: return "SETTINGS_GET";
    case PROTO_CMD_SETTINGS_SET: return "SETTINGS_SET";
    case PROTO_CMD_SETTINGS_SAVE: return "SETTINGS_SAVE";
    case PROTO_CMD_SETTINGS_DEFAULTS: return "SETTINGS_DEFAULTS";
    case PROTO_CMD_CHANNEL_STATUS: return "CHANNEL_STATUS";
    case PROTO_CMD_STAGE_HOME: return "STAGE_HOME";
    case PROTO_CMD_STAGE_MOVE: return "STAGE_MOVE";
    case PROTO_CMD_STAGE_STATUS: return "STAGE_STATUS";
    default: return "?";
  }
}

const char* proto_stage_result_name(uint8_t result) {
  switch (result) {
    case PROTO_STAGE_RESULT_NONE: return "none";
    case PROTO_STAGE_RESULT_DONE: return "done";
    case PROTO_STAGE_RESULT_HOME_TIMEOUT: return "homing timed out";
    case PROTO_STAGE_RESULT_HOME_NOT_FOUND: return "no home switch within 1.125 turns";
    case PROTO_STAGE_RESULT_COMMS_TIMEOUT: return "stopped: the host fell silent";
    case PROTO_STAGE_RESULT_ALL_OFF: return "stopped by all-off";
    default: return "?";
  }
}
