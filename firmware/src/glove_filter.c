/* glove_filter.c - see glove_filter.h. */
#include "glove_filter.h"

#include <string.h>

void glove_oversampler_reset(glove_oversampler_t *o, uint8_t n_channels, bool trim)
{
    memset(o, 0, sizeof(*o));
    o->n_channels = n_channels > GLOVE_MAX_CHANNELS ? (uint8_t)GLOVE_MAX_CHANNELS : n_channels;
    o->trim = trim;
}

void glove_oversampler_add(glove_oversampler_t *o, uint8_t channel, uint16_t reading)
{
    if (channel >= o->n_channels) {
        return;
    }
    glove_accum_t *a = &o->ch[channel];
    if (a->count >= GLOVE_MAX_OVERSAMPLE) {
        return;
    }
    if (a->count == 0 || reading < a->min) {
        a->min = reading;
    }
    if (a->count == 0 || reading > a->max) {
        a->max = reading;
    }
    a->sum += reading;
    a->count++;
}

uint16_t glove_oversampler_value(const glove_oversampler_t *o, uint8_t channel)
{
    if (channel >= o->n_channels) {
        return 0;
    }
    const glove_accum_t *a = &o->ch[channel];
    uint32_t sum = a->sum;
    uint32_t count = a->count;
    if (o->trim && count >= 3u) {
        sum -= (uint32_t)a->min + (uint32_t)a->max;
        count -= 2u;
    }
    if (count == 0) {
        return 0;
    }
    return (uint16_t)((sum + count / 2u) / count);
}

void glove_oversampler_to_frame(const glove_oversampler_t *o, glove_frame_t *frame)
{
    frame->n_channels = o->n_channels;
    for (uint8_t c = 0; c < o->n_channels; c++) {
        frame->values[c] = glove_oversampler_value(o, c);
    }
}
