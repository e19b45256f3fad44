/* settings.c -- EEPROM image: header, settings_t, CRC-16/CCITT-FALSE over header and body. */
#include "firmware/settings.h"

#include <avr/eeprom.h>
#include <avr/wdt.h>
#include <util/atomic.h>

#define SETTINGS_MAGIC 0x4C4Du /* "ML" */

typedef struct settings_header {
  uint16_t magic;
  uint8_t version;
  uint16_t size;
} settings_header_t;

/* EEPROM map: boot counter (u32 and its complement) at 0, settings image at 16. */
#define EE_BOOT_COUNT ((uint32_t*)0)
#define EE_BOOT_COUNT_INV ((uint32_t*)4)
#define EE_HEADER ((settings_header_t*)16)
#define EE_BODY ((uint8_t*)(16 + sizeof(settings_header_t)))
#define EE_CRC ((uint16_t*)(EE_BODY + sizeof(settings_t)))

settings_t settings;

static uint16_t image_crc(const settings_header_t* h, const settings_t* s) {
  uint16_t crc = PROTO_CRC16_INIT;
  const uint8_t* p = (const uint8_t*)h;
  for (uint8_t i = 0; i < sizeof *h; ++i) crc = proto_crc16_update(crc, p[i]);
  p = (const uint8_t*)s;
  for (uint16_t i = 0; i < sizeof *s; ++i) crc = proto_crc16_update(crc, p[i]);
  return crc;
}

void settings_defaults(void) {
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    settings.channel_count = PROTO_DEFAULT_CHANNEL_COUNT;
    settings.comms_timeout_ms = PROTO_DEFAULT_COMMS_TIMEOUT_MS;
    settings.max_on_ms = PROTO_DEFAULT_MAX_ON_MS;
    settings.duty_permille = PROTO_DEFAULT_DUTY_PERMILLE;
    settings.thermal_capacity_ms = PROTO_DEFAULT_THERMAL_CAPACITY_MS;
    settings.max_pulse_ms = PROTO_DEFAULT_MAX_PULSE_MS;
    settings.sync_active_low = PROTO_DEFAULT_SYNC_ACTIVE_LOW;
    settings.stage_steps_per_rev = PROTO_DEFAULT_STAGE_STEPS_PER_REV;
    settings.stage_max_speed_sps = PROTO_DEFAULT_STAGE_MAX_SPEED_SPS;
    settings.stage_accel_sps2 = PROTO_DEFAULT_STAGE_ACCEL_SPS2;
    settings.stage_home_speed_sps = PROTO_DEFAULT_STAGE_HOME_SPEED_SPS;
    settings.stage_home_timeout_ms = PROTO_DEFAULT_STAGE_HOME_TIMEOUT_MS;
  }
  for (uint8_t ch = 0; ch < PROTO_MAX_CHANNELS; ++ch) {
    settings.azimuth_cdeg[ch] = (uint16_t)proto_default_azimuth_cdeg(ch, PROTO_MAX_CHANNELS);
    settings.elevation_cdeg[ch] = PROTO_DEFAULT_LED_ELEVATION_CDEG;
  }
}

static bool image_valid(const settings_t* s) {
  /* The CRC could match a layout we no longer understand; values are checked again. */
  return proto_setting_check(PROTO_SETTING_CHANNEL_COUNT, 0, s->channel_count) == PROTO_OK &&
         proto_setting_check(PROTO_SETTING_COMMS_TIMEOUT_MS, 0, s->comms_timeout_ms) == PROTO_OK &&
         proto_setting_check(PROTO_SETTING_MAX_ON_MS, 0, s->max_on_ms) == PROTO_OK &&
         proto_setting_check(PROTO_SETTING_DUTY_PERMILLE, 0, s->duty_permille) == PROTO_OK &&
         proto_setting_check(PROTO_SETTING_THERMAL_CAPACITY_MS, 0, (int32_t)s->thermal_capacity_ms) == PROTO_OK &&
         proto_setting_check(PROTO_SETTING_MAX_PULSE_MS, 0, s->max_pulse_ms) == PROTO_OK &&
         proto_setting_check(PROTO_SETTING_SYNC_ACTIVE_LOW, 0, s->sync_active_low) == PROTO_OK &&
         proto_setting_check(PROTO_SETTING_STAGE_STEPS_PER_REV, 0, (int32_t)s->stage_steps_per_rev) == PROTO_OK &&
         proto_setting_check(PROTO_SETTING_STAGE_MAX_SPEED_SPS, 0, s->stage_max_speed_sps) == PROTO_OK &&
         proto_setting_check(PROTO_SETTING_STAGE_ACCEL_SPS2, 0, (int32_t)s->stage_accel_sps2) == PROTO_OK &&
         proto_setting_check(PROTO_SETTING_STAGE_HOME_SPEED_SPS, 0, s->stage_home_speed_sps) == PROTO_OK &&
         proto_setting_check(PROTO_SETTING_STAGE_HOME_TIMEOUT_MS, 0, (int32_t)s->stage_home_timeout_ms) == PROTO_OK;
}

bool settings_init(void) {
  settings_header_t h;
  eeprom_read_block(&h, EE_HEADER, sizeof h);
  if (h.magic == SETTINGS_MAGIC && h.version == SETTINGS_LAYOUT_VERSION && h.size == sizeof(settings_t)) {
    eeprom_read_block(&settings, EE_BODY, sizeof settings);
    if (eeprom_read_word(EE_CRC) == image_crc(&h, &settings) && image_valid(&settings)) {
      return true;
    }
  }
  settings_defaults();
  return false;
}

