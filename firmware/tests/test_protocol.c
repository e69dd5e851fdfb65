/*
 * test_protocol.c - host unit tests of the portable firmware code.
 *
 * Built and run by `make -C firmware test`; exits nonzero when any check fails. The decoder
 * and command expectations come from vectors.json (through the generated test_vectors.h),
 * the same file the Python tests read.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "glove_filter.h"
#include "glove_protocol.h"

typedef struct {
    uint8_t version;
    uint8_t n;
    uint32_t sequence;
    uint64_t timestamp_us;
    uint16_t values[GLOVE_MAX_CHANNELS];
} vec_frame_t;

typedef struct {
    const char *name;
    const uint8_t *bytes;
    size_t n_bytes;
    const vec_frame_t *frames;
    size_t n_frames;
    const char *const *lines;
    size_t n_lines;
    glove_decoder_stats_t stats;
    size_t pending;
} vec_case_t;

typedef struct {
    const char *line;
    const char *reply; /* without CR LF; NULL: no reply */
} vec_command_t;

#include "test_vectors.h"

static int g_checks;
static int g_failures;

#define CHECK(cond, ...)                                                                    \
    do {                                                                                    \
        g_checks++;                                                                         \
        if (!(cond)) {                                                                      \
            g_failures++;                                                                   \
            fprintf(stderr, "%s:%d: CHECK(%s) failed: ", __FILE__, __LINE__, #cond);        \
            fprintf(stderr, __VA_ARGS__);                                                   \
            fputc('\n', stderr);                                                            \
        }                                                                                   \
    } while (0)

/* ---- collecting decoder output ------------------------------------------------------- */

#define MAX_COLLECT 4096

typedef struct {
    glove_frame_t frames[MAX_COLLECT];
    size_t n_frames;
    char lines[64][GLOVE_TEXT_MAX + 1];
    size_t n_lines;
} collect_t;

static void on_frame(void *ctx, const glove_frame_t *frame)
{
    collect_t *c = ctx;
    if (c->n_frames < MAX_COLLECT) {
        c->frames[c->n_frames] = *frame;
    }
    c->n_frames++;
}

static void on_text(void *ctx, const char *line, size_t len)
{
    collect_t *c = ctx;
    if (len != strlen(line)) {
        fprintf(stderr, "on_text: len %zu != strlen %zu\n", len, strlen(line));
        g_failures++;
    }
    if (c->n_lines < 64) {
        memcpy(c->lines[c->n_lines], line, len + 1);
    }
    c->n_lines++;
}

static collect_t g_collect;

static void decode_chunked(glove_decoder_t *d, const uint8_t *data, size_t n, size_t chunk)
{
    memset(&g_collect, 0, sizeof(g_collect));
    glove_decoder_init(d, on_frame, on_text, &g_collect);
    for (size_t i = 0; i < n; i += chunk) {
        size_t k = (n - i < chunk) ? n - i : chunk;
        glove_decoder_feed(d, data + i, k);
    }
}

static void check_accounting(const glove_decoder_t *d, const char *what)
{
    const glove_decoder_stats_t *s = &d->stats;
    uint64_t sum = s->frame_bytes + s->text_bytes + s->skipped_bytes + glove_decoder_pending(d);
    CHECK(sum == s->bytes, "%s: %llu accounted of %llu bytes", what, (unsigned long long)sum,
          (unsigned long long)s->bytes);
}

/* ---- tests --------------------------------------------------------------------------- */

static void test_crc(void)
{
    const char *s = VEC_CRC_ASCII;
    uint16_t crc = glove_crc16((const uint8_t *)s, strlen(s));
    CHECK(crc == VEC_CRC_CHECK, "crc(\"%s\") = 0x%04X, want 0x%04X", s, crc, VEC_CRC_CHECK);
    /* incremental == one shot */
    uint16_t part = glove_crc16_update(0xFFFFu, (const uint8_t *)s, 4);
    part = glove_crc16_update(part, (const uint8_t *)s + 4, strlen(s) - 4);
    CHECK(part == crc, "incremental crc 0x%04X != 0x%04X", part, crc);
    CHECK(glove_crc16(NULL, 0) == 0xFFFFu, "crc of nothing is the init value");
}

static bool frames_equal(const glove_frame_t *a, const vec_frame_t *b)
{
    if (a->version != b->version || a->n_channels != b->n || a->sequence != b->sequence ||
        a->timestamp_us != b->timestamp_us) {
        return false;
    }
    return memcmp(a->values, b->values, sizeof(uint16_t) * b->n) == 0;
}

static void test_vectors(void)
{
    static const size_t chunks[] = {1, 2, 3, 7, 38, 100000};
    static glove_decoder_t d;
    for (size_t ci = 0; ci < VEC_N_CASES; ci++) {
        const vec_case_t *v = &vec_cases[ci];
        for (size_t k = 0; k < sizeof(chunks) / sizeof(chunks[0]); k++) {
            decode_chunked(&d, v->bytes, v->n_bytes, chunks[k]);
            const glove_decoder_stats_t *s = &d.stats;
            const glove_decoder_stats_t *e = &v->stats;
#define SAME(field)                                                                         \
    CHECK(s->field == e->field, "%s (chunk %zu): " #field " %llu, want %llu", v->name,      \
          chunks[k], (unsigned long long)s->field, (unsigned long long)e->field)
            SAME(bytes);
            SAME(frames);
            SAME(crc_errors);
            SAME(bad_length);
            SAME(bad_version);
            SAME(text_lines);
            SAME(frame_bytes);
            SAME(text_bytes);
            SAME(skipped_bytes);
#undef SAME
            CHECK(glove_decoder_pending(&d) == v->pending, "%s: pending %zu, want %zu",
                  v->name, glove_decoder_pending(&d), v->pending);
            CHECK(g_collect.n_frames == v->n_frames, "%s: %zu frames, want %zu", v->name,
                  g_collect.n_frames, v->n_frames);
            for (size_t i = 0; i < v->n_frames && i < g_collect.n_frames; i++) {
                CHECK(frames_equal(&g_collect.frames[i], &v->frames[i]),
                      "%s (chunk %zu): frame %zu differs", v->name, chunks[k], i);
            }
            CHECK(g_collect.n_lines == v->n_lines, "%s: %zu lines, want %zu", v->name,
                  g_collect.n_lines, v->n_lines);
            for (size_t i = 0; i < v->n_lines && i < g_collect.n_lines; i++) {
                CHECK(strcmp(g_collect.lines[i], v->lines[i]) == 0, "%s: line %zu '%s' != '%s'",
                      v->name, i, g_collect.lines[i], v->lines[i]);
            }
            check_accounting(&d, v->name);
        }
        /* clean streams must be exactly what the encoder writes */
        const glove_decoder_stats_t *e = &v->stats;
        if (e->skipped_bytes == 0 && e->text_bytes == 0 && v->pending == 0 && e->frames > 0) {
            uint8_t buf[8 * GLOVE_MAX_FRAME];
            size_t n = 0;
            for (size_t i = 0; i < v->n_frames; i++) {
                glove_frame_t f;
                memset(&f, 0, sizeof(f));
                f.n_channels = v->frames[i].n;
                f.sequence = v->frames[i].sequence;
                f.timestamp_us = v->frames[i].timestamp_us;
                memcpy(f.values, v->frames[i].values, sizeof(uint16_t) * f.n_channels);
                n += glove_frame_encode(&f, buf + n, sizeof(buf) - n);
            }
            CHECK(n == v->n_bytes && memcmp(buf, v->bytes, n) == 0,
                  "%s: encoder output differs from the vector", v->name);
        }
    }
}

static void test_encode_errors(void)
{
    glove_frame_t f;
    uint8_t buf[GLOVE_MAX_FRAME + 1];
    memset(&f, 0, sizeof(f));
    f.n_channels = 0;
    CHECK(glove_frame_encode(&f, buf, sizeof(buf)) == 0, "0 channels refused");
    f.n_channels = GLOVE_MAX_CHANNELS + 1;
    CHECK(glove_frame_encode(&f, buf, sizeof(buf)) == 0, "33 channels refused");
    f.n_channels = 10;
    CHECK(glove_frame_encode(&f, buf, GLOVE_FRAME_SIZE(10) - 1) == 0, "short buffer refused");
    CHECK(glove_frame_encode(&f, buf, GLOVE_FRAME_SIZE(10)) == 38, "exact buffer accepted");
    CHECK(glove_frame_encode(NULL, buf, sizeof(buf)) == 0, "NULL frame refused");
    f.version = 7; /* ignored: the encoder always writes its own version */
    glove_frame_encode(&f, buf, sizeof(buf));
    CHECK(buf[2] == GLOVE_PROTOCOL_VERSION, "version byte %u", buf[2]);
    CHECK(GLOVE_PROTOCOL_VERSION == VEC_PROTOCOL_VERSION, "vectors are for this version");
}

static void test_commands(void)
{
    glove_device_t dev = {VEC_DEV_FW, vec_dev_names, VEC_DEV_N_CHANNELS, VEC_DEV_ADC_BITS,
                          VEC_DEV_OVERSAMPLE, VEC_DEV_RATE, VEC_DEV_MAX_RATE};
    char reply[GLOVE_REPLY_MAX];
    for (size_t i = 0; i < VEC_N_COMMANDS; i++) {
        const vec_command_t *c = &vec_commands[i];
        size_t n = glove_device_handle_line(&dev, c->line, strlen(c->line), reply, sizeof(reply));
        if (c->reply == NULL) {
            CHECK(n == 0, "'%s': no reply expected, got '%s'", c->line, reply);
            continue;
        }
        char want[GLOVE_REPLY_MAX + 4];
        snprintf(want, sizeof(want), "%s\r\n", c->reply);
        CHECK(n == strlen(want) && strcmp(reply, want) == 0, "'%s': reply '%s', want '%s'",
              c->line, n ? reply : "", c->reply);
    }
    CHECK(dev.rate_hz == 2000, "rate after the command steps: %u", (unsigned)dev.rate_hz);

    /* a tiny reply buffer truncates but stays a terminated line */
    char small[8];
    size_t n = glove_device_handle_line(&dev, "INFO", 4, small, sizeof(small));
    CHECK(n == 7 && strcmp(small, "INFO \r\n") == 0, "truncated reply '%s' (%zu)", small, n);
    CHECK(glove_device_handle_line(&dev, "PING", 4, small, 3) == 0, "no room: no reply");

    /* parser details not visible in the replies */
    glove_command_t cmd = glove_command_parse("RATE 4294967295", 15, UINT32_MAX);
    CHECK(cmd.type == GLOVE_CMD_RATE_SET && cmd.rate_hz == UINT32_MAX, "largest u32 parses");
    cmd = glove_command_parse("RATE 4294967296", 15, UINT32_MAX);
    CHECK(cmd.type == GLOVE_CMD_ERROR && cmd.error == GLOVE_ERR_RANGE, "u32 overflow: RANGE");
    cmd = glove_command_parse("RATE\t250\r", 9, 2000);
    CHECK(cmd.type == GLOVE_CMD_RATE_SET && cmd.rate_hz == 250, "tab separator");
    cmd = glove_command_parse("RATE 0250", 9, 2000);
    CHECK(cmd.type == GLOVE_CMD_RATE_SET && cmd.rate_hz == 250, "leading zero");
    cmd = glove_command_parse("RATES 5", 7, 2000);
    CHECK(cmd.error == GLOVE_ERR_UNKNOWN_COMMAND, "RATES is not RATE");
    const char with_nul[] = {'P', 'I', '\0', 'N', 'G'};
    cmd = glove_command_parse(with_nul, sizeof(with_nul), 2000);
    CHECK(cmd.error == GLOVE_ERR_UNKNOWN_COMMAND, "embedded NUL is not PING");
    n = glove_device_handle_line(&dev, with_nul, sizeof(with_nul), reply, sizeof(reply));
    CHECK(strstr(reply, "PI?NG") != NULL, "unprintable bytes masked in the reply: '%s'", reply);
}

/* Every reply, even INFO of a 32-channel device, reaches the host decoder as one line. */
static void test_info_reply_decodes(void)
{
    static const char *const names[GLOVE_MAX_CHANNELS] = {
        "little_t", "little_t", "little_t", "little_t", "little_t", "little_t", "little_t",
        "little_t", "little_t", "little_t", "little_t", "little_t", "little_t", "little_t",
        "little_t", "little_t", "little_t", "little_t", "little_t", "little_t", "little_t",
        "little_t", "little_t", "little_t", "little_t", "little_t", "little_t", "little_t",
        "little_t", "little_t", "little_t", "little_t"};
    glove_device_t dev = {"1.0.0-emulator", names, GLOVE_MAX_CHANNELS, 12, 1024, 4000000000u,
                          4000000000u};
    char reply[GLOVE_REPLY_MAX];
    size_t n = glove_device_handle_line(&dev, "INFO", 4, reply, sizeof(reply));
    CHECK(n > 300 && strstr(reply, ",little_t\r\n") != NULL, "long INFO not truncated (%zu)", n);
    static glove_decoder_t d;
    decode_chunked(&d, (const uint8_t *)reply, n, 1);
    CHECK(g_collect.n_lines == 1 && strncmp(g_collect.lines[0], reply, n - 2) == 0 &&
              strlen(g_collect.lines[0]) == n - 2,
          "INFO reply decoded as %zu lines", g_collect.n_lines);
}

static void test_line_reader(void)
{
    glove_line_reader_t r;
    glove_line_reader_init(&r);
    const char *input = "PING\r\nRATE 5\n\rINFO\r";
    const char *line = NULL;
    size_t len = 0;
    char got[8][GLOVE_LINE_MAX + 1];
    size_t n_got = 0;
    for (const char *p = input; *p != '\0'; p++) {
        glove_line_status_t st = glove_line_reader_push(&r, *p, &line, &len);
        CHECK(st != GLOVE_LINE_TOO_LONG, "no long line here");
        if (st == GLOVE_LINE_READY && len > 0 && n_got < 8) {
            memcpy(got[n_got++], line, len + 1);
        }
    }
    CHECK(n_got == 3 && strcmp(got[0], "PING") == 0 && strcmp(got[1], "RATE 5") == 0 &&
              strcmp(got[2], "INFO") == 0,
          "lines: %zu", n_got);

    glove_line_reader_init(&r);
    glove_line_status_t last = GLOVE_LINE_PENDING;
    for (int i = 0; i < 100; i++) {
        last = glove_line_reader_push(&r, 'X', &line, &len);
        CHECK(last == GLOVE_LINE_PENDING, "pending while the line grows");
    }
    last = glove_line_reader_push(&r, '\n', &line, &len);
    CHECK(last == GLOVE_LINE_TOO_LONG, "100 bytes is too long");
    last = glove_line_reader_push(&r, 'A', &line, &len);
    last = glove_line_reader_push(&r, '\n', &line, &len);
    CHECK(last == GLOVE_LINE_READY && len == 1 && line[0] == 'A', "recovers after a long line");

    glove_line_reader_init(&r);
    for (unsigned i = 0; i < GLOVE_LINE_MAX; i++) {
        glove_line_reader_push(&r, 'Y', &line, &len);
    }
    last = glove_line_reader_push(&r, '\n', &line, &len);
    CHECK(last == GLOVE_LINE_READY && len == GLOVE_LINE_MAX, "a line of exactly the maximum");
}

static void test_filter(void)
{
    glove_oversampler_t o;
    glove_oversampler_reset(&o, 3, false);
    CHECK(glove_oversampler_value(&o, 0) == 0, "no readings: 0");
    glove_oversampler_add(&o, 0, 1);
    glove_oversampler_add(&o, 0, 2); /* mean 1.5 rounds half up */
    CHECK(glove_oversampler_value(&o, 0) == 2, "mean of 1,2 -> %u", glove_oversampler_value(&o, 0));
    glove_oversampler_add(&o, 1, 4095);
    glove_oversampler_add(&o, 1, 4095);
    glove_oversampler_add(&o, 1, 4094); /* 4094.67 -> 4095 */
    CHECK(glove_oversampler_value(&o, 1) == 4095, "-> %u", glove_oversampler_value(&o, 1));
    glove_oversampler_add(&o, 3, 100); /* no such channel */
    CHECK(glove_oversampler_value(&o, 3) == 0, "bad channel ignored");

    glove_oversampler_reset(&o, 1, true);
    const uint16_t spiky[] = {1000, 1002, 4095, 998, 1000, 0, 1001, 999};
    for (size_t i = 0; i < 8; i++) {
        glove_oversampler_add(&o, 0, spiky[i]);
    }
    CHECK(glove_oversampler_value(&o, 0) == 1000, "trimmed mean %u",
          glove_oversampler_value(&o, 0));
    glove_oversampler_reset(&o, 1, false);
    for (size_t i = 0; i < 8; i++) {
        glove_oversampler_add(&o, 0, spiky[i]);
    }
    CHECK(glove_oversampler_value(&o, 0) == 1262, "plain mean %u", glove_oversampler_value(&o, 0));

    glove_oversampler_reset(&o, 1, true); /* trim needs 3 readings */
    glove_oversampler_add(&o, 0, 10);
    glove_oversampler_add(&o, 0, 20);
    CHECK(glove_oversampler_value(&o, 0) == 15, "2 readings: plain mean");

    glove_oversampler_reset(&o, 2, false); /* saturation-free up to the limit */
    for (unsigned i = 0; i < GLOVE_MAX_OVERSAMPLE + 10; i++) {
        glove_oversampler_add(&o, 0, 65535);
        glove_oversampler_add(&o, 1, (uint16_t)(i < GLOVE_MAX_OVERSAMPLE ? 7 : 60000));
    }
    CHECK(o.ch[0].count == GLOVE_MAX_OVERSAMPLE, "count capped");
    CHECK(glove_oversampler_value(&o, 0) == 65535, "max readings exact");
    CHECK(glove_oversampler_value(&o, 1) == 7, "readings past the cap ignored");
    glove_frame_t f;
    glove_oversampler_to_frame(&o, &f);
    CHECK(f.n_channels == 2 && f.values[0] == 65535 && f.values[1] == 7, "to frame");
    glove_oversampler_reset(&o, 200, false);
    CHECK(o.n_channels == GLOVE_MAX_CHANNELS, "channel count clamped");
}

/* xorshift32: deterministic fuzz */
static uint32_t g_rng = 0x12345678u;
static uint32_t rnd(void)
{
    g_rng ^= g_rng << 13;
    g_rng ^= g_rng >> 17;
    g_rng ^= g_rng << 5;
    return g_rng;
}

static void test_fuzz_random_bytes(void)
{
    static uint8_t data[200000];
    static glove_decoder_t d;
    for (int round = 0; round < 4; round++) {
        for (size_t i = 0; i < sizeof(data); i++) {
            uint32_t r = rnd();
            /* round 1 and 3: dense with sync bytes and plausible headers */
            if ((round & 1) && (r & 7u) == 0) {
                data[i] = (r & 8u) ? GLOVE_SYNC0 : GLOVE_SYNC1;
            } else if ((round & 1) && (r & 15u) == 1) {
                data[i] = (uint8_t)(GLOVE_PROTOCOL_VERSION + ((r >> 8) & 1u));
            } else {
                data[i] = (uint8_t)(r >> 16);
            }
        }
        decode_chunked(&d, data, sizeof(data), 1 + (rnd() % 97u));
        check_accounting(&d, "random bytes");
        CHECK(d.stats.bytes == sizeof(data), "all bytes seen");
        /* a random frame passing the CRC needs sync, version, length and 16 CRC bits */
        CHECK(d.stats.frames <= 2, "random data decoded as %llu frames",
              (unsigned long long)d.stats.frames);
    }
}

static void test_fuzz_corrupted_stream(void)
{
    enum { N = 3000 };
    static uint8_t data[N * GLOVE_MAX_FRAME];
    static bool corrupted[N];
    static glove_decoder_t d;
    size_t n = 0;
    size_t n_corrupt = 0, n_corrupt_body = 0;
    for (uint32_t i = 0; i < N; i++) {
        glove_frame_t f;
        memset(&f, 0, sizeof(f));
        f.n_channels = (uint8_t)(1u + rnd() % GLOVE_MAX_CHANNELS);
        f.sequence = i;
        f.timestamp_us = ((uint64_t)rnd() << 32) | rnd();
        for (unsigned c = 0; c < f.n_channels; c++) {
            f.values[c] = (uint16_t)rnd();
        }
        size_t k = glove_frame_encode(&f, data + n, sizeof(data) - n);
        corrupted[i] = (rnd() % 5u) == 0;
        if (corrupted[i]) {
            size_t at = rnd() % k;
            data[n + at] ^= (uint8_t)(1u + rnd() % 255u);
            n_corrupt++;
            n_corrupt_body += at >= 2;
        }
        n += k;
    }
    decode_chunked(&d, data, n, 1 + (rnd() % 61u));
    check_accounting(&d, "corrupted stream");
    CHECK(d.stats.frames == N - n_corrupt, "good frames %llu, want %zu",
          (unsigned long long)d.stats.frames, N - n_corrupt);
    size_t j = 0;
    bool order_ok = true;
    for (uint32_t i = 0; i < N && j < g_collect.n_frames; i++) {
        if (!corrupted[i]) {
            order_ok &= g_collect.frames[j++].sequence == i;
        }
    }
    CHECK(order_ok, "exactly the intact frames, in order");
    CHECK(glove_decoder_bad_frames(&d) >= n_corrupt_body,
          "bad frames %llu < %zu frames corrupted after their sync bytes",
          (unsigned long long)glove_decoder_bad_frames(&d), n_corrupt_body);
}

int main(void)
{
    test_crc();
    test_vectors();
    test_encode_errors();
    test_commands();
    test_info_reply_decodes();
    test_line_reader();
    test_filter();
    test_fuzz_random_bytes();
    test_fuzz_corrupted_stream();
    printf("test_protocol: %d checks, %d failures (%u vector cases, %u command steps)\n",
           g_checks, g_failures, VEC_N_CASES, VEC_N_COMMANDS);
    return g_failures == 0 ? 0 : 1;
}
