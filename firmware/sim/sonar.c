// sonar.c: I2C slave model of the sonar (see sonar.h), after simavr's i2c_eeprom part.
#include "sonar.h"

#include "board.h"
#include "sonar_regs.h"
#include "avr_twi.h"

// TWCR on the ATmega2560 and its interrupt-enable bit.
#define TWCR_ADDR 0xBC
#define TWIE_BIT 0

static void sonar_reply(sonar_t *s, uint8_t msg, uint8_t data) {
    avr_raise_irq(s->to_avr, avr_twi_irq_msg(msg, s->addr << 1, data));
}

static void sonar_from_avr(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    sonar_t *s = param;
    avr_twi_msg_irq_t v;
    v.u.v = value;
    if (v.u.twi.msg & TWI_COND_STOP) {
        s->selected = false;
        s->index = 0;
    }
    if (v.u.twi.msg & TWI_COND_START) {
        s->selected = false;
        s->index = 0;
        if (s->present && (v.u.twi.addr >> 1) == s->addr) {
            s->selected = true;
            sonar_reply(s, TWI_COND_ACK, 1);
        }
    }
    if (!s->selected)
        return;
    if (v.u.twi.msg & TWI_COND_WRITE) {
        sonar_reply(s, TWI_COND_ACK, 1);
        if (s->index == 0) {
            s->reg = v.u.twi.data;
        } else {
            // Distance is read-only; everything else is the pixels' state.
            if (s->reg >= SONAR_REG_RGB_MODE && s->reg < SONAR_REGS)
                s->regs[s->reg] = v.u.twi.data;
            s->reg++;
        }
        s->index++;
        s->writes++;
    }
    if (v.u.twi.msg & TWI_COND_READ) {
        s->regs[SONAR_REG_DISTANCE] = s->mm & 0xFF;
        s->regs[SONAR_REG_DISTANCE + 1] = s->mm >> 8;
        uint8_t data = s->reg < SONAR_REGS ? s->regs[s->reg] : 0xFF;
        s->reg++;
        s->reads++;
        sonar_reply(s, TWI_COND_READ, data);
    }
}

// A stuck sensor holds the bus, so no TWI step ever completes. The TWI interrupt is
// what tells the firmware a step is done: mask it whenever a step starts.
static void sonar_twi_status(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    (void)value;
    sonar_t *s = param;
    if (s->stuck || s->hold_sda)
        s->avr->data[TWCR_ADDR] &= (uint8_t)~(1u << TWIE_BIT);
}

void sonar_hold_sda(sonar_t *s, bool hold, uint8_t clocks) {
    s->hold_sda = hold;
    s->hold_clocks = clocks;
    s->held_clocks = 0;
    // Released, the line is the pull-ups' again (the sonar board has its own).
    pin_drive(s->avr, I2C_SDA_PIN, hold ? 0 : 1);
    if (!hold) {
        s->selected = false;
        s->index = 0;
    }
}

// SCL as a port pin: the master's bus clear (simavr's TWI moves bytes without pin edges).
static void sonar_scl_pin(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    sonar_t *s = param;
    uint8_t level = value ? 1 : 0;
    bool rising = level && !s->scl_level;
    s->scl_level = level;
    if (!rising)
        return;
    s->scl_clocks++;
    if (s->hold_sda && s->hold_clocks && ++s->held_clocks >= s->hold_clocks)
        sonar_hold_sda(s, false, 0);
}

void sonar_init(sonar_t *s, avr_t *avr, uint8_t addr) {
    s->avr = avr;
    s->addr = addr;
    s->present = true;
    s->mm = 1000;
    s->to_avr = avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_OUTPUT), sonar_from_avr, s);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_STATUS), sonar_twi_status, s);
    s->scl_level = 1;
    avr_irq_register_notify(pin_irq(avr, I2C_SCL_PIN), sonar_scl_pin, s);
}

void sonar_state_json(const sonar_t *s, jbuf_t *b) {
    const uint8_t *r = s->regs;
    jb_printf(b, "\"sonar_mm\": %u, \"sonar_present\": %s, \"sonar_stuck\": %s, ", s->mm,
              s->present ? "true" : "false", s->stuck ? "true" : "false");
    jb_printf(b, "\"sonar_hold_sda\": %s, \"sonar_scl_clocks\": %u, ", s->hold_sda ? "true" : "false",
              s->scl_clocks);
    jb_printf(b,
              "\"sonar_rgb\": {\"mode\": %u, \"rgb1\": [%u, %u, %u], \"rgb2\": [%u, %u, %u], "
              "\"cycles\": [%u, %u, %u, %u, %u, %u]}, \"sonar_reads\": %u",
              r[2], r[3], r[4], r[5], r[6], r[7], r[8], r[9], r[10], r[11], r[12], r[13], r[14], s->reads);
}
