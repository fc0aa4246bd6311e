/* The STM32F405 platform: the clock tree to 168 MHz, the control tick in the TIM2 update
 * interrupt at 10 kHz, the byte link on USART1 with interrupt-driven rings, a debug console
 * on USART2, and the cycle counter of the tick's busy figures. The plate behind the AFE half of the
 * HAL is the simulation (sim/plant.c); the ADC/DAC plan of a board's front-end is in
 * firmware/README.md.
 *
 * One ELF for the board and for QEMU's netduinoplus2 (an STM32F405 with no RCC model, whose
 * registers read 0): the firmware tells them apart by RCC_CR, which reads 0x83 or more
 * after a reset on silicon (HSION | HSIRDY), and then
 *   - the board: HSE (8 MHz) -> PLL -> 168 MHz, APB1 42 MHz (timers 84 MHz), APB2 84 MHz;
 *     DWT_CYCCNT counts core cycles; USART1 receives by DMA (DMA2 stream 5 channel 4) so
 *     that no byte is lost while the tick runs;
 *   - QEMU: the clocks are QEMU's (the core at 168 MHz, TIM2-5 count at 1 GHz of virtual
 *     time, which with -icount shift=0 is one count per instruction; QEMU has no DWT), TIM5
 *     is the cycle counter, and USART1
 *     receives by interrupt (QEMU models no DMA, and hands over a byte only once the last
 *     was read).
 *
 * The tick is TIM2 (84 MHz on the board, reload 8400). Not SysTick: under QEMU 7.2 with
 * -icount, a SysTick that wakes the core from WFI fires every other reload (measured: 200 us
 * for a 100 us reload), while TIM2 keeps its period (100.015 us) with -icount shift=0,sleep=off,
 * the mode the tests and the instruction counts use. A board with the analog front-end
 * moves the tick to the ADC's end of conversion, triggered by this timer (README).
 * USART1's transmit interrupt: on silicon TXE raises it; QEMU 7.2's USART model raises none
 * for TXE (its writes are synchronous), so there the main loop pends the same interrupt by
 * software while bytes wait.
 * Priorities: the tick above USART1 (the link): the tick is never delayed by the link; the
 * link's bytes wait in the USART (QEMU) or the DMA buffer (the board). */
#include <stdint.h>
#include <string.h>

#include "../core/device.h"
#include "../core/text.h"
#include "../hal/hal.h"
#include "regs.h"

#ifndef FW_HSE_HZ
#define FW_HSE_HZ 8000000u
#endif
#ifndef FW_BAUD
#define FW_BAUD 6000000u /* 600 kB/s: the full 10 kHz stream (403 kB/s) with room */
#endif
#define DEBUG_BAUD 115200u
#define CORE_HZ 168000000u
#define APB1_HZ 42000000u
#define APB2_HZ 84000000u
#define TIMER_HZ_BOARD 84000000u  /* APB1 x 2 */
#define TIMER_HZ_QEMU 1000000000u  /* QEMU's stm32f2xx_timer */
#define TICK_PRIORITY 0x10u  /* BASEPRI can mask it (priority 0 cannot be) */
#define LINK_PRIORITY 0x40u
#define DMA_RX 1024u

static int qemu, clock_source; /* 0 QEMU, 1 HSE PLL, 2 HSI PLL, 3 HSI (PLL failed) */
static uint32_t period_cycles;
static volatile uint32_t millis, tick_div, tick_entry, last_entry;
static uint8_t dma_rx[DMA_RX];
static uint32_t dma_pos;

/* ---- clocks ---- */

static int wait_set(volatile uint32_t *reg, uint32_t mask, uint32_t want)
{
    for (uint32_t i = 0; i < 1000000u; i++)
        if ((*reg & mask) == want)
            return 1;
    return 0;
}

