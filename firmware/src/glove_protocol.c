/*
 * glove_protocol.c - frame codec, streaming decoder and command parser.
 * See glove_protocol.h for the API and firmware/PROTOCOL.md for the byte layout.
 */
#include "glove_protocol.h"

#include <string.h>

/* ---- CRC ----------------------------------------------------------------------------- */

uint16_t glove_crc16_update(uint16_t crc, const uint8_t *data, size_t n)
{
    /* Bitwise on purpose: 36 bytes a frame at 2 kHz is nothing for a Cortex-M7, and there
     * is no table to get wrong or to spend 512 bytes of flash on. */
    for (size_t i = 0; i < n; i++) {
        crc ^= (uint16_t)((uint16_t)data[i] << 8);
        for (int b = 0; b < 8; b++) {
            const uint16_t shifted = (uint16_t)(crc << 1);
            crc = (crc & 0x8000u) ? (uint16_t)(shifted ^ 0x1021u) : shifted;
        }
    }
    return crc;
}

uint16_t glove_crc16(const uint8_t *data, size_t n)
{
    return glove_crc16_update(0xFFFFu, data, n);
}

/* ---- little-endian helpers ------------------------------------------------------------ */

static void put_u16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)(v >> 8);
}

static void put_u32(uint8_t *p, uint32_t v)
{
    for (int i = 0; i < 4; i++) {
        p[i] = (uint8_t)(v >> (8 * i));
    }
}

static void put_u64(uint8_t *p, uint64_t v)
{
    for (int i = 0; i < 8; i++) {
        p[i] = (uint8_t)(v >> (8 * i));
    }
}

static uint16_t get_u16(const uint8_t *p)
{
    return (uint16_t)(p[0] | ((uint16_t)p[1] << 8));
}

static uint32_t get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
           ((uint32_t)p[3] << 24);
}

static uint64_t get_u64(const uint8_t *p)
{
    return (uint64_t)get_u32(p) | ((uint64_t)get_u32(p + 4) << 32);
}

/* ---- encoder ------------------------------------------------------------------------- */

size_t glove_frame_encode(const glove_frame_t *frame, uint8_t *out, size_t out_size)
{
    if (frame == NULL || out == NULL || frame->n_channels == 0 ||
        frame->n_channels > GLOVE_MAX_CHANNELS) {
        return 0;
    }
    const size_t n = frame->n_channels;
    const size_t total = GLOVE_FRAME_SIZE(n);
    if (out_size < total) {
        return 0;
    }
    const size_t payload = GLOVE_FIXED_PAYLOAD + 2u * n;
    out[0] = GLOVE_SYNC0;
    out[1] = GLOVE_SYNC1;
    out[2] = GLOVE_PROTOCOL_VERSION;
    out[3] = (uint8_t)payload;
    put_u32(out + 4, frame->sequence);
    put_u64(out + 8, frame->timestamp_us);
    for (size_t i = 0; i < n; i++) {
        put_u16(out + 16 + 2 * i, frame->values[i]);
    }
    put_u16(out + GLOVE_HEADER_SIZE + payload, glove_crc16(out + 2, 2u + payload));
    return total;
}

/* ---- decoder ------------------------------------------------------------------------- */

void glove_decoder_init(glove_decoder_t *d, glove_frame_cb on_frame, glove_text_cb on_text,
                        void *ctx)
{
    memset(d, 0, sizeof(*d));
    d->on_frame = on_frame;
    d->on_text = on_text;
    d->ctx = ctx;
}

size_t glove_decoder_pending(const glove_decoder_t *d)
{
    return d->len + d->text_len;
}

uint64_t glove_decoder_bad_frames(const glove_decoder_t *d)
{
    return d->stats.crc_errors + d->stats.bad_length + d->stats.bad_version;
}

static bool is_text_byte(uint8_t b)
{
    return (b >= 0x20u && b <= 0x7Eu) || b == '\t' || b == '\r';
}

static void text_discard(glove_decoder_t *d)
{
    d->stats.skipped_bytes += d->text_len;
    d->text_len = 0;
    d->text_overflow = false;
}

/* A byte that is not part of a frame: it extends the current text line, ends it, or is
 * garbage (and spoils the line it interrupts). */
