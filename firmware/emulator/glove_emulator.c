/*
 * glove_emulator.c - the potentiometer board on a host, for tests without hardware.
 *
 * Built from the same portable sources as the firmware (frame encoder, command parser): it
 * opens a pseudo-terminal (or an existing tty), prints the path a driver should open as the
 * first line on stdout, answers PING / INFO / RATE like the board, and streams frames of a
 * waveform or of a CSV of raw counts at the requested rate, paced by clock_nanosleep on
 * absolute CLOCK_MONOTONIC deadlines. Fault injection options make the driver's error paths
 * testable: corrupt, dropped or garbage frames, a device that goes silent, a cable pulled
 * and plugged back (the pty closed and a new one opened behind the same --link path).
 *
 * Run with --help for the options. On exit it prints one "glove_emulator: key=value ..."
 * statistics line on stderr.
 */
#define _GNU_SOURCE

#include <errno.h>
#include <fcntl.h>
#include <getopt.h>
#include <math.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "glove_protocol.h"

#define EMU_FIRMWARE_VERSION "1.0.0-emulator"
#define EMU_ADC_BITS 12u
#define EMU_OVERSAMPLE 8u
#ifndef EMU_MAX_RATE_HZ
#define EMU_MAX_RATE_HZ 5000u /* the board's limit is GLOVE_MAX_RATE in the sketch: 2000 */
#endif
#define OUTQ_CAP (64u * 1024u)
#define NS_PER_S 1000000000ull

typedef enum { WAVE_SINE, WAVE_RAMP, WAVE_CONST } waveform_t;

typedef struct {
    /* options */
    const char *tty_path;
    const char *link_path;
    const char *csv_path;
    unsigned n_channels;
    uint32_t initial_rate;
    waveform_t waveform;
    double freq_hz, amplitude, offset;
    unsigned long long corrupt_every, drop_every, garbage_every, exit_after, mute_after;
    unsigned long long replug_after;
    double replug_delay_s;
    int silent;
    int absolute_time;
    uint32_t seed;

    /* port */
    int fd;       /* master side (pty) or the tty: we read commands and write frames here */
    int slave_fd; /* pty only: held open so the pty survives a driver closing its end */
    char slave_path[256];
    int connected;
    uint64_t reconnect_at_ns;

    /* device */
    glove_device_t dev;
    const char *names[GLOVE_MAX_CHANNELS];
    char name_store[GLOVE_MAX_CHANNELS][16];
    glove_line_reader_t reader;
    uint32_t sequence;
    uint64_t t0_ns;
    uint8_t outq[OUTQ_CAP];
    size_t outq_len;

    /* csv playback */
    uint16_t *csv;
    size_t csv_rows;

    /* statistics */
    unsigned long long produced, queued, dropped_full, dropped_injected, corrupted, garbage,
        unplugged, replugs, commands, write_errors;
} emu_t;

static volatile sig_atomic_t g_stop = 0;

static void on_signal(int sig)
{
    (void)sig;
    g_stop = 1;
}

static uint64_t mono_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * NS_PER_S + (uint64_t)ts.tv_nsec;
}

static struct timespec to_timespec(uint64_t ns)
{
    struct timespec ts;
    ts.tv_sec = (time_t)(ns / NS_PER_S);
    ts.tv_nsec = (long)(ns % NS_PER_S);
    return ts;
}

static uint32_t rnd(emu_t *e)
{
    uint32_t x = e->seed;
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    e->seed = x;
    return x;
}

static void die(const char *msg)
{
    fprintf(stderr, "glove_emulator: %s: %s\n", msg, strerror(errno));
    exit(2);
}

/* ---- port ---------------------------------------------------------------------------- */

static void make_raw(int fd)
{
    struct termios t;
    if (tcgetattr(fd, &t) == 0) {
        cfmakeraw(&t);
        tcsetattr(fd, TCSANOW, &t);
    }
}

static void update_link(emu_t *e)
{
    if (e->link_path == NULL) {
        return;
    }
    char tmp[512];
    snprintf(tmp, sizeof(tmp), "%s.tmp%ld", e->link_path, (long)getpid());
    unlink(tmp);
    if (symlink(e->slave_path, tmp) != 0 || rename(tmp, e->link_path) != 0) {
        die("cannot create the --link symlink");
    }
}

