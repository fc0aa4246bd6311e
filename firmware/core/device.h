/* The device side of docs/wire-protocol.md: the session (HELLO, sequence numbers, versions),
 * the commands and their ACK/ERROR answers, the heartbeat, and the trial: the click logic
 * and the four PI loops every 100 us, streamed as SAMPLES, EVENT and SUMMARY frames.
 *
 * Two contexts, as on the board:
 *   device_tick()  the control period (a 10 kHz timer interrupt): reads the AFE, runs the
 *                  click logic and the loops, writes the voltages, queues the sample record;
 *   device_poll()  the main loop: decodes the host's frames and answers them, turns queued
 *                  records into frames, sends events, summaries and heartbeats.
 * They share single-producer single-consumer rings (records and events from the tick,
 * set-points to it); the main loop stops the tick (hal_tick_lock) only to end a trial
 * itself (ABORT, a link fault, a new HELLO). No dynamic memory: one static device. */
#ifndef DEVICE_H
#define DEVICE_H

#include <stddef.h>
#include <stdint.h>

#include "wire.h"

/* the figures of the last trial's control periods, in hal_cycles() units */
typedef struct {
    uint32_t trial_id;
    uint32_t periods;
    uint64_t total_sum, afe_sum; /* the whole tick, and its AFE calls (hal_read_*, hal_write_*) */
    uint32_t total_max, afe_max, core_max;
    uint32_t overruns;
} device_diag;

/* The stored plate (HELLO_INFO; the open-loop drive and the tuning use it) and the
 * capabilities; call once, before the tick starts. */
void device_init(const wire_plate *plate, uint32_t capabilities);
/* At most n records a SAMPLES frame, whatever CONFIGURE's samples_per_frame (fewer are
 * allowed): a platform whose link is slow per frame's worth of work (QEMU) keeps frames
 * coming often. */
void device_limit_records_per_frame(uint16_t n);
/* A new connection (TCP): the state before the first HELLO, any trial ended. */
void device_link_reset(void);

void device_tick(void);
/* the platform saw this period's work end after its deadline */
void device_tick_overrun(void);
/* the platform saw a whole period pass without its tick: the trial cannot go on */
void device_tick_lost(void);
void device_poll(void);

/* the byte link: received bytes in (main loop or interrupt), bytes to send out */
size_t device_rx_push(const uint8_t *data, size_t n); /* returns the bytes taken */
int device_rx_put(uint8_t byte);                      /* 0: the ring is full, byte lost */
uint32_t device_rx_free(void);
const uint8_t *device_tx_peek(uint32_t *n);
void device_tx_consume(uint32_t n);
int device_tx_get(uint8_t *byte);
uint32_t device_tx_used(void);

/* a trial is being streamed (from its ARM to its SUMMARY) */
int device_streaming(void);
/* the tick has a trial to run and room to queue its record: a platform that runs the ticks
 * as fast as possible (--speed max) runs one */
int device_tick_ready(void);
const device_diag *device_last_diag(void);

#endif
