/* serial.c -- UART0 ring buffers and the real-time all-off byte. */
#include "firmware/serial.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/wdt.h>
#include <util/atomic.h>

#include "firmware/leds.h"
#include "firmware/protocol/protocol.h"
#include "firmware/stage.h"

#define RX_MASK (SERIAL_RX_SIZE - 1u)
#define TX_MASK (SERIAL_TX_SIZE - 1u)

static volatile uint8_t rx_buf[SERIAL_RX_SIZE];
static volatile uint8_t rx_head;
static volatile uint8_t rx_tail;
static volatile uint8_t tx_buf[SERIAL_TX_SIZE];
static volatile uint8_t tx_head;
static volatile uint8_t tx_tail;

static volatile uint16_t rx_overflows;
static volatile uint16_t rt_count;
static volatile uint8_t rt_pending;
/* 1 when the next byte starts a frame (after a delimiter, an all-off byte, or at boot). */
static volatile uint8_t rx_at_boundary = 1;

void serial_init(void) {
  const uint16_t ubrr = (uint16_t)(F_CPU / 8ul / PROTO_BAUD - 1ul);
  /* U2X before the divisor: same result on silicon, and simavr derives its byte time when
   * UBRR0L is written, so this order makes the simulated line run at the real rate. */
  UCSR0A = _BV(U2X0);
  UBRR0H = (uint8_t)(ubrr >> 8);
  UBRR0L = (uint8_t)ubrr;
  UCSR0C = _BV(UCSZ01) | _BV(UCSZ00); /* 8N1 */
  UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
}

ISR(USART_RX_vect) {
  const uint8_t status = UCSR0A;
  const uint8_t byte = UDR0;
  if (status & _BV(DOR0)) ++rx_overflows; /* the UART itself lost at least one byte */
  if (byte == PROTO_RT_ALL_OFF && rx_at_boundary) {
    leds_blank(); /* the real-time path: outputs off within a few cycles */
    stage_halt(PROTO_STAGE_RESULT_ALL_OFF);
    ++rt_count;
    ++rt_pending; /* the byte also goes through the ring, so that the main loop sees it in order */
  }
  rx_at_boundary = byte == PROTO_DELIMITER || (byte == PROTO_RT_ALL_OFF && rx_at_boundary);
  const uint8_t next = (uint8_t)((rx_head + 1u) & RX_MASK);
  if (next == rx_tail) {
    /* Counted, and rt_pending stays raised for a lost all-off byte: the main loop notices a
     * pending all-off with an empty ring and completes it (commands_poll). */
    ++rx_overflows;
    return;
  }
  rx_buf[rx_head] = byte;
  rx_head = next;
}

bool serial_read(uint8_t* byte) {
  if (rx_head == rx_tail) return false;
  *byte = rx_buf[rx_tail];
  rx_tail = (uint8_t)((rx_tail + 1u) & RX_MASK);
  return true;
}

bool serial_rx_available(void) {
  return rx_head != rx_tail;
}

ISR(USART_UDRE_vect) {
  if (tx_head == tx_tail) {
    UCSR0B &= (uint8_t)~_BV(UDRIE0);
    return;
  }
  UDR0 = tx_buf[tx_tail];
  tx_tail = (uint8_t)((tx_tail + 1u) & TX_MASK);
}

void serial_write(const uint8_t* data, uint8_t len) {
  for (uint8_t i = 0; i < len; ++i) {
    const uint8_t next = (uint8_t)((tx_head + 1u) & TX_MASK);
    while (next == tx_tail) wdt_reset(); /* the UDRE interrupt drains the ring */
    tx_buf[tx_head] = data[i];
    tx_head = next;
    UCSR0B |= _BV(UDRIE0);
  }
}

void serial_flush(void) {
  while (tx_head != tx_tail) wdt_reset();
}

uint16_t serial_rx_overflows(void) {
  uint16_t v;
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    v = rx_overflows;
  }
  return v;
}

uint16_t serial_rt_count(void) {
  uint16_t v;
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    v = rt_count;
  }
  return v;
}

uint8_t serial_rt_pending(void) {
  return rt_pending;
}

void serial_rt_consumed(void) {
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    if (rt_pending) --rt_pending;
  }
}
