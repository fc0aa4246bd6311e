/* The hardware abstraction layer: everything the portable core (core/) asks of a board.
 *
 * Two halves, implemented separately:
 *
 *  - the analog front-end (AFE), called from the 10 kHz control tick only, in this order
 *    every period k: hal_read_force(), hal_read_velocities(), then hal_write_voltages().
 *    The velocities are the demodulated (d,q) phasors U[k] measured at the start of the
 *    period, the voltages V[k] are held over [kT, (k+1)T] (zero-order hold). sim/plant.c
 *    implements it with the averaged two-mode plate, the finger and the force sensor as
 *    psychoclick simulates them; on a board it is the ADC/DAC plan of firmware/README.md.
 *
 *  - the platform: time, the tick, the byte link. host/ (POSIX: TCP or a pty, a monotonic
 *    clock), stm32f405/ (TIM2 at 10 kHz, USART1, DWT or QEMU's timer as cycle counter) and
 *    host/testlib.c (a clock the tests set) implement it.
 *
 * The tick is device_tick() (core/device.h), called by the platform every 100 us (a timer
 * interrupt on the board); everything else of the core runs in device_poll(), the main
 * loop. Bytes from the wire go into device_rx_push(); bytes to the wire come out of
 * device_tx_peek()/device_tx_consume(), and the core calls hal_link_kick() after queueing.
 */
#ifndef HAL_H
#define HAL_H

#include <stddef.h>
#include <stdint.h>

/* ---- analog front-end (tick context) ---- */

/* The normal force in N, calibrated. Returns 0, or nonzero if the sensor failed (an ADC
 * overrun, a reading out of the converter's range): the core then sends ERROR sensor and
 * ends the trial. */
int hal_read_force(float *force_n);
/* U_Bd, U_Bq, U_Ld, U_Lq in m/s, the lock-in outputs for this period. */
void hal_read_velocities(float u_m_s[4]);
/* V_Bd, V_Bq, V_Ld, V_Lq in V, applied from now to the next tick (a mode whose drive is
 * off gets 0 V: with the computation delay, one period after it was switched off). */
void hal_write_voltages(const float v_v[4]);

/* ---- platform ---- */

/* Milliseconds since start, wrapping (heartbeats, the partial-frame timeout, uptime). */
uint32_t hal_millis(void);
/* A free-running cycle counter (wrapping) and its rate: the control tick's busy figures. */
uint32_t hal_cycles(void);
uint32_t hal_cycles_per_us(void);
/* When this control period was due to start, in hal_cycles() units (a frame's lateness is
 * measured from its last sample's): the interrupt's entry on a board, the schedule on a
 * host that paces itself. */
uint32_t hal_tick_stamp(void);
/* Bytes were queued for the wire (the board enables its transmit interrupt). */
void hal_link_kick(void);
/* Keep the tick from running while the main loop changes what it reads (a trial that
 * ends from the main loop); unlock lets it run again. Nesting is not needed. */
void hal_tick_lock(void);
void hal_tick_unlock(void);
/* The firmware's name in HELLO_INFO, e.g. "psychoclick-fw/host (max)" (<= 32 bytes). */
const char *hal_firmware_id(void);

/* ---- simulation (sim/plant.c; only where FW_SIMULATION is defined) ---- */
#ifdef FW_SIMULATION
#include "../sim/plant.h"
#endif

#endif
