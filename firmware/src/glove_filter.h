/*
 * glove_filter.h - oversampling (averaging) of ADC readings, portable C99.
 *
 * Each frame value is the mean of `oversample` readings of its channel, taken back to back
 * just before the frame is sent. Optionally the lowest and the highest reading are left out
 * (a trimmed mean): a potentiometer wiper that briefly loses contact gives one wild reading,
 * which the plain mean would smear into the frame.
 */
#ifndef GLOVE_FILTER_H
#define GLOVE_FILTER_H

#include <stdbool.h>
#include <stdint.h>

#include "glove_protocol.h"

#ifdef __cplusplus
extern "C" {
#endif

#define GLOVE_MAX_OVERSAMPLE 1024u /* keeps the 32-bit sums of 16-bit readings exact */

typedef struct {
    uint32_t sum;
    uint16_t min;
    uint16_t max;
    uint16_t count;
} glove_accum_t;

typedef struct {
    uint8_t n_channels;
    bool trim;  /* leave out min and max when at least 3 readings */
    glove_accum_t ch[GLOVE_MAX_CHANNELS];
} glove_oversampler_t;

/** Start a new frame: clear every channel. n_channels is clamped to GLOVE_MAX_CHANNELS. */
void glove_oversampler_reset(glove_oversampler_t *o, uint8_t n_channels, bool trim);
/** Add one reading; readings beyond GLOVE_MAX_OVERSAMPLE or to a bad channel are ignored. */
void glove_oversampler_add(glove_oversampler_t *o, uint8_t channel, uint16_t reading);
/** Rounded (half up) mean of a channel's readings, trimmed if configured; 0 if none. */
uint16_t glove_oversampler_value(const glove_oversampler_t *o, uint8_t channel);
/** Fill frame->values[0..n_channels) and frame->n_channels from the accumulators. */
void glove_oversampler_to_frame(const glove_oversampler_t *o, glove_frame_t *frame);

#ifdef __cplusplus
}
#endif

#endif /* GLOVE_FILTER_H */
