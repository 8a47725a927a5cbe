# Nexus 10011 firmware (ATmega328P, 16 MHz, plain avr-libc) and the host test of its protocol codec.
#   make              build $(BUILD)/nexus_firmware.elf/.hex, print flash/RAM use, fail above the budget
#   make host-test    compile the C codec with gcc (C99) and g++ (C++11) and run it on the test vectors
#   make sim          build the simavr harness ($(BUILD)/nexus_sim) that runs the ELF on a pty
#   make flash PORT=/dev/ttyUSB0   upload with avrdude (Arduino bootloader, Duemilanove: 57600 baud)
# Needs: gcc-avr avr-libc (firmware), gcc g++ (host-test), simavr libsimavr-dev libelf-dev (sim).

BUILD ?= build
MCU ?= atmega328p
F_CPU ?= 16000000UL
FLASH_LIMIT ?= 28672
RAM_LIMIT ?= 1536
PORT ?= /dev/ttyUSB0
AVRDUDE_BAUD ?= 57600
VECTORS ?= ../protocol/test_vectors.txt
CFLAGS_EXTRA ?=

AVR_CC ?= avr-gcc
AVR_OBJCOPY ?= avr-objcopy
AVR_SIZE ?= avr-size
HOST_CC ?= gcc
HOST_CXX ?= g++
SANITIZE ?= -fsanitize=address,undefined -fno-omit-frame-pointer

SRC := src/main.c src/nx_codec.c
HDR := src/nx_codec.h src/config.h
AVR_CFLAGS := -mmcu=$(MCU) -DF_CPU=$(F_CPU) -Os -std=gnu99 -Wall -Wextra -Werror \
	-ffunction-sections -fdata-sections -Isrc $(CFLAGS_EXTRA)
HOST_WARN := -Wall -Wextra -Werror -Isrc -O1 -g $(SANITIZE)

ELF := $(BUILD)/nexus_firmware.elf
HEX := $(BUILD)/nexus_firmware.hex

.PHONY: all size host-test sim flash clean

all: $(HEX) size

$(ELF): $(SRC) $(HDR) | $(BUILD)
	$(AVR_CC) $(AVR_CFLAGS) -Wl,--gc-sections -o $@ $(SRC)

$(HEX): $(ELF)
	$(AVR_OBJCOPY) -O ihex -R .eeprom $< $@

# flash = .text + .data (initialisers live in flash); static RAM = .data + .bss + .noinit
size: $(ELF)
	@$(AVR_SIZE) -C --mcu=$(MCU) $(ELF) || $(AVR_SIZE) $(ELF)
	@$(AVR_SIZE) -A $(ELF) | awk -v fl=$(FLASH_LIMIT) -v rl=$(RAM_LIMIT) ' \
		$$1 == ".text" || $$1 == ".data" { flash += $$2 } \
		$$1 == ".data" || $$1 == ".bss" || $$1 == ".noinit" { ram += $$2 } \
		END { printf "firmware size: flash %d bytes (limit %d), static RAM %d bytes (limit %d)\n", flash, fl, ram, rl; \
		      if (flash > fl || ram > rl) { print "firmware size: OVER BUDGET"; exit 1 } }'

$(BUILD):
	mkdir -p $@

$(BUILD)/host_test_c: src/nx_codec.c test/host_test.c src/nx_codec.h | $(BUILD)
	$(HOST_CC) -std=c99 -pedantic $(HOST_WARN) -o $@ src/nx_codec.c test/host_test.c

$(BUILD)/host_test_cxx: src/nx_codec.c test/host_test.c src/nx_codec.h | $(BUILD)
	$(HOST_CXX) -x c++ -std=c++11 $(HOST_WARN) -o $@ src/nx_codec.c test/host_test.c

host-test: $(BUILD)/host_test_c $(BUILD)/host_test_cxx
	ASAN_OPTIONS=detect_leaks=0 $(BUILD)/host_test_c $(VECTORS)
	ASAN_OPTIONS=detect_leaks=0 $(BUILD)/host_test_cxx $(VECTORS)

$(BUILD)/nexus_sim: sim/nexus_sim.c | $(BUILD)
	$(HOST_CC) -std=gnu99 -Wall -Wextra -Werror -O2 -I/usr/include/simavr -o $@ $< -lsimavr -lsimavrparts -lelf -lpthread

sim: $(BUILD)/nexus_sim $(ELF)

flash: $(HEX)
	avrdude -c arduino -p m328p -P $(PORT) -b $(AVRDUDE_BAUD) -D -U flash:w:$(HEX):i

clean:
	rm -rf $(BUILD)
