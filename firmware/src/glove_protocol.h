/*
 * glove_protocol.h - the Augmented Dexmo potentiometer board's serial protocol.
 *
 * Portable C99, no allocation, no libc beyond <string.h>: it builds for the Teensy 4.x
 * (Cortex-M7), for the host emulator and for the host unit tests. The byte layout is
 * specified in firmware/PROTOCOL.md; this header is its reference implementation.
 *
 *   frame  = A5 5A | version (u8) | payload length L (u8) | payload | CRC-16 (u16 LE)
 *   payload = sequence (u32 LE) | timestamp_us (u64 LE) | N x value (u16 LE),  L = 12 + 2 N
 *   CRC-16/CCITT-FALSE over version, length and payload (not the sync bytes).
 *
 * Device -> host: binary frames and ASCII reply lines ("PONG\r\n"). Host -> device: ASCII
 * command lines ("RATE 500\n"). Reply text never contains the sync byte 0xA5 (it is ASCII),
 * which is how the host decoder tells text from frames.
 */
#ifndef GLOVE_PROTOCOL_H
#define GLOVE_PROTOCOL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* ---- frame layout ------------------------------------------------------------------ */

#define GLOVE_SYNC0 0xA5u
#define GLOVE_SYNC1 0x5Au
#define GLOVE_PROTOCOL_VERSION 1u

#define GLOVE_HEADER_SIZE 4u     /* sync0, sync1, version, payload length */
#define GLOVE_FIXED_PAYLOAD 12u  /* sequence (4) + timestamp_us (8) */
#define GLOVE_CRC_SIZE 2u
#define GLOVE_MAX_CHANNELS 32u
#define GLOVE_MIN_PAYLOAD (GLOVE_FIXED_PAYLOAD + 2u)                        /* 1 channel */
#define GLOVE_MAX_PAYLOAD (GLOVE_FIXED_PAYLOAD + 2u * GLOVE_MAX_CHANNELS)  /* 76 */
#define GLOVE_FRAME_SIZE(n) (GLOVE_HEADER_SIZE + GLOVE_FIXED_PAYLOAD + 2u * (n) + GLOVE_CRC_SIZE)
#define GLOVE_MAX_FRAME GLOVE_FRAME_SIZE(GLOVE_MAX_CHANNELS)                /* 82 */

/** One decoded (or to be encoded) frame. */
typedef struct {
    uint8_t version;       /**< protocol version, GLOVE_PROTOCOL_VERSION when encoding */
    uint8_t n_channels;    /**< 1 .. GLOVE_MAX_CHANNELS */
    uint32_t sequence;     /**< frame counter since boot, wraps at 2^32 */
    uint64_t timestamp_us; /**< device clock at sampling time, microseconds since boot */
    uint16_t values[GLOVE_MAX_CHANNELS]; /**< raw ADC counts, channel order of the map */
} glove_frame_t;

/** CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no final xor.
 *  Check value: crc("123456789") == 0x29B1. */
uint16_t glove_crc16(const uint8_t *data, size_t n);
/** Continue a CRC-16/CCITT-FALSE over more bytes (start with crc = 0xFFFF). */
uint16_t glove_crc16_update(uint16_t crc, const uint8_t *data, size_t n);

/** Encode a frame (its version field is ignored: GLOVE_PROTOCOL_VERSION is written).
 *  Returns the number of bytes written, GLOVE_FRAME_SIZE(n_channels), or 0 when
 *  n_channels is out of range or out_size is too small. */
size_t glove_frame_encode(const glove_frame_t *frame, uint8_t *out, size_t out_size);

/* ---- streaming decoder (host side) ------------------------------------------------- */

#define GLOVE_TEXT_MAX 512u /* longest reply line the decoder reports, without newline */

/** Decoder counters. Every byte fed ends up in exactly one of frame_bytes, text_bytes,
 *  skipped_bytes, or is still pending (glove_decoder_pending). */
typedef struct {
    uint64_t bytes;         /**< bytes fed */
    uint64_t frames;        /**< good frames delivered */
    uint64_t crc_errors;    /**< header valid, CRC mismatch */
    uint64_t bad_length;    /**< sync found, payload length impossible */
    uint64_t bad_version;   /**< sync found, unknown protocol version */
    uint64_t text_lines;    /**< ASCII lines delivered */
    uint64_t frame_bytes;   /**< bytes of good frames */
    uint64_t text_bytes;    /**< bytes of delivered lines, newline included */
    uint64_t skipped_bytes; /**< garbage: everything else */
} glove_decoder_stats_t;

typedef void (*glove_frame_cb)(void *ctx, const glove_frame_t *frame);
/** line: NUL-terminated, without trailing CR/LF; len == strlen(line) > 0. */
typedef void (*glove_text_cb)(void *ctx, const char *line, size_t len);