proto_error_t settings_get(uint8_t key, uint8_t index, int32_t* value) {
  const proto_error_t e = proto_setting_check(key, index, 0);
  if (e == PROTO_ERR_SETTING_KEY) return e;
  switch (key) {
    case PROTO_SETTING_CHANNEL_COUNT: *value = settings.channel_count; break;
    case PROTO_SETTING_COMMS_TIMEOUT_MS: *value = settings.comms_timeout_ms; break;
    case PROTO_SETTING_MAX_ON_MS: *value = settings.max_on_ms; break;
    case PROTO_SETTING_DUTY_PERMILLE: *value = settings.duty_permille; break;
    case PROTO_SETTING_THERMAL_CAPACITY_MS: *value = (int32_t)settings.thermal_capacity_ms; break;
    case PROTO_SETTING_MAX_PULSE_MS: *value = settings.max_pulse_ms; break;
    case PROTO_SETTING_SYNC_ACTIVE_LOW: *value = settings.sync_active_low; break;
    case PROTO_SETTING_LED_AZIMUTH_CDEG: *value = settings.azimuth_cdeg[index]; break;
    case PROTO_SETTING_LED_ELEVATION_CDEG: *value = settings.elevation_cdeg[index]; break;
    case PROTO_SETTING_STAGE_STEPS_PER_REV: *value = (int32_t)settings.stage_steps_per_rev; break;
    case PROTO_SETTING_STAGE_MAX_SPEED_SPS: *value = settings.stage_max_speed_sps; break;
    case PROTO_SETTING_STAGE_ACCEL_SPS2: *value = (int32_t)settings.stage_accel_sps2; break;
    case PROTO_SETTING_STAGE_HOME_SPEED_SPS: *value = settings.stage_home_speed_sps; break;
    case PROTO_SETTING_STAGE_HOME_TIMEOUT_MS: *value = (int32_t)settings.stage_home_timeout_ms; break;
    default: return PROTO_ERR_SETTING_KEY;
  }
  return PROTO_OK;
}

proto_error_t settings_set(uint8_t key, uint8_t index, int32_t value) {
  const proto_error_t e = proto_setting_check(key, index, value);
  if (e != PROTO_OK) return e;
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    switch (key) {
      case PROTO_SETTING_CHANNEL_COUNT: settings.channel_count = (uint8_t)value; break;
      case PROTO_SETTING_COMMS_TIMEOUT_MS: settings.comms_timeout_ms = (uint16_t)value; break;
      case PROTO_SETTING_MAX_ON_MS: settings.max_on_ms = (uint16_t)value; break;
      case PROTO_SETTING_DUTY_PERMILLE: settings.duty_permille = (uint16_t)value; break;
      case PROTO_SETTING_THERMAL_CAPACITY_MS: settings.thermal_capacity_ms = (uint32_t)value; break;
      case PROTO_SETTING_MAX_PULSE_MS: settings.max_pulse_ms = (uint16_t)value; break;
      case PROTO_SETTING_SYNC_ACTIVE_LOW: settings.sync_active_low = (uint8_t)value; break;
      case PROTO_SETTING_LED_AZIMUTH_CDEG: settings.azimuth_cdeg[index] = (uint16_t)value; break;
      case PROTO_SETTING_LED_ELEVATION_CDEG: settings.elevation_cdeg[index] = (int16_t)value; break;
      case PROTO_SETTING_STAGE_STEPS_PER_REV: settings.stage_steps_per_rev = (uint32_t)value; break;
      case PROTO_SETTING_STAGE_MAX_SPEED_SPS: settings.stage_max_speed_sps = (uint16_t)value; break;
      case PROTO_SETTING_STAGE_ACCEL_SPS2: settings.stage_accel_sps2 = (uint32_t)value; break;
      case PROTO_SETTING_STAGE_HOME_SPEED_SPS: settings.stage_home_speed_sps = (uint16_t)value; break;
      case PROTO_SETTING_STAGE_HOME_TIMEOUT_MS: settings.stage_home_timeout_ms = (uint32_t)value; break;
      default: break;
    }
  }
  return PROTO_OK;
}

static void write_block(const void* src, void* dst, uint16_t len) {
  const uint8_t* s = (const uint8_t*)src;
  uint8_t* d = (uint8_t*)dst;
  for (uint16_t i = 0; i < len; ++i) {
    wdt_reset(); /* each changed byte takes 3.3 ms */
    eeprom_update_byte(d + i, s[i]);
  }
}

proto_error_t settings_save(void) {
  const settings_header_t h = {SETTINGS_MAGIC, SETTINGS_LAYOUT_VERSION, sizeof(settings_t)};
  const uint16_t crc = image_crc(&h, &settings);
  write_block(&h, EE_HEADER, sizeof h);
  write_block(&settings, EE_BODY, sizeof settings);
  write_block(&crc, EE_CRC, sizeof crc);
  eeprom_busy_wait();
  /* Verify what is there now, the same way the next boot will. */
  settings_header_t back;
  eeprom_read_block(&back, EE_HEADER, sizeof back);
  if (back.magic != h.magic || back.version != h.version || back.size != h.size || eeprom_read_word(EE_CRC) != crc) {
    return PROTO_ERR_EEPROM;
  }
  const uint8_t* s = (const uint8_t*)&settings;
  for (uint16_t i = 0; i < sizeof settings; ++i) {
    if (eeprom_read_byte(EE_BODY + i) != s[i]) return PROTO_ERR_EEPROM;
  }
  return PROTO_OK;
}

uint32_t settings_count_boot(void) {
  uint32_t count = eeprom_read_dword(EE_BOOT_COUNT);
  if (count != ~eeprom_read_dword(EE_BOOT_COUNT_INV)) count = 0; /* blank or torn write */
  ++count;
  eeprom_update_dword(EE_BOOT_COUNT, count);
  eeprom_update_dword(EE_BOOT_COUNT_INV, ~count);
  return count;
}
