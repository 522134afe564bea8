# The simavr harness: `make -C firmware/sim` builds firmware/sim/rovi-sim.
# Needs Debian's simavr, libsimavr-dev, libsimavrparts1 and libelf-dev.
ARDUINO_VARIANT ?= /usr/share/arduino/hardware/arduino/avr/variants/mega/pins_arduino.h
CC ?= cc
CFLAGS ?= -O2 -g
CFLAGS += -std=gnu11 -Wall -Wextra -Wno-unused-parameter
CPPFLAGS += -I/usr/include/simavr -Ibuild -I../rovi
LDLIBS = -lsimavr -lsimavrparts -lelf -lpthread -lutil -lm

SRCS = main.c pins.c meter.c robot.c sonar.c link.c mega.c
OBJS = $(SRCS:%.c=build/%.o)

rovi-sim: $(OBJS)
	$(CC) $(CFLAGS) -o $@ $(OBJS) $(LDLIBS)

build/%.o: %.c build/mega_pins.h sim.h meter.h robot.h sonar.h link.h mega.h ../rovi/board.h ../rovi/sonar_regs.h | build
	$(CC) $(CPPFLAGS) $(CFLAGS) -c -o $@ $<

build/mega_pins.h: genpins.py $(ARDUINO_VARIANT) | build
	python3 genpins.py $(ARDUINO_VARIANT) > $@.tmp && mv $@.tmp $@

build:
	mkdir -p build

clean:
	rm -rf build rovi-sim

.PHONY: clean
