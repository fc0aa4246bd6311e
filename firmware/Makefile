# The reference firmware: make (both targets), make host, make stm32f405.
#
#   host       build/host/psychoclick-fw             the firmware as a POSIX process (TCP or pty)
#   stm32f405  build/stm32f405/psychoclick-fw.elf    Cortex-M4F, for the board or QEMU's netduinoplus2
#   lib        build/host/libpsychoclick_fw.so       the core and the plant for the tests (ctypes)
#   asan       build/host-asan/psychoclick-fw        the host build under ASan and UBSan
#   fuzz       build/host-asan/fuzz-frames           the seeded frame fuzzer, under ASan and UBSan
#   size       arm-none-eabi-size of the ELF, against the F405's 1 MB flash and 192 KB RAM
#
# Every object is compiled with -ffp-contract=off: no fused multiply-add, so the host and the
# Cortex-M4 build (whose FPU has VFMA) round every operation the same way.

BUILD ?= build
CC ?= cc
ARM_PREFIX ?= arm-none-eabi-
ARM_CC := $(ARM_PREFIX)gcc
ARM_SIZE := $(ARM_PREFIX)size

CORE := core/crc32.c core/slip.c core/wire.c core/text.c core/click.c core/control.c core/device.c
SIM := sim/seedtree.c sim/press.c sim/plant.c
HEADERS := $(wildcard core/*.h sim/*.h hal/*.h)

WARN := -std=c11 -Wall -Wextra -Werror -Wdouble-promotion -Wfloat-conversion -Wshadow
FP := -ffp-contract=off -fno-math-errno
HOST_CFLAGS := $(WARN) $(FP) -O2 -DFW_SIMULATION
SAN_CFLAGS := $(WARN) $(FP) -O1 -g -fno-omit-frame-pointer -fsanitize=address,undefined \
	-fno-sanitize-recover=all -DFW_SIMULATION
ARM_ARCH := -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard
ARM_CFLAGS := $(WARN) $(FP) $(ARM_ARCH) -O2 -ffunction-sections -fdata-sections \
	-DFW_SIMULATION
ARM_LDFLAGS := $(ARM_ARCH) -T stm32f405/stm32f405.ld -nostartfiles --specs=nano.specs \
	--specs=nosys.specs -Wl,--gc-sections -Wl,-Map=$(BUILD)/stm32f405/psychoclick-fw.map

.PHONY: all host stm32f405 lib asan fuzz size clean
all: host stm32f405

host: $(BUILD)/host/psychoclick-fw
lib: $(BUILD)/host/libpsychoclick_fw.so
asan: $(BUILD)/host-asan/psychoclick-fw
fuzz: $(BUILD)/host-asan/fuzz-frames
stm32f405: $(BUILD)/stm32f405/psychoclick-fw.elf size

$(BUILD)/host/psychoclick-fw: $(CORE) $(SIM) host/main.c $(HEADERS) Makefile
	@mkdir -p $(@D)
	$(CC) $(HOST_CFLAGS) -o $@ $(CORE) $(SIM) host/main.c -lm

$(BUILD)/host/libpsychoclick_fw.so: $(CORE) $(SIM) host/testlib.c $(HEADERS) Makefile
	@mkdir -p $(@D)
	$(CC) $(HOST_CFLAGS) -fPIC -shared -o $@ $(CORE) $(SIM) host/testlib.c -lm

$(BUILD)/host-asan/psychoclick-fw: $(CORE) $(SIM) host/main.c $(HEADERS) Makefile
	@mkdir -p $(@D)
	$(CC) $(SAN_CFLAGS) -o $@ $(CORE) $(SIM) host/main.c -lm

$(BUILD)/host-asan/fuzz-frames: $(CORE) $(SIM) host/fuzz.c host/testlib.c $(HEADERS) Makefile
	@mkdir -p $(@D)
	$(CC) $(SAN_CFLAGS) -o $@ $(CORE) $(SIM) host/testlib.c host/fuzz.c -lm

STM32 := stm32f405/startup.c stm32f405/main.c
$(BUILD)/stm32f405/psychoclick-fw.elf: $(CORE) $(SIM) $(STM32) stm32f405/stm32f405.ld stm32f405/regs.h \
	$(HEADERS) Makefile
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_CFLAGS) $(ARM_LDFLAGS) -o $@ $(CORE) $(SIM) $(STM32) -lm

size: $(BUILD)/stm32f405/psychoclick-fw.elf
	@$(ARM_SIZE) $<
	@$(ARM_SIZE) -A $< | awk '/^\.(isr_vector|text|rodata|data|bss|stack)/ { s[$$1] = $$2 } \
	  END { flash = s[".isr_vector"] + s[".text"] + s[".rodata"] + s[".data"]; \
	        ram = s[".data"] + s[".bss"] + s[".stack"]; \
	        printf "flash %d bytes of 1048576 (%.1f %%), RAM %d bytes of 196608 (%.1f %%; all in the 128 KB SRAM, the 64 KB CCM unused)\n", \
	        flash, 100 * flash / 1048576, ram, 100 * ram / 196608 }'

clean:
	rm -rf $(BUILD)