static void text_byte(glove_decoder_t *d, uint8_t b)
{
    if (b == '\n') {
        size_t n = d->text_len;
        while (n > 0 && d->text[n - 1] == '\r') {
            n--;
        }
        if (d->text_overflow || n == 0) {
            d->stats.skipped_bytes += d->text_len + 1u;
        } else {
            d->text[n] = '\0';
            d->stats.text_lines++;
            d->stats.text_bytes += d->text_len + 1u;
            if (d->on_text != NULL) {
                d->on_text(d->ctx, d->text, n);
            }
        }
        d->text_len = 0;
        d->text_overflow = false;
    } else if (is_text_byte(b)) {
        if (d->text_overflow) {
            d->stats.skipped_bytes++;
        } else if (d->text_len == GLOVE_TEXT_MAX) {
            d->stats.skipped_bytes += d->text_len + 1u;
            d->text_len = 0;
            d->text_overflow = true;
        } else {
            d->text[d->text_len++] = (char)b;
        }
    } else {
        text_discard(d);
        d->stats.skipped_bytes++;
    }
}

/* Give up on buf[0]: it becomes a non-frame byte and scanning resumes at buf[1]. */
static void drop_first(glove_decoder_t *d)
{
    text_byte(d, d->buf[0]);
    d->len--;
    memmove(d->buf, d->buf + 1, d->len);
}

/* Consume as much of buf as can be decided now. */
static void process(glove_decoder_t *d)
{
    while (d->len > 0) {
        if (d->buf[0] != GLOVE_SYNC0) {
            drop_first(d);
            continue;
        }
        if (d->len < 2) {
            return;
        }
        if (d->buf[1] != GLOVE_SYNC1) {
            drop_first(d);
            continue;
        }
        if (d->len < GLOVE_HEADER_SIZE) {
            return;
        }
        if (d->buf[2] != GLOVE_PROTOCOL_VERSION) {
            d->stats.bad_version++;
            drop_first(d);
            continue;
        }
        const size_t payload = d->buf[3];
        if (payload < GLOVE_MIN_PAYLOAD || payload > GLOVE_MAX_PAYLOAD || (payload & 1u) != 0) {
            d->stats.bad_length++;
            drop_first(d);
            continue;
        }
        const size_t total = GLOVE_HEADER_SIZE + payload + GLOVE_CRC_SIZE;
        if (d->len < total) {
            return;
        }
        const uint16_t crc = glove_crc16(d->buf + 2, 2u + payload);
        if (crc != get_u16(d->buf + GLOVE_HEADER_SIZE + payload)) {
            d->stats.crc_errors++;
            drop_first(d);
            continue;
        }
        glove_frame_t f;
        f.version = d->buf[2];
        f.n_channels = (uint8_t)((payload - GLOVE_FIXED_PAYLOAD) / 2u);
        f.sequence = get_u32(d->buf + 4);
        f.timestamp_us = get_u64(d->buf + 8);
        for (size_t i = 0; i < f.n_channels; i++) {
            f.values[i] = get_u16(d->buf + 16 + 2 * i);
        }
        text_discard(d); /* an unterminated line before a frame is garbage */
        d->stats.frames++;
        d->stats.frame_bytes += total;
        d->len -= total;
        memmove(d->buf, d->buf + total, d->len);
        if (d->on_frame != NULL) {
            d->on_frame(d->ctx, &f);
        }
    }
}

void glove_decoder_feed(glove_decoder_t *d, const uint8_t *data, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        d->stats.bytes++;
        if (d->len == 0 && data[i] != GLOVE_SYNC0) {
            text_byte(d, data[i]); /* fast path: no candidate frame open */
            continue;
        }
        /* process() returns only when the candidate needs more bytes than it has, and a
         * candidate never needs more than GLOVE_MAX_FRAME, so there is room. */
        d->buf[d->len++] = data[i];
        process(d);
    }
}

/* ---- commands ------------------------------------------------------------------------ */

static char to_upper(char c)
{
    return (c >= 'a' && c <= 'z') ? (char)(c - 'a' + 'A') : c;
}

static bool is_blank(char c)
{
    return c == ' ' || c == '\t' || c == '\r' || c == '\n';
}

/* Case-insensitive match of token [s, s+n) against an upper-case keyword. */
static bool token_is(const char *s, size_t n, const char *keyword)
{
    size_t k = strlen(keyword);
    if (n != k) {
        return false;
    }
    for (size_t i = 0; i < n; i++) {
        if (to_upper(s[i]) != keyword[i]) {
            return false;
        }
    }
    return true;
}