static void clock_init(void)
{
    if (RCC_CR == 0) {
        qemu = 1; /* no RCC: QEMU's netduinoplus2 */
        clock_source = 0;
        return;
    }
    uint32_t src;
    RCC_CR |= RCC_CR_HSEON;
    if (wait_set(&RCC_CR, RCC_CR_HSERDY, RCC_CR_HSERDY)) {
        /* HSE / M = 1 MHz, x N = 336 MHz VCO, / P = 2: 168 MHz; / Q = 7: 48 MHz (USB) */
        src = (FW_HSE_HZ / 1000000u) | (336u << 6) | (0u << 16) | (1u << 22) | (7u << 24);
        clock_source = 1;
    } else {
        src = 16u | (336u << 6) | (0u << 16) | (0u << 22) | (7u << 24);
        clock_source = 2;
    }
    RCC_PLLCFGR = src;
    /* AHB / 1, APB1 / 4 (42 MHz), APB2 / 2 (84 MHz); 5 flash wait states at 168 MHz, 3.3 V */
    RCC_CFGR = (RCC_CFGR & ~0xFCF0u) | (5u << 10) | (4u << 13);
    FLASH_ACR = 5u | (1u << 8) | (1u << 9) | (1u << 10);
    RCC_CR |= RCC_CR_PLLON;
    if (!wait_set(&RCC_CR, RCC_CR_PLLRDY, RCC_CR_PLLRDY)) {
        clock_source = 3;
        return;
    }
    RCC_CFGR = (RCC_CFGR & ~3u) | 2u;
    wait_set(&RCC_CFGR, 0xCu, 0x8u);
}

/* ---- the HAL's platform half ---- */

uint32_t hal_millis(void) { return millis; }

uint32_t hal_cycles(void) { return qemu ? TIM_CNT(TIM5_BASE) : DWT_CYCCNT; }

/* one cycle (one instruction under QEMU's -icount shift=0) at 168 MHz: the busy figures
 * are the board's time at one instruction per cycle */
uint32_t hal_cycles_per_us(void) { return CORE_HZ / 1000000u; }

uint32_t hal_tick_stamp(void) { return tick_entry; }

void hal_link_kick(void)
{
    BITBAND(&USART_CR1(USART1_BASE), USART_CR1_TXEIE_BIT) = 1;
    if (qemu)
        NVIC_ISPR(IRQ_USART1 / 32) = 1u << (IRQ_USART1 % 32);
}

/* BASEPRI masks the tick (and the link) but keeps a tick that comes meanwhile pending */
void hal_tick_lock(void)
{
    __asm__ __volatile__("msr basepri, %0\n\tisb" : : "r"(TICK_PRIORITY) : "memory");
}

void hal_tick_unlock(void) { __asm__ __volatile__("msr basepri, %0" : : "r"(0u) : "memory"); }

const char *hal_firmware_id(void)
{
    return qemu ? "psychoclick-fw/stm32f405 (qemu)" : "psychoclick-fw/stm32f405";
}

/* ---- interrupts ---- */

void TIM2_IRQHandler(void)
{
    uint32_t now = hal_cycles();
    TIM_SR(TIM2_BASE) = 0; /* UIF is rc_w0 */
    tick_entry = now;
    /* a whole period without a tick (the last one ran past the next): that period is lost */
    if (last_entry && now - last_entry > period_cycles + period_cycles / 2)
        device_tick_lost();
    last_entry = now;
    if (++tick_div == 10) {
        tick_div = 0;
        millis++;
    }
    device_tick();
    if (TIM_SR(TIM2_BASE) & 1u)
        device_tick_overrun(); /* the next period began before this one's work ended */
}

static uint32_t rx_lost;

void USART1_IRQHandler(void)
{
    uint32_t sr = USART_SR(USART1_BASE);
    if (sr & (USART_SR_RXNE | USART_SR_ORE)) {
        uint8_t b = (uint8_t)USART_DR(USART1_BASE); /* SR then DR clears RXNE and ORE */
        if (!device_rx_put(b))
            rx_lost++;
    }
    if (USART_CR1(USART1_BASE) & (1u << USART_CR1_TXEIE_BIT)) {
        /* a few bytes per entry: one on silicon (TXE clears), more under QEMU (TXE stays) */
        for (int i = 0; i < 64 && (USART_SR(USART1_BASE) & USART_SR_TXE); i++) {
            uint8_t b;
            if (!device_tx_get(&b)) {
                BITBAND(&USART_CR1(USART1_BASE), USART_CR1_TXEIE_BIT) = 0;
                break;
            }
            USART_DR(USART1_BASE) = b;
        }
    }
}

