// meter.c: edge-stamped measurement of one output pin (see meter.h).
#include "meter.h"

static void meter_edge(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    meter_t *m = param;
    uint8_t level = value ? 1 : 0;
    if (level == m->level && m->seen)
        return;
    uint64_t now = m->avr->cycle;
    if (level) {
        m->rises++;
        uint64_t quiet = now - m->last_edge;
        uint64_t limit = m->gap;
        if (m->period && 3 * m->period > limit)
            limit = 3 * m->period;
        if (!m->seen || !m->rise || quiet > limit) {
            m->bursts++;
            m->period = 0;
        } else {
            m->period = now - m->rise;
            m->burst_period = m->period;
        }
        m->rise = now;
    } else if (m->rise) {
        m->high = now - m->rise;
    }
    m->level = level;
    m->last_edge = now;
    m->seen = true;
}

void meter_attach(meter_t *m, avr_t *avr, int arduino_pin, uint64_t gap_cycles) {
    m->avr = avr;
    m->gap = gap_cycles;
    meter_reset(m);
    avr_irq_t *irq = pin_irq(avr, arduino_pin);
    if (irq)
        avr_irq_register_notify(irq, meter_edge, m);
}

void meter_reset(meter_t *m) {
    m->level = 0;
    m->seen = false;
    m->last_edge = m->avr ? m->avr->cycle : 0;
    m->rise = m->high = m->period = m->burst_period = 0;
}

bool meter_toggling(const meter_t *m, uint64_t now) {
    if (!m->seen || !m->period)
        return false;
    return now - m->last_edge <= m->period * 5 / 2;
}

double meter_duty(const meter_t *m, uint64_t now) {
    if (meter_toggling(m, now)) {
        double d = (double)m->high / (double)m->period;
        return d > 1.0 ? 1.0 : d;
    }
    return m->level ? 1.0 : 0.0;
}
