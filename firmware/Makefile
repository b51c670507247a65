# hsp-kit firmware: robot and RF controller images (avr-gcc, avr-libc), the shared protocol code as
# a native shared library (for the ctypes golden-vector tests) and the simavr harness (hsp_sim).
#   make                 everything into $(BUILD) (default firmware/build)
#   make BUILD=/tmp/x    elsewhere (the tests build into a temporary directory)
#   make flash-robot PORT=/dev/ttyUSB0 | flash-rfctl | fuses    see docs/firmware.md
#   make serial SERIAL=48530002          a robot's 32-bit factory serial into its EEPROM (once per board)
BUILD   ?= build
MCU     ?= atmega328p
F_CPU   ?= 16000000UL
WATCHDOG_MS ?= 1000
CC_AVR  ?= avr-gcc
OBJCOPY ?= avr-objcopy
SIZE    ?= avr-size
CC      ?= cc
PROGRAMMER ?= usbasp
PORT    ?= usb
AVRDUDE ?= avrdude

AVR_CFLAGS = -mmcu=$(MCU) -DF_CPU=$(F_CPU) -Os -std=gnu99 -Wall -Wextra -Werror -ffunction-sections \
             -fdata-sections -Icommon
# simavr 1.6 loads .data wrongly unless the (unused) .mmcu section sits where it expects it
AVR_LDFLAGS = -mmcu=$(MCU) -Wl,--gc-sections -Wl,--section-start=.mmcu=0x910000

COMMON_AVR = common/hsp_proto.c common/uart.c common/sx1278.c common/tick.c
HDRS = common/hsp_proto.h common/board.h common/uart.h common/sx1278.h common/tick.h

SIMAVR_CFLAGS := $(shell pkg-config --cflags simavr 2>/dev/null || echo -I/usr/include/simavr)
SIMAVR_LIBS   := $(shell pkg-config --libs simavr 2>/dev/null || echo -lsimavr) -lelf -lm

.PHONY: all avr host sim clean flash-robot flash-rfctl fuses size serial

all: avr host sim
avr: $(BUILD)/robot.hex $(BUILD)/rfctl.hex
host: $(BUILD)/libhsp_proto.so
sim: $(BUILD)/hsp_sim

$(BUILD):
	mkdir -p $(BUILD)

$(BUILD)/robot.elf: robot/main.c $(COMMON_AVR) $(HDRS) Makefile | $(BUILD)
	$(CC_AVR) $(AVR_CFLAGS) -DWATCHDOG_MS=$(WATCHDOG_MS)UL robot/main.c $(COMMON_AVR) \
	    $(AVR_LDFLAGS) -o $@
	$(SIZE) $@

$(BUILD)/rfctl.elf: rfctl/main.c $(COMMON_AVR) $(HDRS) Makefile | $(BUILD)
	$(CC_AVR) $(AVR_CFLAGS) rfctl/main.c $(COMMON_AVR) $(AVR_LDFLAGS) -o $@
	$(SIZE) $@

$(BUILD)/%.hex: $(BUILD)/%.elf
	$(OBJCOPY) -O ihex -j .text -j .data $< $@

$(BUILD)/libhsp_proto.so: common/hsp_proto.c common/hsp_proto.h Makefile | $(BUILD)
	$(CC) -O2 -std=c99 -Wall -Wextra -Werror -shared -fPIC -Icommon common/hsp_proto.c -o $@

$(BUILD)/hsp_sim: sim/hsp_sim.c Makefile | $(BUILD)
	$(CC) -O2 -std=gnu99 -Wall -Wextra $(SIMAVR_CFLAGS) sim/hsp_sim.c -o $@ $(SIMAVR_LIBS)

size: $(BUILD)/robot.elf $(BUILD)/rfctl.elf
	$(SIZE) -C --mcu=$(MCU) $^

# ATmega328P, 16 MHz external crystal: lfuse 0xFF (low-power crystal 8-16 MHz, 16K CK + 65 ms, no CKDIV8),
# hfuse 0xD1 (SPIEN, no bootloader, EESAVE on: the EEPROM boot counter survives reflashing), efuse 0xFD (brown-out at 2.7 V)
fuses:
	$(AVRDUDE) -c $(PROGRAMMER) -P $(PORT) -p m328p -U lfuse:w:0xFF:m -U hfuse:w:0xD1:m -U efuse:w:0xFD:m

flash-robot: $(BUILD)/robot.hex
	$(AVRDUDE) -c $(PROGRAMMER) -P $(PORT) -p m328p -U flash:w:$<:i

flash-rfctl: $(BUILD)/rfctl.hex
	$(AVRDUDE) -c $(PROGRAMMER) -P $(PORT) -p m328p -U flash:w:$<:i

clean:
	rm -rf $(BUILD)

# the factory serial (32 bit, hex) at EEPROM 0x3F0, little-endian: read the EEPROM, patch those four
# bytes, write it back (the boot counter and a configured id elsewhere in it are kept)
serial: | $(BUILD)
	@test -n "$(SERIAL)" || { echo "usage: make serial SERIAL=48530002 [PROGRAMMER=... PORT=...]"; exit 2; }
	$(AVRDUDE) -c $(PROGRAMMER) -P $(PORT) -p m328p -U eeprom:r:$(BUILD)/eeprom.bin:r
	python3 -c "import sys; p=sys.argv[1]; b=bytearray(open(p,'rb').read()); b[0x3F0:0x3F4]=int(sys.argv[2],16).to_bytes(4,'little'); open(p,'wb').write(b)" $(BUILD)/eeprom.bin $(SERIAL)
	$(AVRDUDE) -c $(PROGRAMMER) -P $(PORT) -p m328p -U eeprom:w:$(BUILD)/eeprom.bin:r
