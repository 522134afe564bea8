// sonar_regs.h: the Hiwonder I2C ultrasonic sonar's register map, written once for
// the firmware (sonar.cpp) and the simavr harness's sonar model; the daemon's own I2C path
// (daemon/rovi/sonar/regs.py) is compared with this file by tests/sonar/test_regs.py.
#pragma once

#define SONAR_REG_DISTANCE 0x00  // 2 bytes, little-endian, millimetres (0..SONAR_MAX_MM)
#define SONAR_REG_RGB_MODE 0x02  // 0 steady, 1 breathing
#define SONAR_REG_RGB1 0x03      // r, g, b of the first pixel
#define SONAR_REG_RGB2 0x06      // r, g, b of the second
#define SONAR_REG_CYCLES 0x09    // breathing cycle per channel, 100 ms units: r1 g1 b1 r2 g2 b2
#define SONAR_RGB_REGS 13        // mode .. the last cycle (0x02..0x0E), one write
