/* STM32F405RG/VG: 1 MB flash at 0x08000000, 128 KB SRAM at 0x20000000 (112 + 16 KB), 64 KB
 * core-coupled memory at 0x10000000 (CPU only). Everything, the stack included, is in SRAM:
 * QEMU 7.2's netduinoplus2 maps no CCM, and the firmware needs under 100 KB. */
ENTRY(Reset_Handler)

MEMORY
{
  FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 1024K
  SRAM  (rwx) : ORIGIN = 0x20000000, LENGTH = 128K
  CCM   (rw)  : ORIGIN = 0x10000000, LENGTH = 64K
}

_stack_size = 16K;

SECTIONS
{
  .isr_vector : { KEEP(*(.isr_vector)) } > FLASH
  .text : { *(.text*) *(.glue_7) *(.glue_7t) } > FLASH
  .rodata : { . = ALIGN(4); *(.rodata*) . = ALIGN(4); } > FLASH
  .ARM.exidx : { *(.ARM.exidx* .gnu.linkonce.armexidx.*) } > FLASH
  _sidata = LOADADDR(.data);
  .data : { . = ALIGN(4); _sdata = .; *(.data*) . = ALIGN(4); _edata = .; } > SRAM AT > FLASH
  .bss (NOLOAD) : { . = ALIGN(4); _sbss = .; *(.bss*) *(COMMON) . = ALIGN(4); _ebss = .; } > SRAM AT > SRAM
  end = .;
  .stack (NOLOAD) : { . = ALIGN(8); _sstack = .; . = . + _stack_size; _estack = .; } > SRAM AT > SRAM
}
