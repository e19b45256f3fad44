/*
 * serial.h -- UART0 with interrupt-driven ring buffers.
 * Receive: a full ring never drops silently: every lost byte (ring full, or the UART's own
 * overrun) is counted and the frame it belonged to is answered PROTO_ERR_RX_OVERFLOW.
 * Transmit: serial_write blocks (feeding the watchdog) until there is room; it never drops.
 * The real-time all-off byte (PROTO_RT_ALL_OFF at a frame boundary) is acted on inside the receive
 * interrupt: the LED outputs are blanked before the byte reaches the ring.
 */
#ifndef M23_FIRMWARE_SERIAL_H_
#define M23_FIRMWARE_SERIAL_H_

#include <stdbool.h>
#include <stdint.h>

/** Receive ring size (power of two). Two maximum frames. */
#define SERIAL_RX_SIZE 128u
/** Transmit ring size (power of two). */
#define SERIAL_TX_SIZE 128u

/** 115200 8N1 with U2X (UBRR 16, +2.1 % baud error, as the Arduino boot loaders use). */
void serial_init(void);
/** Pops one received byte; false if the ring is empty. */
bool serial_read(uint8_t* byte);
/** True if bytes are waiting in the receive ring. */
bool serial_rx_available(void);
/** Queues bytes for transmission, waiting for room if needed. */
void serial_write(const uint8_t* data, uint8_t len);
/** Waits until the transmit ring is empty. */
void serial_flush(void);

/** Bytes lost since boot (ring full or UART overrun). */
uint16_t serial_rx_overflows(void);
/** Real-time all-off bytes seen since boot. */
uint16_t serial_rt_count(void);
/** Real-time all-off bytes blanked by the interrupt but not yet consumed from the ring. While
 *  this is non-zero the LED outputs must stay blanked (a later all-off supersedes). */
uint8_t serial_rt_pending(void);
/** Called by the main loop when it consumes an all-off byte from the ring. */
void serial_rt_consumed(void);

#endif /* M23_FIRMWARE_SERIAL_H_ */
