/*
 * settings.h -- persistent settings in EEPROM with a layout version and a CRC-16.
 * The working copy in RAM is what the firmware uses; SETTINGS_SET changes it (validated by
 * proto_setting_check: bad values are rejected, never clamped), SETTINGS_SAVE writes it.
 * At boot an image with a wrong magic, version, size or CRC is ignored: defaults are used and
 * PROTO_FAULT_SETTINGS_DEFAULTED is raised.
 */
#ifndef M23_FIRMWARE_SETTINGS_H_
#define M23_FIRMWARE_SETTINGS_H_

#include <stdbool.h>
#include <stdint.h>

#include "firmware/protocol/protocol.h"

/** EEPROM layout version; bump when settings_t changes. */
#define SETTINGS_LAYOUT_VERSION 2u

/** The working copy. Fields read from interrupts are written with interrupts off. */
typedef struct settings {
  uint8_t channel_count;                      /**< channels installed, 1..64. */
  uint16_t comms_timeout_ms;                  /**< host silence that turns a lit LED off. */
  uint16_t max_on_ms;                         /**< longest time one LED may stay lit. */
  uint16_t duty_permille;                     /**< sustainable duty cycle per channel. */
  uint32_t thermal_capacity_ms;               /**< on-time a cold channel may bank. */
  uint16_t max_pulse_ms;                      /**< longest flash/shutter pulse. */
  uint8_t sync_active_low;                    /**< 1: X-sync contact closes to ground. */
  uint16_t azimuth_cdeg[PROTO_MAX_CHANNELS];  /**< nominal LED directions, 1/100 degree. */
  int16_t elevation_cdeg[PROTO_MAX_CHANNELS]; /**< nominal LED elevations, 1/100 degree. */
  uint32_t stage_steps_per_rev;               /**< motor steps per turn of the turntable. */
  uint16_t stage_max_speed_sps;               /**< cruise speed of a move, steps/s. */
  uint32_t stage_accel_sps2;                  /**< acceleration and deceleration, steps/s^2. */
  uint16_t stage_home_speed_sps;              /**< homing speed, steps/s. */
  uint32_t stage_home_timeout_ms;             /**< longest homing, ms. */
} settings_t;

/** The working copy (read-only outside settings.c). */
extern settings_t settings;

/** Loads the EEPROM image, or defaults. Returns true if the image was valid. */
bool settings_init(void);
/** Resets the working copy to the defaults (not saved). */
void settings_defaults(void);
/** Reads one value; PROTO_ERR_SETTING_KEY for an unknown key/index. */
proto_error_t settings_get(uint8_t key, uint8_t index, int32_t* value);
/** Checks and writes one value of the working copy. */
proto_error_t settings_set(uint8_t key, uint8_t index, int32_t value);
/** Writes the working copy to EEPROM and verifies it: PROTO_OK or PROTO_ERR_EEPROM. */
proto_error_t settings_save(void);

/** Increments and returns the boot counter kept in EEPROM beside the settings. */
uint32_t settings_count_boot(void);

#endif /* M23_FIRMWARE_SETTINGS_H_ */
