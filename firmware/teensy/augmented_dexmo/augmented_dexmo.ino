/*
 * augmented_dexmo.ino - Teensy 4.x firmware of the Augmented Dexmo potentiometer board.
 *
 * Reads the F and T potentiometers of the five digits (10 analog channels), averages
 * `oversample` readings per channel for each frame, and streams binary frames over USB serial
 * at the rate set by `RATE <hz>`; answers PING and INFO. Everything but the pins, the ADC,
 * the clock and the USB port lives in the portable code under src/ (a link to
 * firmware/src/), which is tested on the host: see firmware/PROTOCOL.md.
 *
 * Wiring: wiper of each potentiometer to A0..A9 in the channel-map order (thumb_f, thumb_t,
 * index_f, index_t, middle_f, middle_t, ring_f, ring_t, little_f, little_t), ends to 3.3 V and
 * GND (never 5 V: the Teensy 4 pins are not 5 V tolerant).
 */
#include <Arduino.h>

#include "src/glove_filter.h"
#include "src/glove_protocol.h"

static const char FIRMWARE_VERSION[] = "1.0.0";
static const uint8_t PINS[GLOVE_DEFAULT_N_CHANNELS] = {A0, A1, A2, A3, A4, A5, A6, A7, A8, A9};
static const uint8_t ADC_BITS = 12;
static const uint16_t MAX_OVERSAMPLE = 8;
static const uint32_t DEFAULT_RATE_HZ = 100;
static const uint32_t MAX_RATE_HZ = 2000;
/* sampling may take at most this share of the frame period; the rest is for USB and commands */
static const uint32_t SAMPLING_SHARE_PERCENT = 50;

static glove_device_t device = {
    FIRMWARE_VERSION, glove_default_channel_names, GLOVE_DEFAULT_N_CHANNELS, ADC_BITS,
    MAX_OVERSAMPLE,   DEFAULT_RATE_HZ,             MAX_RATE_HZ,
};
static glove_line_reader_t reader;
static glove_oversampler_t oversampler;
static uint32_t sequence = 0;
static uint32_t read_time_ns = 0; /* one analogRead, measured at boot */

/* 64-bit microsecond clock: micros() wraps every 71.6 min, the frame timestamp does not. It
 * stays right as long as loop() runs at least once per wrap, which it does thousands of
 * times per second. */
static uint64_t clock_us = 0;
static uint32_t last_micros = 0;

static uint64_t now_us()
{
    const uint32_t m = micros();
    clock_us += (uint32_t)(m - last_micros);
    last_micros = m;
    return clock_us;
}

static elapsedMicros since_frame;

/* As many readings per channel as fit in SAMPLING_SHARE_PERCENT of the period. */
static uint16_t oversample_for(uint32_t rate_hz)
{
    if (rate_hz == 0 || read_time_ns == 0) {
        return MAX_OVERSAMPLE;
    }
    const uint64_t budget_ns = 1000000000ull / rate_hz * SAMPLING_SHARE_PERCENT / 100u;
    const uint64_t per_round_ns = (uint64_t)read_time_ns * GLOVE_DEFAULT_N_CHANNELS;
    uint64_t k = budget_ns / per_round_ns;
    if (k < 1) {
        k = 1;
    }
    return k > MAX_OVERSAMPLE ? MAX_OVERSAMPLE : (uint16_t)k;
}

static void measure_read_time()
{
    const uint32_t start = micros();
    for (int i = 0; i < 100; i++) {
        (void)analogRead(PINS[i % GLOVE_DEFAULT_N_CHANNELS]);
    }
    read_time_ns = (micros() - start) * 10u; /* 100 reads: us * 1000 / 100 */
}

void setup()
{
    Serial.begin(115200); /* USB: the baud rate is ignored */
    analogReadResolution(ADC_BITS);
    analogReadAveraging(1); /* the oversampler below does the averaging, trimmed */
    for (uint8_t c = 0; c < GLOVE_DEFAULT_N_CHANNELS; c++) {
        pinMode(PINS[c], INPUT);
    }
    measure_read_time();
    device.oversample = oversample_for(device.rate_hz);
    glove_line_reader_init(&reader);
    last_micros = micros();
    since_frame = 0;
}

static void handle_commands()
{
    while (Serial.available() > 0) {
        const char c = (char)Serial.read();
        const char *line = nullptr;
        size_t len = 0;
        char reply[GLOVE_REPLY_MAX];
        size_t n = 0;
        const glove_line_status_t status = glove_line_reader_push(&reader, c, &line, &len);
        if (status == GLOVE_LINE_READY) {
            const uint32_t old_rate = device.rate_hz;
            n = glove_device_handle_line(&device, line, len, reply, sizeof(reply));
            if (device.rate_hz != old_rate) {
                device.oversample = oversample_for(device.rate_hz);
                since_frame = 0;
            }
        } else if (status == GLOVE_LINE_TOO_LONG) {
            n = glove_device_too_long_reply(reply, sizeof(reply));
        }
        if (n > 0) {
            Serial.write(reinterpret_cast<const uint8_t *>(reply), n);
        }
    }
}

static void send_frame()
{
    glove_frame_t frame;
    const uint64_t t = now_us();
    glove_oversampler_reset(&oversampler, GLOVE_DEFAULT_N_CHANNELS, true);
    /* interleaved rounds: every channel is sampled across the same time window */
    for (uint16_t k = 0; k < device.oversample; k++) {
        for (uint8_t c = 0; c < GLOVE_DEFAULT_N_CHANNELS; c++) {
            glove_oversampler_add(&oversampler, c, (uint16_t)analogRead(PINS[c]));
        }
    }
    glove_oversampler_to_frame(&oversampler, &frame);
    frame.sequence = sequence++;
    /* stamp the middle of the sampling window */
    frame.timestamp_us = t + (now_us() - t) / 2u;

    uint8_t buf[GLOVE_MAX_FRAME];
    const size_t n = glove_frame_encode(&frame, buf, sizeof(buf));
    /* Never block: with no host reading, the frame is dropped and the host sees the gap in
     * the sequence numbers. */
    if (n > 0 && Serial.availableForWrite() >= (int)n) {
        Serial.write(buf, n);
    }
}

void loop()
{
    (void)now_us();
    handle_commands();
    if (device.rate_hz == 0) {
        return;
    }
    const uint32_t period_us = 1000000u / device.rate_hz;
    if (since_frame >= period_us) {
        /* subtract rather than reset: the schedule does not drift by the loop latency */
        since_frame -= period_us;
        if (since_frame > 10u * period_us) {
            since_frame = 0; /* far behind (a stall): skip the backlog, don't burst */
        }
        send_frame();
    }
}
