/*
 * pins.h -- the light controller's pin map (ATmega328P, Arduino Nano/Uno pin names in brackets).
 * The one place that says which pin does what; the simulator harness (firmware/sim) includes it
 * too, so the symbolic part below must stay plain C without AVR headers.
 *
 * Reset behaviour: every AVR pin is a high-impedance input during and right after reset. The
 * board therefore carries a 10 k pull-up on 74HC595 /OE (outputs disabled: every LED dark) and
 * 10 k pull-downs on the flash and shutter opto-coupler inputs (not fired), a 10 k pull-up on the
 * stepper driver's /ENABLE (motor off) and 10 k pull-downs on STEP and DIR. The simulator models
 * exactly these resistors. Brown-out detection is set to 2.7 V by the fuses (main.c).
 *
 *   PD0 [D0]  RXD           UART from host (115200 8N1)
 *   PD1 [D1]  TXD           UART to host
 *   PD2 [D2]  X-SYNC in     INT0, internal pull-up; camera's X contact closes to ground
 *   PD4 [D4]  FLASH out     active high, to the opto-isolated hot-shoe / PC-sync trigger
 *   PD5 [D5]  SHUTTER out   active high, to the opto-isolated camera remote release
 *   PB0 [D8]  SR /OE        74HC595 pin 13, active low, external pull-up (all channels)
 *   PB1 [D9]  SR /SRCLR     74HC595 pin 10, active low, external pull-up
 *   PB2 [D10] SR RCLK       74HC595 pin 12, latch on rising edge
 *   PB3 [D11] SR SER        74HC595 pin 14 of the first register (MOSI, for a later SPI drive)
 *   PB5 [D13] SR SRCLK      74HC595 pin 11, shift on rising edge (SCK)
 *   PC0 [A0]  STAGE STEP    stepper driver STEP (A4988/DRV8825/TMC2208 style), a step per rising edge
 *   PC1 [A1]  STAGE DIR     stepper driver DIR, high = positive (counter-clockwise seen from above)
 *   PC2 [A2]  STAGE /ENABLE stepper driver /EN, active low, external pull-up (motor off in reset)
 *   PC3 [A3]  STAGE HOME    home switch in, internal pull-up; the switch closes to ground at home
 *
 * Chain: channel 0 is QA of the first register (nearest the AVR), channel 63 is QH of the eighth.
 * The firmware always shifts 64 bits, channel 63 first, so fewer installed registers also work.
 */
#ifndef M23_FIRMWARE_PINS_H_
#define M23_FIRMWARE_PINS_H_

/* Symbolic map: port letter and bit, usable from host code. */
#define PINS_SR_PORT_NAME 'B'
#define PINS_SR_OE_BIT 0
#define PINS_SR_CLR_BIT 1
#define PINS_SR_LATCH_BIT 2
#define PINS_SR_DATA_BIT 3
#define PINS_SR_CLOCK_BIT 5

#define PINS_TRIG_PORT_NAME 'D'
#define PINS_SYNC_BIT 2
#define PINS_FLASH_BIT 4
#define PINS_SHUTTER_BIT 5

#define PINS_STAGE_PORT_NAME 'C'
#define PINS_STAGE_STEP_BIT 0
#define PINS_STAGE_DIR_BIT 1
#define PINS_STAGE_ENABLE_BIT 2
#define PINS_STAGE_HOME_BIT 3

/** Length of the shift-register chain in bits. */
#define PINS_CHAIN_BITS 64

#ifdef __AVR__
#include <avr/io.h>
#define PINS_SR_PORT PORTB
#define PINS_SR_DDR DDRB
#define PINS_TRIG_PORT PORTD
#define PINS_TRIG_DDR DDRD
#define PINS_TRIG_PIN PIND
#define PINS_STAGE_PORT PORTC
#define PINS_STAGE_DDR DDRC
#define PINS_STAGE_PIN PINC
#endif

#endif /* M23_FIRMWARE_PINS_H_ */