/* ---- peripherals ---- */

static void gpio_af7(uint32_t pin)
{
    GPIO_MODER(GPIOA_BASE) = (GPIO_MODER(GPIOA_BASE) & ~(3u << (2 * pin))) | (2u << (2 * pin));
    GPIO_OSPEEDR(GPIOA_BASE) |= 3u << (2 * pin);
    if (pin < 8)
        GPIO_AFRL(GPIOA_BASE) = (GPIO_AFRL(GPIOA_BASE) & ~(15u << (4 * pin))) | (7u << (4 * pin));
    else
        GPIO_AFRH(GPIOA_BASE) =
            (GPIO_AFRH(GPIOA_BASE) & ~(15u << (4 * (pin - 8)))) | (7u << (4 * (pin - 8)));
}

static void peripherals_init(void)
{
    RCC_AHB1ENR |= (1u << 0) | (1u << 22);             /* GPIOA, DMA2 */
    RCC_APB1ENR |= (1u << 0) | (1u << 3) | (1u << 17); /* TIM2, TIM5, USART2 */
    RCC_APB2ENR |= 1u << 4;                            /* USART1 */
    gpio_af7(9);  /* USART1 TX */
    gpio_af7(10); /* USART1 RX */
    GPIO_PUPDR(GPIOA_BASE) |= 1u << (2 * 10);
    gpio_af7(2); /* USART2 TX: the debug console */
    /* USART1, 8N1, oversampling by 8: BRR = mantissa << 4 | eighths of f / (8 baud) */
    uint32_t d = (APB2_HZ + FW_BAUD / 2) / FW_BAUD;
    USART_BRR(USART1_BASE) = ((d >> 3) << 4) | (d & 7u);
    if (qemu) {
        USART_CR1(USART1_BASE) = USART_CR1_OVER8 | USART_CR1_UE | USART_CR1_TE | USART_CR1_RE |
                                 USART_CR1_RXNEIE;
    } else {
        DMA_SxCR(DMA2_BASE, 5) = 0;
        wait_set(&DMA_SxCR(DMA2_BASE, 5), 1u, 0u);
        DMA_SxPAR(DMA2_BASE, 5) = (uint32_t)(uintptr_t)&USART_DR(USART1_BASE);
        DMA_SxM0AR(DMA2_BASE, 5) = (uint32_t)(uintptr_t)dma_rx;
        DMA_SxNDTR(DMA2_BASE, 5) = DMA_RX;
        /* channel 4, memory increment, circular, peripheral -> memory, bytes */
        DMA_SxCR(DMA2_BASE, 5) = (4u << 25) | (1u << 10) | (1u << 8) | 1u;
        USART_CR3(USART1_BASE) |= USART_CR3_DMAR;
        USART_CR1(USART1_BASE) = USART_CR1_OVER8 | USART_CR1_UE | USART_CR1_TE | USART_CR1_RE;
    }
    USART_BRR(USART2_BASE) = (APB1_HZ + DEBUG_BAUD / 2) / DEBUG_BAUD;
    USART_CR1(USART2_BASE) = USART_CR1_UE | USART_CR1_TE;
    /* the cycle counter */
    if (qemu) {
        TIM_PSC(TIM5_BASE) = 0;
        TIM_ARR(TIM5_BASE) = 0xFFFFFFFFu;
        TIM_EGR(TIM5_BASE) = 1;
        TIM_CR1(TIM5_BASE) = 1;
    } else {
        DEMCR |= 1u << 24;
        DWT_CYCCNT = 0;
        DWT_CTRL |= 1u;
    }
    /* the tick: TIM2's update at 10 kHz */
    uint32_t timer_hz = qemu ? TIMER_HZ_QEMU : TIMER_HZ_BOARD;
    period_cycles = qemu ? TIMER_HZ_QEMU / 10000u : CORE_HZ / 10000u;
    TIM_PSC(TIM2_BASE) = 0;
    TIM_ARR(TIM2_BASE) = timer_hz / 10000u - 1u;
    TIM_EGR(TIM2_BASE) = 1;
    TIM_SR(TIM2_BASE) = 0;
    TIM_DIER(TIM2_BASE) = 1;
    NVIC_IPR8(IRQ_TIM2) = TICK_PRIORITY;
    NVIC_IPR8(IRQ_USART1) = LINK_PRIORITY;
    NVIC_ISER(IRQ_USART1 / 32) = 1u << (IRQ_USART1 % 32);
    NVIC_ISER(IRQ_TIM2 / 32) = 1u << (IRQ_TIM2 % 32);
    TIM_CR1(TIM2_BASE) = 1;
}

