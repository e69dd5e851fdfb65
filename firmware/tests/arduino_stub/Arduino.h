/*
 * Arduino.h stub: just enough of the Teensyduino API (declarations only) for
 * `make arm-check` to compile augmented_dexmo.ino for the board CPU without the Teensy core.
 * It catches type and syntax errors in the sketch; it does not link or run anything.
 */
#pragma once
#include <stddef.h>
#include <stdint.h>

uint32_t micros(void);
int analogRead(uint8_t pin);
void analogReadResolution(unsigned int bits);
void analogReadAveraging(unsigned int num);
void pinMode(uint8_t pin, uint8_t mode);
void digitalWrite(uint8_t pin, uint8_t value);

#define INPUT 0
#define OUTPUT 1
#define LOW 0
#define HIGH 1
#define LED_BUILTIN 13

enum { A0 = 14, A1, A2, A3, A4, A5, A6, A7, A8, A9 };

class elapsedMicros {
public:
    elapsedMicros() : us_(micros()) {}
    operator uint32_t() const { return micros() - us_; }
    elapsedMicros &operator=(uint32_t v) { us_ = micros() - v; return *this; }
    elapsedMicros &operator-=(uint32_t v) { us_ += v; return *this; }

private:
    uint32_t us_;
};

class usb_serial_class {
public:
    void begin(long baud);
    int available();
    int read();
    int availableForWrite();
    size_t write(const uint8_t *buffer, size_t size);
    operator bool();
};

extern usb_serial_class Serial;