glove_command_t glove_command_parse(const char *line, size_t len, uint32_t max_rate_hz)
{
    glove_command_t cmd = {GLOVE_CMD_NONE, GLOVE_ERR_NONE, 0};
    size_t i = 0;
    while (i < len && is_blank(line[i])) {
        i++;
    }
    while (len > i && is_blank(line[len - 1])) {
        len--;
    }
    if (i == len) {
        return cmd;
    }
    if (len - i > GLOVE_LINE_MAX) {
        cmd.type = GLOVE_CMD_ERROR;
        cmd.error = GLOVE_ERR_TOO_LONG;
        return cmd;
    }
    size_t name_end = i;
    while (name_end < len && !is_blank(line[name_end])) {
        name_end++;
    }
    size_t arg = name_end;
    while (arg < len && is_blank(line[arg])) {
        arg++;
    }
    const char *name = line + i;
    const size_t name_len = name_end - i;
    const bool has_arg = arg < len;

    if (token_is(name, name_len, "PING") || token_is(name, name_len, "INFO")) {
        if (has_arg) {
            cmd.type = GLOVE_CMD_ERROR;
            cmd.error = GLOVE_ERR_BAD_ARG;
        } else {
            cmd.type = token_is(name, name_len, "PING") ? GLOVE_CMD_PING : GLOVE_CMD_INFO;
        }
        return cmd;
    }
    if (token_is(name, name_len, "RATE") || token_is(name, name_len, "RATE?")) {
        if (!has_arg) {
            cmd.type = GLOVE_CMD_RATE_GET;
            return cmd;
        }
        /* exactly one unsigned decimal integer; saturate instead of overflowing */
        uint32_t value = 0;
        bool saturated = false;
        size_t j = arg;
        for (; j < len && line[j] >= '0' && line[j] <= '9'; j++) {
            uint32_t digit = (uint32_t)(line[j] - '0');
            if (value > (UINT32_MAX - digit) / 10u) {
                saturated = true;
                value = UINT32_MAX;
            } else if (!saturated) {
                value = value * 10u + digit;
            }
        }
        if (j == arg || j != len || token_is(name, name_len, "RATE?")) {
            cmd.type = GLOVE_CMD_ERROR;
            cmd.error = GLOVE_ERR_BAD_ARG;
            return cmd;
        }
        cmd.rate_hz = value;
        if (saturated || value > max_rate_hz) {
            cmd.type = GLOVE_CMD_ERROR;
            cmd.error = GLOVE_ERR_RANGE;
            return cmd;
        }
        cmd.type = GLOVE_CMD_RATE_SET;
        return cmd;
    }
    cmd.type = GLOVE_CMD_ERROR;
    cmd.error = GLOVE_ERR_UNKNOWN_COMMAND;
    return cmd;
}

void glove_line_reader_init(glove_line_reader_t *r)
{
    memset(r, 0, sizeof(*r));
}

glove_line_status_t glove_line_reader_push(glove_line_reader_t *r, char c, const char **line,
                                           size_t *len)
{
    if (c == '\n' || c == '\r') {
        const bool overflow = r->overflow;
        r->buf[r->len] = '\0';
        *line = r->buf;
        *len = r->len;
        r->len = 0;
        r->overflow = false;
        return overflow ? GLOVE_LINE_TOO_LONG : GLOVE_LINE_READY;
    }
    if (r->len < GLOVE_LINE_MAX) {
        r->buf[r->len++] = c;
    } else {
        r->overflow = true;
    }
    return GLOVE_LINE_PENDING;
}

const char *const glove_default_channel_names[GLOVE_DEFAULT_N_CHANNELS] = {
    "thumb_f", "thumb_t", "index_f", "index_t", "middle_f",
    "middle_t", "ring_f", "ring_t", "little_f", "little_t",
};

/* Bounded string builder: never overruns, always leaves room for "\r\n" and NUL. */
typedef struct {
    char *buf;
    size_t cap; /* usable for text: total capacity - 3 */
    size_t len;
} text_out_t;

static void out_str(text_out_t *o, const char *s)
{
    while (*s != '\0' && o->len < o->cap) {
        o->buf[o->len++] = *s++;
    }
}

static void out_mem(text_out_t *o, const char *s, size_t n)
{
    for (size_t i = 0; i < n && o->len < o->cap; i++) {
        char c = s[i];
        o->buf[o->len++] = (c >= 0x20 && c <= 0x7E) ? c : '?';
    }
}

