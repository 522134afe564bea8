// sonar.h: the Hiwonder I2C ultrasonic sonar as an I2C slave on the AVR's TWI, with the
// register map the firmware uses (../rovi/sonar_regs.h).
#pragma once
#include "sim.h"

#define SONAR_REGS 16

typedef struct {
    avr_t *avr;
    avr_irq_t *to_avr;
    uint8_t addr;
    uint8_t regs[SONAR_REGS];
    uint16_t mm;
    bool present;  // answers its address
    bool stuck;    // holds the bus: transfers never complete, the master must time out
    // Holds SDA low, as a slave cut off in the middle of a byte it sends: no transfer
    // completes (as stuck) and the SDA pin reads 0, until the master clocks SCL by hand
    // hold_clocks times (the bits it still owes; 0: until the control channel releases it).
    bool hold_sda;
    uint8_t hold_clocks;
    uint32_t held_clocks;  // SCL rising edges seen while holding
    uint32_t scl_clocks;   // SCL rising edges ever seen on the pin (the TWI's own are not pin edges)
    uint8_t scl_level;
    bool selected;
    int index;     // byte index in the current write transfer
    uint8_t reg;   // register pointer
    uint32_t reads, writes;
} sonar_t;

void sonar_init(sonar_t *s, avr_t *avr, uint8_t addr);
void sonar_state_json(const sonar_t *s, jbuf_t *b);
// Start (with the clocks it owes) or end holding SDA low.
void sonar_hold_sda(sonar_t *s, bool hold, uint8_t clocks);