static void open_pty(emu_t *e)
{
    int m = posix_openpt(O_RDWR | O_NOCTTY);
    if (m < 0 || grantpt(m) != 0 || unlockpt(m) != 0 ||
        ptsname_r(m, e->slave_path, sizeof(e->slave_path)) != 0) {
        die("cannot create a pseudo-terminal");
    }
    int s = open(e->slave_path, O_RDWR | O_NOCTTY);
    if (s < 0) {
        die("cannot open the pseudo-terminal's slave side");
    }
    make_raw(s); /* binary data must pass untouched: no echo, no CR/LF translation */
    fcntl(m, F_SETFL, fcntl(m, F_GETFL) | O_NONBLOCK);
    e->fd = m;
    e->slave_fd = s;
    e->connected = 1;
    update_link(e);
}

static void open_tty(emu_t *e)
{
    int fd = open(e->tty_path, O_RDWR | O_NOCTTY | O_NONBLOCK);
    if (fd < 0) {
        die(e->tty_path);
    }
    if (isatty(fd)) {
        make_raw(fd);
    }
    snprintf(e->slave_path, sizeof(e->slave_path), "%s", e->tty_path);
    e->fd = fd;
    e->slave_fd = -1;
    e->connected = 1;
}

/* The cable is pulled: both ends of the pty go away, so the driver's reads fail. */
static void unplug(emu_t *e, uint64_t now)
{
    close(e->fd);
    if (e->slave_fd >= 0) {
        close(e->slave_fd);
    }
    e->fd = -1;
    e->slave_fd = -1;
    e->connected = 0;
    e->outq_len = 0; /* what was in flight is lost with the cable */
    glove_line_reader_init(&e->reader);
    e->reconnect_at_ns = now + (uint64_t)(e->replug_delay_s * 1e9);
    fprintf(stderr, "glove_emulator: unplugged after %llu frames\n", e->produced);
}

static void replug(emu_t *e)
{
    open_pty(e);
    e->replugs++;
    fprintf(stderr, "glove_emulator: plugged in again at %s\n", e->slave_path);
}

/* ---- output -------------------------------------------------------------------------- */

static int enqueue(emu_t *e, const void *data, size_t n)
{
    if (e->outq_len + n > OUTQ_CAP) {
        return 0;
    }
    memcpy(e->outq + e->outq_len, data, n);
    e->outq_len += n;
    return 1;
}

static void flush_out(emu_t *e)
{
    while (e->connected && e->outq_len > 0) {
        ssize_t n = write(e->fd, e->outq, e->outq_len);
        if (n > 0) {
            e->outq_len -= (size_t)n;
            memmove(e->outq, e->outq + n, e->outq_len);
        } else if (n < 0 && errno == EINTR) {
            continue;
        } else {
            if (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK) {
                e->write_errors++;
            }
            return; /* the reader is behind: keep the rest for later */
        }
    }
}

/* ---- commands ------------------------------------------------------------------------ */

static void handle_input(emu_t *e)
{
    uint8_t buf[512];
    for (;;) {
        ssize_t n = read(e->fd, buf, sizeof(buf));
        if (n <= 0) {
            return; /* EAGAIN, or EIO from a pty with no reader: nothing to do */
        }
        if (e->silent) {
            continue;
        }
        for (ssize_t i = 0; i < n; i++) {
            const char *line = NULL;
            size_t len = 0;
            char reply[GLOVE_REPLY_MAX];
            size_t r = 0;
            glove_line_status_t st = glove_line_reader_push(&e->reader, (char)buf[i], &line, &len);
            if (st == GLOVE_LINE_READY) {
                r = glove_device_handle_line(&e->dev, line, len, reply, sizeof(reply));
                e->commands += r > 0;
            } else if (st == GLOVE_LINE_TOO_LONG) {
                r = glove_device_too_long_reply(reply, sizeof(reply));
                e->commands++;
            }
            if (r > 0) {
                enqueue(e, reply, r);
            }
        }
    }
}

/* Wait up to timeout_ns for commands or room to write; serve both. */
static void serve(emu_t *e, uint64_t timeout_ns)
{
    if (!e->connected) {
        struct timespec ts = to_timespec(timeout_ns);
        nanosleep(&ts, NULL);
        return;
    }
    struct pollfd p = {e->fd, POLLIN, 0};
    if (e->outq_len > 0) {
        p.events |= POLLOUT;
    }
    struct timespec ts = to_timespec(timeout_ns);
    int r = ppoll(&p, 1, &ts, NULL);
    if (r > 0) {
        if (p.revents & POLLIN) {
            handle_input(e);
        }
        flush_out(e);
    }
}

