// pins.c: Arduino pin numbers -> simavr IOPORT IRQs, using the table genpins.py extracts
// from the same Arduino core variant the firmware is compiled against.
#include <stdarg.h>
#include <stdio.h>

#include "avr_ioport.h"
#include "mega_pins.h"
#include "sim.h"

avr_irq_t *pin_irq(avr_t *avr, int arduino_pin) {
    if (arduino_pin < 0 || arduino_pin >= MEGA_PIN_COUNT)
        return NULL;
    return avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(MEGA_PIN_PORT[arduino_pin]), MEGA_PIN_BIT[arduino_pin]);
}

// Levels the harness drives into input pins, per port ('A'..'L'). simavr re-evaluates
// every input pin on each PORT or DDR write and, for a pin with its pull-up on, raises it
// to 1 over whatever the outside drives; declaring the driven bits as the port's
// "external" value makes those writes keep our level instead.
static struct {
    uint8_t mask, value;
} driven[16];

void pin_drive(avr_t *avr, int arduino_pin, int level) {
    if (arduino_pin < 0 || arduino_pin >= MEGA_PIN_COUNT)
        return;
    char port = MEGA_PIN_PORT[arduino_pin];
    uint8_t bit = (uint8_t)(1u << MEGA_PIN_BIT[arduino_pin]);
    int i = port - 'A';
    driven[i].mask |= bit;
    driven[i].value = level ? (driven[i].value | bit) : (driven[i].value & (uint8_t)~bit);
    avr_ioport_external_t ext = {.name = (unsigned long)port, .mask = driven[i].mask, .value = driven[i].value};
    avr_ioctl(avr, AVR_IOCTL_IOPORT_SET_EXTERNAL(port), &ext);
    avr_raise_irq(pin_irq(avr, arduino_pin), level ? 1 : 0);
}

void jb_printf(jbuf_t *b, const char *fmt, ...) {
    if (b->len >= sizeof b->data)
        return;
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf(b->data + b->len, sizeof b->data - b->len, fmt, ap);
    va_end(ap);
    if (n > 0)
        b->len += (size_t)n < sizeof b->data - b->len ? (size_t)n : sizeof b->data - b->len - 1;
}

// ATmega2560 timer registers (data addresses): TCCRnA, TCCRnB, OCRnA (low byte), ICRn.
// simavr 1.6 does not generate the compare-output waveform of every PWM mode (the
// Arduino core's phase-correct mode on timers 1/3/4/5 is one it leaves out), so the duty
// is read from the timer's registers, the same ones that drive the pin on real silicon.
static const struct {
    uint16_t tccra, tccrb, ocra, icr;
    bool wide;
} TIMERS[6] = {
    {0x44, 0x45, 0x47, 0, false},         {0x80, 0x81, 0x88, 0x86, true}, {0xB0, 0xB1, 0xB3, 0, false},
    {0x90, 0x91, 0x98, 0x96, true},       {0xA0, 0xA1, 0xA8, 0xA6, true}, {0x120, 0x121, 0x128, 0x126, true},
};

static uint16_t reg16(avr_t *avr, uint16_t addr) { return avr->data[addr] | (avr->data[addr + 1] << 8); }

double pin_pwm_duty(avr_t *avr, int arduino_pin) {
    if (arduino_pin < 0 || arduino_pin >= MEGA_PIN_COUNT || MEGA_PIN_TIMER[arduino_pin] < 0)
        return -1.0;
    int t = MEGA_PIN_TIMER[arduino_pin] / 4, ch = MEGA_PIN_TIMER[arduino_pin] % 4;
    uint8_t a = avr->data[TIMERS[t].tccra], b = avr->data[TIMERS[t].tccrb];
    int com = (a >> (6 - 2 * ch)) & 3;
    if (com < 2)
        return -1.0;  // pin is a plain output (COM off); toggle mode is not PWM either
    double top, ocr;
    if (TIMERS[t].wide) {
        int wgm = (a & 3) | ((b >> 1) & 0x0C);
        static const int fixed_top[16] = {0, 0xFF, 0x1FF, 0x3FF, 0, 0xFF, 0x1FF, 0x3FF};
        if (wgm == 8 || wgm == 10 || wgm == 12 || wgm == 14)
            top = reg16(avr, TIMERS[t].icr);
        else if (wgm == 9 || wgm == 11 || wgm == 15)
            top = reg16(avr, TIMERS[t].ocra);
        else if (fixed_top[wgm])
            top = fixed_top[wgm];
        else
            return -1.0;
        ocr = reg16(avr, TIMERS[t].ocra + 2 * ch);
    } else {
        int wgm = (a & 3) | ((b >> 1) & 0x04);
        if (wgm == 1 || wgm == 3)
            top = 0xFF;
        else if (wgm == 5 || wgm == 7)
            top = avr->data[TIMERS[t].ocra];
        else
            return -1.0;
        ocr = avr->data[TIMERS[t].ocra + ch];
    }
    if (top <= 0)
        return -1.0;
    // Fast PWM (modes with WGM bit 0 and 1 both set on 8-bit timers, or 5..7, 14, 15 on
    // 16-bit ones) is high for OCR+1 counts of TOP+1; phase-correct for OCR of TOP.
    double duty = ocr >= top ? 1.0 : ocr / top;
    return com == 3 ? 1.0 - duty : duty;
}