static void out_uint(text_out_t *o, uint32_t v)
{
    char tmp[11];
    size_t n = 0;
    do {
        tmp[n++] = (char)('0' + v % 10u);
        v /= 10u;
    } while (v != 0);
    while (n > 0 && o->len < o->cap) {
        o->buf[o->len++] = tmp[--n];
    }
}

static size_t out_finish(text_out_t *o)
{
    o->buf[o->len++] = '\r';
    o->buf[o->len++] = '\n';
    o->buf[o->len] = '\0';
    return o->len;
}

static bool out_begin(text_out_t *o, char *reply, size_t cap)
{
    if (reply == NULL || cap < 4) {
        return false;
    }
    o->buf = reply;
    o->cap = cap - 3;
    o->len = 0;
    return true;
}

size_t glove_device_too_long_reply(char *reply, size_t cap)
{
    text_out_t o;
    if (!out_begin(&o, reply, cap)) {
        return 0;
    }
    out_str(&o, "ERR TOO_LONG command longer than ");
    out_uint(&o, GLOVE_LINE_MAX);
    out_str(&o, " bytes");
    return out_finish(&o);
}

size_t glove_device_handle_line(glove_device_t *dev, const char *line, size_t len, char *reply,
                                size_t cap)
{
    const glove_command_t cmd = glove_command_parse(line, len, dev->max_rate_hz);
    text_out_t o;
    if (cmd.type == GLOVE_CMD_NONE || !out_begin(&o, reply, cap)) {
        return 0;
    }
    switch (cmd.type) {
    case GLOVE_CMD_PING:
        out_str(&o, "PONG");
        break;
    case GLOVE_CMD_INFO:
        out_str(&o, "INFO fw=");
        out_str(&o, dev->firmware_version);
        out_str(&o, " protocol=");
        out_uint(&o, GLOVE_PROTOCOL_VERSION);
        out_str(&o, " channels=");
        out_uint(&o, dev->n_channels);
        out_str(&o, " adc_bits=");
        out_uint(&o, dev->adc_bits);
        out_str(&o, " oversample=");
        out_uint(&o, dev->oversample);
        out_str(&o, " rate=");
        out_uint(&o, dev->rate_hz);
        out_str(&o, " max_rate=");
        out_uint(&o, dev->max_rate_hz);
        out_str(&o, " map=");
        for (uint8_t c = 0; c < dev->n_channels; c++) {
            if (c > 0) {
                out_str(&o, ",");
            }
            out_str(&o, dev->channel_names[c]);
        }
        break;
    case GLOVE_CMD_RATE_GET:
        out_str(&o, "RATE ");
        out_uint(&o, dev->rate_hz);
        break;
    case GLOVE_CMD_RATE_SET:
        dev->rate_hz = cmd.rate_hz;
        out_str(&o, "OK RATE ");
        out_uint(&o, dev->rate_hz);
        break;
    case GLOVE_CMD_ERROR:
    default: {
        size_t i = 0;
        while (i < len && is_blank(line[i])) {
            i++;
        }
        size_t end = i;
        while (end < len && !is_blank(line[end])) {
            end++;
        }
        switch (cmd.error) {
        case GLOVE_ERR_UNKNOWN_COMMAND:
            out_str(&o, "ERR UNKNOWN_COMMAND ");
            out_mem(&o, line + i, end - i > 16 ? 16 : end - i);
            out_str(&o, " (commands: PING, INFO, RATE [hz])");
            break;
        case GLOVE_ERR_BAD_ARG:
            if (token_is(line + i, end - i, "PING") || token_is(line + i, end - i, "INFO")) {
                out_str(&o, "ERR BAD_ARG ");
                out_mem(&o, line + i, end - i);
                out_str(&o, " takes no argument");
            } else {
                out_str(&o, "ERR BAD_ARG RATE expects one integer in 0..");
                out_uint(&o, dev->max_rate_hz);
                out_str(&o, " Hz");
            }
            break;
        case GLOVE_ERR_RANGE:
            out_str(&o, "ERR RANGE RATE ");
            if (cmd.rate_hz == UINT32_MAX) {
                out_str(&o, ">=");
            }
            out_uint(&o, cmd.rate_hz);
            out_str(&o, " not in 0..");
            out_uint(&o, dev->max_rate_hz);
            out_str(&o, " Hz");
            break;
        case GLOVE_ERR_TOO_LONG:
            return glove_device_too_long_reply(reply, cap);
        case GLOVE_ERR_NONE:
        default:
            out_str(&o, "ERR INTERNAL");
            break;
        }
        break;
    }
    }
    return out_finish(&o);
}