/* ---- frames -------------------------------------------------------------------------- */

static uint16_t clamp_count(double v)
{
    const double max = (double)((1u << EMU_ADC_BITS) - 1u);
    if (v < 0.0) {
        return 0;
    }
    if (v > max) {
        return (uint16_t)max;
    }
    return (uint16_t)lround(v);
}

static void fill_values(emu_t *e, glove_frame_t *f, double t)
{
    f->n_channels = (uint8_t)e->n_channels;
    for (unsigned c = 0; c < e->n_channels; c++) {
        if (e->csv != NULL) {
            f->values[c] = e->csv[(f->sequence % e->csv_rows) * e->n_channels + c];
        } else if (e->waveform == WAVE_RAMP) {
            f->values[c] = (uint16_t)((f->sequence + 100u * c) & 0xFFFu);
        } else if (e->waveform == WAVE_CONST) {
            f->values[c] = clamp_count(e->offset + c);
        } else {
            const double phase = 2.0 * M_PI * (e->freq_hz * t + (double)c / e->n_channels);
            f->values[c] = clamp_count(e->offset + e->amplitude * sin(phase));
        }
    }
}

static int every(unsigned long long n, unsigned long long count)
{
    return n > 0 && count % n == 0;
}

static void produce_frame(emu_t *e, uint64_t now)
{
    glove_frame_t f;
    memset(&f, 0, sizeof(f));
    f.sequence = e->sequence++;
    /* like the board: microseconds since start; or the host's CLOCK_MONOTONIC, so a test on
     * the same machine can measure the true latency of each frame */
    f.timestamp_us = (e->absolute_time ? now : now - e->t0_ns) / 1000u;
    fill_values(e, &f, (double)(now - e->t0_ns) * 1e-9);
    e->produced++;
    const unsigned long long k = e->produced; /* 1-based: --drop-every 10 drops the 10th */

    if (!e->connected) {
        e->unplugged++;
        return;
    }
    if (every(e->drop_every, k)) {
        e->dropped_injected++;
        return;
    }
    if (every(e->garbage_every, k)) {
        uint8_t junk[16];
        size_t n = 1 + rnd(e) % sizeof(junk);
        for (size_t i = 0; i < n; i++) {
            junk[i] = (uint8_t)rnd(e);
        }
        e->garbage += enqueue(e, junk, n);
    }
    uint8_t buf[GLOVE_MAX_FRAME];
    size_t n = glove_frame_encode(&f, buf, sizeof(buf));
    if (every(e->corrupt_every, k)) {
        /* one byte after the sync pair, XOR a nonzero value: CRC-16 catches every such hit */
        size_t at = 2 + (size_t)(e->corrupted % (n - 2));
        buf[at] ^= (uint8_t)(1u + rnd(e) % 255u);
        e->corrupted++;
    }
    if (enqueue(e, buf, n)) {
        e->queued++;
    } else {
        e->dropped_full++; /* like the board: never block, the host sees the sequence gap */
    }
}

/* ---- csv ----------------------------------------------------------------------------- */

static void load_csv(emu_t *e)
{
    FILE *fh = fopen(e->csv_path, "r");
    if (fh == NULL) {
        die(e->csv_path);
    }
    size_t cap = 1024, rows = 0;
    uint16_t *data = malloc(cap * e->n_channels * sizeof(uint16_t));
    char line[4096];
    unsigned lineno = 0;
    while (fgets(line, sizeof(line), fh) != NULL) {
        lineno++;
        char *p = line;
        while (*p == ' ' || *p == '\t') {
            p++;
        }
        if (*p == '\n' || *p == '\r' || *p == '\0' || *p == '#') {
            continue;
        }
        if (rows == 0 && (*p < '0' || *p > '9')) {
            continue; /* a header line */
        }
        if (rows == cap) {
            cap *= 2;
            data = realloc(data, cap * e->n_channels * sizeof(uint16_t));
        }
        for (unsigned c = 0; c < e->n_channels; c++) {
            char *end = NULL;
            errno = 0;
            unsigned long v = strtoul(p, &end, 10);
            if (end == p || errno != 0 || v > 65535ul) {
                fprintf(stderr, "glove_emulator: %s, line %u, column %u: expected a count "
                        "0..65535 (%u columns of integers)\n", e->csv_path, lineno, c + 1,
                        e->n_channels);
                exit(2);
            }
            data[rows * e->n_channels + c] = (uint16_t)v;
            p = end;
            while (*p == ' ' || *p == '\t' || *p == ',' || *p == ';') {
                p++;
            }
        }
        rows++;
    }
    fclose(fh);
    if (rows == 0) {
        fprintf(stderr, "glove_emulator: %s: no data rows\n", e->csv_path);
        exit(2);
    }
    e->csv = data;
    e->csv_rows = rows;
}

