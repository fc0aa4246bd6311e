/* The few STM32F405 and Cortex-M4 registers the firmware touches (RM0090, PM0214), by
 * address: no vendor headers needed. */
#ifndef REGS_H
#define REGS_H

#include <stdint.h>

#define REG(addr) (*(volatile uint32_t *)(uintptr_t)(addr))
/* the bit-band alias of one bit of a peripheral register: an atomic single-bit write */
#define BITBAND(addr, bit) REG(0x42000000u + (((uintptr_t)(addr) - 0x40000000u) * 32u) + (bit) * 4u)

/* RCC */
#define RCC_BASE 0x40023800u
#define RCC_CR REG(RCC_BASE + 0x00)
#define RCC_PLLCFGR REG(RCC_BASE + 0x04)
#define RCC_CFGR REG(RCC_BASE + 0x08)
#define RCC_AHB1ENR REG(RCC_BASE + 0x30)
#define RCC_APB1ENR REG(RCC_BASE + 0x40)
#define RCC_APB2ENR REG(RCC_BASE + 0x44)
#define RCC_CR_HSION (1u << 0)
#define RCC_CR_HSIRDY (1u << 1)
#define RCC_CR_HSEON (1u << 16)
#define RCC_CR_HSERDY (1u << 17)
#define RCC_CR_PLLON (1u << 24)
#define RCC_CR_PLLRDY (1u << 25)

/* flash interface */
#define FLASH_ACR REG(0x40023C00u)

/* GPIO */
#define GPIOA_BASE 0x40020000u
#define GPIO_MODER(b) REG((b) + 0x00)
#define GPIO_OSPEEDR(b) REG((b) + 0x08)
#define GPIO_PUPDR(b) REG((b) + 0x0C)
#define GPIO_AFRL(b) REG((b) + 0x20)
#define GPIO_AFRH(b) REG((b) + 0x24)

/* USART (SR, DR, BRR, CR1, CR2, CR3) */
#define USART1_BASE 0x40011000u
#define USART2_BASE 0x40004400u
#define USART_SR(b) REG((b) + 0x00)
#define USART_DR(b) REG((b) + 0x04)
#define USART_BRR(b) REG((b) + 0x08)
#define USART_CR1(b) REG((b) + 0x0C)
#define USART_CR3(b) REG((b) + 0x14)
#define USART_SR_ORE (1u << 3)
#define USART_SR_RXNE (1u << 5)
#define USART_SR_TXE (1u << 7)
#define USART_CR1_RE (1u << 2)
#define USART_CR1_TE (1u << 3)
#define USART_CR1_RXNEIE (1u << 5)
#define USART_CR1_TXEIE_BIT 7u
#define USART_CR1_UE (1u << 13)
#define USART_CR1_OVER8 (1u << 15)
#define USART_CR3_DMAR (1u << 6)

/* DMA2 stream 5, channel 4: USART1_RX */
#define DMA2_BASE 0x40026400u
#define DMA_SxCR(b, s) REG((b) + 0x10 + 0x18 * (s))
#define DMA_SxNDTR(b, s) REG((b) + 0x14 + 0x18 * (s))
#define DMA_SxPAR(b, s) REG((b) + 0x18 + 0x18 * (s))
#define DMA_SxM0AR(b, s) REG((b) + 0x1C + 0x18 * (s))

/* general-purpose timers TIM2 (the tick) and TIM5 (QEMU's cycle counter), 32-bit */
#define TIM2_BASE 0x40000000u
#define TIM5_BASE 0x40000C00u
#define TIM_CR1(b) REG((b) + 0x00)
#define TIM_DIER(b) REG((b) + 0x0C)
#define TIM_SR(b) REG((b) + 0x10)
#define TIM_EGR(b) REG((b) + 0x14)
#define TIM_CNT(b) REG((b) + 0x24)
#define TIM_PSC(b) REG((b) + 0x28)
#define TIM_ARR(b) REG((b) + 0x2C)

/* Cortex-M4 system */
#define SCB_VTOR REG(0xE000ED08u)
#define SCB_CPACR REG(0xE000ED88u)
#define DEMCR REG(0xE000EDFCu)
#define DWT_CTRL REG(0xE0001000u)
#define DWT_CYCCNT REG(0xE0001004u)
#define NVIC_ISER(n) REG(0xE000E100u + 4u * (n))
#define NVIC_ISPR(n) REG(0xE000E200u + 4u * (n))
#define NVIC_ICER(n) REG(0xE000E180u + 4u * (n))
#define NVIC_IPR8(irq) (*(volatile uint8_t *)(uintptr_t)(0xE000E400u + (irq)))

#define IRQ_TIM2 28u
#define IRQ_USART1 37u

#endif
