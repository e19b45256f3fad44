/*
 * main.c -- light controller firmware for an ATmega328P at 16 MHz.
 * Subsystems: serial (UART rings), commands (protocol), control (light state), leds (74HC595
 * chain), trigger (flash, shutter, X-sync), stage (the turntable's stepper and home switch),
 * settings (EEPROM), safety (watchdog, tick, thermal), report (outgoing frames). Pin map: pins.h. Protocol:
 * protocol/protocol.h, docs/protocol.md.
 */
#include <avr/interrupt.h>
#include <avr/io.h> /* also declares FUSES (avr/fuse.h must not come first) */
#include <avr/sleep.h>

#include "firmware/commands.h"
#include "firmware/control.h"
#include "firmware/leds.h"
#include "firmware/safety.h"
#include "firmware/serial.h"
#include "firmware/settings.h"
#include "firmware/stage.h"
#include "firmware/trigger.h"

/* External 16 MHz crystal, brown-out reset at 2.7 V (outputs off on brown-out: reset is dark),
 * SPI programming on, no boot loader reset vector (program with an ISP). */
FUSES = {
    .low = 0xFF,      /* CKSEL=1111 full-swing crystal, SUT=11 */
    .high = 0xD9,     /* SPIEN, BOOTRST off */
    .extended = 0xFD, /* BODLEVEL=101: 2.7 V */
};

int main(void) {
  const uint8_t reset_cause = safety_reset_cause();
  leds_init(); /* outputs off before anything else takes time */
  trigger_init();
  stage_init(); /* motor off */
  const bool loaded = settings_init();
  const uint32_t boots = settings_count_boot();
  serial_init();
  control_init();
  commands_init(boots, reset_cause, !loaded);
  safety_init();
  set_sleep_mode(SLEEP_MODE_IDLE);
  sei();
  commands_send_boot();

  for (;;) {
    safety_feed();
    commands_poll();
    control_poll();
    stage_poll();
    /* Sleep until the next interrupt (at the latest the 1 kHz tick) if there is nothing to do;
     * sei followed by sleep is atomic on the AVR, so no wake-up is lost. */
    cli();
    if (!serial_rx_available() && control_idle() && stage_idle() && !serial_rt_pending()) {
      sleep_enable();
      sei();
      sleep_cpu();
      sleep_disable();
    }
    sei();
  }
}