/* ---- main ---------------------------------------------------------------------------- */

static void usage(FILE *out)
{
    fputs(
        "usage: glove_emulator [options]\n"
        "  --tty PATH          use this tty (or file) instead of creating a pseudo-terminal\n"
        "  --link PATH         make PATH a symlink to the pty (kept across --replug-after)\n"
        "  --rate HZ           rate at start (default 100; 0: wait for a RATE command)\n"
        "  --channels N        channels per frame (default 10, max 32)\n"
        "  --waveform W        sine (default), ramp ((seq + 100 ch) mod 4096) or const\n"
        "  --freq HZ           sine frequency (default 0.5)\n"
        "  --amplitude COUNTS  sine amplitude (default 1500)\n"
        "  --offset COUNTS     sine centre / const value (default 2048)\n"
        "  --csv FILE          play raw counts: one row per frame, N integer columns, loops\n"
        "  --corrupt-every N   corrupt one byte of every Nth frame\n"
        "  --drop-every N      do not send every Nth frame (its sequence number is used)\n"
        "  --garbage-every N   write 1..16 random bytes before every Nth frame\n"
        "  --mute-after N      stop streaming after N frames (still answers commands)\n"
        "  --silent            never answer, never stream: a dead device\n"
        "  --replug-after N    after N frames close the pty, and open a new one after\n"
        "  --replug-delay S    S seconds (default 0.5); frames meanwhile are lost\n"
        "  --exit-after N      exit after N frames\n"
        "  --seed N            random seed for garbage and corruption (default 1)\n"
        "  --absolute-time     timestamps are CLOCK_MONOTONIC [us], not time since start\n"
        "The first stdout line is the pty's slave path (with --tty: that path); open it, or\n"
        "the --link path, which survives --replug-after. Statistics go to stderr on exit.\n",
        out);
}

static unsigned long long parse_count(const char *s, const char *opt)
{
    char *end = NULL;
    errno = 0;
    unsigned long long v = strtoull(s, &end, 10);
    if (end == s || *end != '\0' || errno != 0 || s[0] == '-') {
        fprintf(stderr, "glove_emulator: %s expects a non-negative integer, got '%s'\n", opt, s);
        exit(2);
    }
    return v;
}

static double parse_real(const char *s, const char *opt)
{
    char *end = NULL;
    double v = strtod(s, &end);
    if (end == s || *end != '\0' || !isfinite(v)) {
        fprintf(stderr, "glove_emulator: %s expects a number, got '%s'\n", opt, s);
        exit(2);
    }
    return v;
}

