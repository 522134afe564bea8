# avr.mk: Debian's arduino-mk build of the sketch in rovi/ (run by the Makefile next to it, from
# inside rovi/, so the sketch folder stays exactly what the Arduino IDE opens).
BOARD_TAG    = mega
BOARD_SUB    = atmega2560
ARDUINO_DIR  = /usr/share/arduino
# No libraries: the TWI master (i2c.cpp) and the servo timer are the sketch's own.
ARDUINO_LIBS =
TARGET       = rovi
OBJDIR      ?= ../build/avr
# Debian's gcc-avr 5.4 lacks DECIMAL_DIG, which the core's WString.cpp needs.
CPPFLAGS    += -DDECIMAL_DIG=17
ifdef BAUD
CPPFLAGS    += -DSERIAL_BAUD=$(BAUD)UL
endif
CXXFLAGS    += -Wall -Wextra -Wno-type-limits
include /usr/share/arduino/Arduino.mk