/* the DMA's circular buffer into the device's receive ring (the board) */
static void dma_rx_poll(void)
{
    uint32_t w = DMA_RX - DMA_SxNDTR(DMA2_BASE, 5);
    if (w >= DMA_RX)
        return;
    while (dma_pos != w && device_rx_free()) {
        device_rx_put(dma_rx[dma_pos]);
        dma_pos = (dma_pos + 1) % DMA_RX;
    }
}

/* ---- the debug console: a line per trial, polled out of a small ring ---- */

static char dbg[1024];
static uint32_t dbg_head, dbg_tail;

static void dbg_puts(const char *s)
{
    while (*s && dbg_head - dbg_tail < sizeof dbg)
        dbg[dbg_head++ % sizeof dbg] = *s++;
}

static void dbg_poll(void)
{
    while (dbg_tail != dbg_head && (USART_SR(USART2_BASE) & USART_SR_TXE))
        USART_DR(USART2_BASE) = (uint8_t)dbg[dbg_tail++ % sizeof dbg];
}

static void report_trial(void)
{
    const device_diag *d = device_last_diag();
    uint32_t n = d->periods ? d->periods : 1;
    const char *unit = qemu ? " instructions" : " cycles";
    text t;
    text_init(&t);
    text_s(text_u(text_s(text_u(text_s(&t, "trial "), d->trial_id), ": "), d->periods), " periods; tick mean ");
    text_s(text_u(text_s(text_u(&t, d->total_sum / n), " max "), d->total_max), unit);
    dbg_puts(t.buf);
    text_init(&t);
    text_s(text_u(text_s(text_u(text_s(&t, "; AFE mean "), d->afe_sum / n), " max "), d->afe_max), ";");
    text_s(text_u(text_s(text_u(text_s(&t, " core mean "), (d->total_sum - d->afe_sum) / n), " max "),
                  d->core_max), "; ");
    text_s(text_u(&t, d->overruns), " overruns\r\n");
    dbg_puts(t.buf);
}

int main(void)
{
    clock_init();
    static const wire_plate paper = {{{34100.0, 440.0, 2 * 1.4 / 60, 0.007},
                                      {34250.0, 377.0, 2 * 1.2 / 60, 0.007}}};
    device_init(&paper, CAP_SIMULATION | CAP_LIVE_SETPOINT | CAP_OPEN_LOOP | CAP_SETPOINT_CHANNEL);
    if (qemu)
        /* each byte QEMU sends costs the host a system call: frames of 25 records (a 1 KB
         * frame, 2.5 ms of samples) keep coming within the host's 1 s timeout even when
         * QEMU runs 10 times slower than real time on a loaded machine */
        device_limit_records_per_frame(25);
    peripherals_init();
    static const char *const sources[4] = {"QEMU's fixed clocks", "HSE PLL, 168 MHz",
                                           "HSI PLL, 168 MHz", "HSI 16 MHz: the PLL did not lock"};
    text t;
    text_init(&t);
    text_s(text_s(text_s(&t, "psychoclick-fw/stm32f405: "), sources[clock_source]),
           "; tick TIM2 10 kHz; link USART1\r\n");
    dbg_puts(t.buf);
    int was_streaming = 0;
    for (;;) {
        if (!qemu)
            dma_rx_poll();
        device_poll();
        int streaming = device_streaming();
        if (was_streaming && !streaming)
            report_trial();
        was_streaming = streaming;
        dbg_poll();
        if (qemu && device_tx_used()) {
            hal_link_kick(); /* QEMU: no TXE interrupt, the main loop pends it */
            continue;
        }
        __asm__ __volatile__("wfi");
    }
}