static void parse_args(emu_t *e, int argc, char **argv)
{
    enum {
        O_TTY = 256, O_LINK, O_RATE, O_CHANNELS, O_WAVEFORM, O_FREQ, O_AMPLITUDE, O_OFFSET,
        O_CSV, O_CORRUPT, O_DROP, O_GARBAGE, O_MUTE, O_SILENT, O_REPLUG, O_REPLUG_DELAY,
        O_EXIT, O_SEED, O_ABSOLUTE, O_HELP
    };
    static const struct option opts[] = {
        {"tty", required_argument, 0, O_TTY},
        {"link", required_argument, 0, O_LINK},
        {"rate", required_argument, 0, O_RATE},
        {"channels", required_argument, 0, O_CHANNELS},
        {"waveform", required_argument, 0, O_WAVEFORM},
        {"freq", required_argument, 0, O_FREQ},
        {"amplitude", required_argument, 0, O_AMPLITUDE},
        {"offset", required_argument, 0, O_OFFSET},
        {"csv", required_argument, 0, O_CSV},
        {"corrupt-every", required_argument, 0, O_CORRUPT},
        {"drop-every", required_argument, 0, O_DROP},
        {"garbage-every", required_argument, 0, O_GARBAGE},
        {"mute-after", required_argument, 0, O_MUTE},
        {"silent", no_argument, 0, O_SILENT},
        {"replug-after", required_argument, 0, O_REPLUG},
        {"replug-delay", required_argument, 0, O_REPLUG_DELAY},
        {"exit-after", required_argument, 0, O_EXIT},
        {"seed", required_argument, 0, O_SEED},
        {"absolute-time", no_argument, 0, O_ABSOLUTE},
        {"help", no_argument, 0, O_HELP},
        {0, 0, 0, 0},
    };
    int c;
    while ((c = getopt_long(argc, argv, "", opts, NULL)) != -1) {
        switch (c) {
        case O_TTY: e->tty_path = optarg; break;
        case O_LINK: e->link_path = optarg; break;
        case O_RATE: {
            unsigned long long r = parse_count(optarg, "--rate");
            if (r > EMU_MAX_RATE_HZ) {
                fprintf(stderr, "glove_emulator: --rate %llu above %u Hz\n", r, EMU_MAX_RATE_HZ);
                exit(2);
            }
            e->initial_rate = (uint32_t)r;
            break;
        }
        case O_CHANNELS:
            e->n_channels = (unsigned)parse_count(optarg, "--channels");
            if (e->n_channels < 1 || e->n_channels > GLOVE_MAX_CHANNELS) {
                fprintf(stderr, "glove_emulator: --channels must be 1..%u\n", GLOVE_MAX_CHANNELS);
                exit(2);
            }
            break;
        case O_WAVEFORM:
            if (strcmp(optarg, "sine") == 0) {
                e->waveform = WAVE_SINE;
            } else if (strcmp(optarg, "ramp") == 0) {
                e->waveform = WAVE_RAMP;
            } else if (strcmp(optarg, "const") == 0) {
                e->waveform = WAVE_CONST;
            } else {
                fprintf(stderr, "glove_emulator: --waveform: sine, ramp or const\n");
                exit(2);
            }
            break;
        case O_FREQ: e->freq_hz = parse_real(optarg, "--freq"); break;
        case O_AMPLITUDE: e->amplitude = parse_real(optarg, "--amplitude"); break;
        case O_OFFSET: e->offset = parse_real(optarg, "--offset"); break;
        case O_CSV: e->csv_path = optarg; break;
        case O_CORRUPT: e->corrupt_every = parse_count(optarg, "--corrupt-every"); break;
        case O_DROP: e->drop_every = parse_count(optarg, "--drop-every"); break;
        case O_GARBAGE: e->garbage_every = parse_count(optarg, "--garbage-every"); break;
        case O_MUTE: e->mute_after = parse_count(optarg, "--mute-after"); break;
        case O_SILENT: e->silent = 1; break;
        case O_REPLUG: e->replug_after = parse_count(optarg, "--replug-after"); break;
        case O_REPLUG_DELAY: e->replug_delay_s = parse_real(optarg, "--replug-delay"); break;
        case O_EXIT: e->exit_after = parse_count(optarg, "--exit-after"); break;
        case O_SEED: e->seed = (uint32_t)parse_count(optarg, "--seed") | 1u; break;
        case O_ABSOLUTE: e->absolute_time = 1; break;
        case O_HELP: usage(stdout); exit(0);
        default: usage(stderr); exit(2);
        }
    }
    if (optind < argc) {
        fprintf(stderr, "glove_emulator: unexpected argument '%s'\n", argv[optind]);
        usage(stderr);
        exit(2);
    }
    if (e->replug_after > 0 && e->tty_path != NULL) {
        fprintf(stderr, "glove_emulator: --replug-after needs a pseudo-terminal, not --tty\n");
        exit(2);
    }
}

static void init_device(emu_t *e)
{
    for (unsigned c = 0; c < e->n_channels; c++) {
        if (e->n_channels == GLOVE_DEFAULT_N_CHANNELS) {
            e->names[c] = glove_default_channel_names[c];
        } else {
            snprintf(e->name_store[c], sizeof(e->name_store[c]), "ch%u", c);
            e->names[c] = e->name_store[c];
        }
    }
    e->dev.firmware_version = EMU_FIRMWARE_VERSION;
    e->dev.channel_names = e->names;
    e->dev.n_channels = (uint8_t)e->n_channels;
    e->dev.adc_bits = EMU_ADC_BITS;
    e->dev.oversample = EMU_OVERSAMPLE;
    e->dev.rate_hz = e->initial_rate;
    e->dev.max_rate_hz = EMU_MAX_RATE_HZ;
    glove_line_reader_init(&e->reader);
}