typedef struct {
    uint8_t buf[GLOVE_MAX_FRAME]; /* candidate frame, buf[0] == GLOVE_SYNC0 when len > 0 */
    size_t len;
    char text[GLOVE_TEXT_MAX + 1];
    size_t text_len;
    bool text_overflow;           /* current line too long: discard it up to its newline */
    glove_decoder_stats_t stats;
    glove_frame_cb on_frame;
    glove_text_cb on_text;
    void *ctx;
} glove_decoder_t;

/** Reset a decoder; either callback may be NULL. */
void glove_decoder_init(glove_decoder_t *d, glove_frame_cb on_frame, glove_text_cb on_text,
                        void *ctx);
/** Feed any number of bytes, in chunks of any size: the result does not depend on how the
 *  stream is cut. Callbacks run from inside this call. */
void glove_decoder_feed(glove_decoder_t *d, const uint8_t *data, size_t n);
/** Bytes held back while waiting for the rest of a frame or line. */
size_t glove_decoder_pending(const glove_decoder_t *d);
/** Bad frames seen so far: crc_errors + bad_length + bad_version. */
uint64_t glove_decoder_bad_frames(const glove_decoder_t *d);

/* ---- text commands (device side) --------------------------------------------------- */

#define GLOVE_LINE_MAX 64u  /* longest command line accepted, without newline */
#define GLOVE_REPLY_MAX 512u /* a reply, CR LF and NUL included; <= GLOVE_TEXT_MAX + 3 */

/* a reply always fits in one line of the host decoder */
typedef char glove_reply_fits_decoder_t[(GLOVE_REPLY_MAX <= GLOVE_TEXT_MAX + 3u) ? 1 : -1];

typedef enum {
    GLOVE_CMD_NONE = 0, /* empty line: no reply */
    GLOVE_CMD_PING,
    GLOVE_CMD_INFO,
    GLOVE_CMD_RATE_GET, /* "RATE" alone */
    GLOVE_CMD_RATE_SET, /* "RATE <hz>" */
    GLOVE_CMD_ERROR
} glove_cmd_type_t;

typedef enum {
    GLOVE_ERR_NONE = 0,
    GLOVE_ERR_UNKNOWN_COMMAND,
    GLOVE_ERR_BAD_ARG,
    GLOVE_ERR_RANGE,
    GLOVE_ERR_TOO_LONG
} glove_cmd_error_t;

typedef struct {
    glove_cmd_type_t type;
    glove_cmd_error_t error;
    uint32_t rate_hz; /* RATE_SET; for GLOVE_ERR_RANGE the rejected value (saturated) */
} glove_command_t;

/** Parse one command line (no newline; case-insensitive; surrounding blanks ignored).
 *  max_rate_hz bounds RATE: 0 .. max_rate_hz, 0 stops the stream. */
glove_command_t glove_command_parse(const char *line, size_t len, uint32_t max_rate_hz);

/** Collects command bytes into lines. CR, LF or CR LF end a line. */
typedef struct {
    char buf[GLOVE_LINE_MAX + 1];
    size_t len;
    bool overflow;
} glove_line_reader_t;

typedef enum {
    GLOVE_LINE_PENDING = 0,
    GLOVE_LINE_READY = 1,    /* *line, *len valid until the next push */
    GLOVE_LINE_TOO_LONG = 2  /* a line longer than GLOVE_LINE_MAX ended: reply an error */
} glove_line_status_t;

void glove_line_reader_init(glove_line_reader_t *r);
glove_line_status_t glove_line_reader_push(glove_line_reader_t *r, char c, const char **line,
                                           size_t *len);

/** What the device tells the host; rate_hz is changed by RATE commands. */
typedef struct {
    const char *firmware_version;     /* e.g. "1.0.0" */
    const char *const *channel_names; /* n_channels names, e.g. "thumb_f" */
    uint8_t n_channels;
    uint8_t adc_bits;
    uint16_t oversample;
    uint32_t rate_hz;
    uint32_t max_rate_hz;
} glove_device_t;

/** The firmware's channel map: F and T potentiometers of each digit, thumb first. */
#define GLOVE_DEFAULT_N_CHANNELS 10u
extern const char *const glove_default_channel_names[GLOVE_DEFAULT_N_CHANNELS];

/** Execute one command line on dev and write the reply ("...\r\n", NUL-terminated) into
 *  reply. Returns the reply length without NUL, 0 for no reply (empty line). cap should be
 *  GLOVE_REPLY_MAX; a shorter buffer truncates the reply but keeps its "\r\n". */
size_t glove_device_handle_line(glove_device_t *dev, const char *line, size_t len, char *reply,
                                size_t cap);
/** The reply to a line that was too long for the line reader. */
size_t glove_device_too_long_reply(char *reply, size_t cap);

#ifdef __cplusplus
}
#endif

#endif /* GLOVE_PROTOCOL_H */