static void print_stats(const emu_t *e)
{
    fprintf(stderr,
            "glove_emulator: produced=%llu queued=%llu dropped_full=%llu dropped_injected=%llu "
            "corrupted=%llu garbage=%llu unplugged=%llu replugs=%llu commands=%llu "
            "write_errors=%llu last_sequence=%ld\n",
            e->produced, e->queued, e->dropped_full, e->dropped_injected, e->corrupted,
            e->garbage, e->unplugged, e->replugs, e->commands, e->write_errors,
            e->produced ? (long)(e->sequence - 1u) : -1L);
}

/* Before exiting: give the reader up to a second to take what is queued. */
static void drain(emu_t *e)
{
    const uint64_t until = mono_ns() + NS_PER_S;
    while (e->connected && e->outq_len > 0 && mono_ns() < until && !g_stop) {
        serve(e, 10000000ull);
    }
}

int main(int argc, char **argv)
{
    static emu_t emu;
    emu_t *e = &emu;
    e->n_channels = GLOVE_DEFAULT_N_CHANNELS;
    e->initial_rate = 100;
    e->waveform = WAVE_SINE;
    e->freq_hz = 0.5;
    e->amplitude = 1500.0;
    e->offset = 2048.0;
    e->replug_delay_s = 0.5;
    e->seed = 1;
    e->fd = -1;
    e->slave_fd = -1;
    parse_args(e, argc, argv);
    init_device(e);
    if (e->csv_path != NULL) {
        load_csv(e);
    }

    struct sigaction sa;
    memset(&sa, 0, sizeof(sa));
    sa.sa_handler = on_signal; /* no SA_RESTART: sleeps return EINTR and we stop promptly */
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);

    if (e->tty_path != NULL) {
        open_tty(e);
    } else {
        open_pty(e);
    }
    printf("%s\n", e->slave_path); /* the pty's slave side (or the --tty path) */
    fflush(stdout);

    e->t0_ns = mono_ns();
    uint32_t rate = 0;
    uint64_t base_ns = 0, k = 0; /* deadline k is base + k / rate: no cumulative rounding */
    int muted = e->silent;
    while (!g_stop) {
        uint64_t now = mono_ns();
        if (!e->connected && now >= e->reconnect_at_ns) {
            replug(e);
        }
        if (e->dev.rate_hz != rate) { /* a RATE command: restart the schedule from now */
            rate = e->dev.rate_hz;
            base_ns = now;
            k = 1;
        }
        if (rate == 0 || muted) {
            serve(e, 50000000ull);
            continue;
        }
        const uint64_t deadline = base_ns + k * NS_PER_S / rate;
        /* serve commands while there is time, then sleep to the deadline exactly */
        while (!g_stop && e->dev.rate_hz == rate) {
            now = mono_ns();
            if (now + 300000u >= deadline) {
                break;
            }
            serve(e, deadline - now - 300000u);
        }
        if (g_stop || e->dev.rate_hz != rate) {
            continue;
        }
        struct timespec ts = to_timespec(deadline);
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR && !g_stop) {
        }
        if (g_stop) {
            break;
        }
        now = mono_ns();
        produce_frame(e, now);
        flush_out(e);
        k++;
        if (now > deadline + NS_PER_S / 4u) {
            /* far behind (the host stalled us): skip the missed slots instead of bursting;
             * they were never produced, so no sequence number is lost */
            base_ns = now;
            k = 1;
        }
        if (e->replug_after > 0 && e->produced == e->replug_after && e->connected) {
            unplug(e, now);
        }
        if (e->mute_after > 0 && e->produced >= e->mute_after) {
            muted = 1;
            fprintf(stderr, "glove_emulator: muted after %llu frames\n", e->produced);
        }
        if (e->exit_after > 0 && e->produced >= e->exit_after) {
            drain(e);
            break;
        }
    }
    print_stats(e);
    if (e->link_path != NULL) {
        char target[256];
        ssize_t n = readlink(e->link_path, target, sizeof(target) - 1);
        if (n > 0) {
            target[n] = '\0';
            if (strcmp(target, e->slave_path) == 0) {
                unlink(e->link_path);
            }
        }
    }
    return 0;
}
