/* The messages of docs/wire-protocol.md (version 1.0): types, codes and payload layouts,
 * little-endian, decoded into plain structs and encoded from them. No I/O. */
#ifndef WIRE_H
#define WIRE_H

#include <stddef.h>
#include <stdint.h>

#define WIRE_MAJOR 1
#define WIRE_MINOR 0
/* the largest frame body (header + payload + CRC) sent or accepted (section 1) */
#define WIRE_MAX_FRAME 4096
/* a receiver discards more than this many bytes without an END */
#define WIRE_MAX_ENCODED (2 * WIRE_MAX_FRAME + 2)
#define WIRE_HEADER 4
#define WIRE_CRC 4
#define WIRE_MAX_PAYLOAD (WIRE_MAX_FRAME - WIRE_HEADER - WIRE_CRC)
#define WIRE_NO_LIMIT 0xFFFFFFFFu
#define WIRE_SAMPLE_RATE_HZ 10000u

enum wire_type {
    WT_HELLO = 0x01, WT_CONFIGURE = 0x02, WT_SIM_TRIAL = 0x03, WT_ARM = 0x04, WT_ABORT = 0x05,
    WT_SETPOINT = 0x06, WT_PING = 0x07,
    WT_HELLO_INFO = 0x81, WT_ACK = 0x82, WT_SAMPLES = 0x83, WT_EVENT = 0x84, WT_SUMMARY = 0x85,
    WT_ERROR = 0x86, WT_HEARTBEAT = 0x87,
};

enum wire_error {
    WE_CRC = 1, WE_SEQUENCE_GAP = 2, WE_VERSION = 3, WE_UNKNOWN_TYPE = 4, WE_BAD_LENGTH = 5,
    WE_BAD_VALUE = 6, WE_UNSUPPORTED = 7, WE_BAD_STATE = 8, WE_OVERRUN = 9, WE_SENSOR = 10,
    WE_TX_OVERFLOW = 11, WE_INTERNAL = 12,
};

enum wire_capability {
    CAP_SIMULATION = 1, CAP_LIVE_SETPOINT = 2, CAP_OPEN_LOOP = 4, CAP_SETPOINT_CHANNEL = 8,
};

enum wire_channel {
    CH_FORCE = 1, CH_VELOCITY = 2, CH_VOLTAGE = 4, CH_SETPOINT = 8, CH_TRUE_FORCE = 16,
};
#define CH_KNOWN 0x1Fu

enum wire_threshold { AT_F1 = 0, AT_F2 = 1, AT_NEVER = 2 };

enum wire_controller_flag {
    CF_DECOUPLING = 1, CF_LOAD_COMPENSATION = 2, CF_COMPUTATION_DELAY = 4, CF_ANTI_WINDUP = 8,
    CF_OPEN_LOOP = 16,
};
#define CF_KNOWN 0x1Fu

enum wire_event { EV_F1 = 1, EV_F2 = 2, EV_RELEASE = 3, EV_SETPOINT_APPLIED = 4 };
enum wire_end { END_RELEASED = 0, END_MAX_SAMPLES = 1, END_ABORTED = 2, END_PRESS_OVER = 3 };
enum wire_state { STATE_IDLE = 0, STATE_CONFIGURED = 1, STATE_STREAMING = 2 };
enum wire_summary_flag { SF_NO_F1 = 1, SF_NO_F2 = 2, SF_NO_RELEASE = 4 };

/* payload sizes of the fixed messages */
#define WIRE_HELLO_LEN 4
#define WIRE_HELLO_INFO_LEN 48
#define WIRE_PLATE_LEN 64
#define WIRE_CONFIGURE_LEN 128
#define WIRE_SIM_TRIAL_LEN 44
#define WIRE_U32_LEN 4 /* ARM, ABORT, PING */
#define WIRE_SETPOINT_LEN 32
#define WIRE_ACK_LEN 4
#define WIRE_SAMPLES_HEADER 16
#define WIRE_EVENT_LEN 12
#define WIRE_SUMMARY_LEN 40
#define WIRE_ERROR_HEADER 6
#define WIRE_ERROR_TEXT 200
#define WIRE_HEARTBEAT_LEN 12

/* The stored plate, bending then longitudinal (HELLO_INFO order). */
typedef struct {
    double resonance_hz, bandwidth_rad_s, gain_m_s_per_v, modal_mass_kg;
} wire_mode;
typedef struct {
    wire_mode mode[2];
} wire_plate;

typedef struct {
    double f1_n, f2_n, release_n;
    double setpoint_m_s[4]; /* U_Bd, U_Bq, U_Ld, U_Lq */
    double drive_frequency_hz, response_time_s, voltage_limit_v;
    double finger_b1_n_s_m[2]; /* bending, longitudinal damping at 1 N */
    double finger_exponent;
    uint32_t inversion_delay_samples, tail_samples, max_samples;
    uint8_t bending_on, longitudinal_on, invert_bending_at, debounce_samples;
    uint8_t controller_flags;
    uint16_t channels, decimation, samples_per_frame;
} wire_configure;

typedef struct {
    uint64_t seed;
    double peak_force_n, press_rate_n_s, hold_s, release_rate_n_s;
    uint8_t fidelity;
} wire_sim_trial;

typedef struct {
    uint32_t trial_id, n_samples;
    int32_t k_f1, k_f2, k_release;
    uint8_t flags, end_reason;
    uint32_t overruns;
    float busy_mean_us, busy_max_us, late_max_us;
} wire_summary;

/* little-endian access */
static inline uint16_t le_u16(const uint8_t *p) { return (uint16_t)(p[0] | (p[1] << 8)); }
static inline uint32_t le_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}
static inline uint64_t le_u64(const uint8_t *p)
{
    return (uint64_t)le_u32(p) | ((uint64_t)le_u32(p + 4) << 32);
}
double le_f64(const uint8_t *p);
void put_u16(uint8_t *p, uint16_t v);
void put_u32(uint8_t *p, uint32_t v);
void put_f32(uint8_t *p, float v);
void put_f64(uint8_t *p, double v);

/* Decoders: the payload must have exactly the message's size (checked by the caller). */
void wire_decode_configure(const uint8_t *p, wire_configure *c);
void wire_decode_sim_trial(const uint8_t *p, wire_sim_trial *s);
void wire_decode_setpoint(const uint8_t *p, double sp[4]);

/* Encoders: write the payload into out, return its length. */
size_t wire_encode_hello_info(uint8_t *out, uint32_t capabilities, const char *firmware_id,
                              const wire_plate *plate);
size_t wire_encode_ack(uint8_t *out, uint16_t acked_seq, uint8_t acked_type);
size_t wire_encode_event(uint8_t *out, uint32_t trial_id, uint32_t k, uint8_t kind,
                         uint16_t ref_seq);
size_t wire_encode_summary(uint8_t *out, const wire_summary *s);
size_t wire_encode_error(uint8_t *out, uint16_t code, uint16_t ref_seq, uint8_t ref_type,
                         const char *text);
size_t wire_encode_heartbeat(uint8_t *out, uint32_t token, uint32_t uptime_ms, uint8_t state);
void wire_encode_samples_header(uint8_t *out, uint32_t trial_id, uint32_t first, uint16_t count,
                                uint16_t stride, uint16_t channels);

/* float32 values per record of a channel mask (0 for an invalid mask) */
unsigned wire_record_width(uint16_t channels);
/* the most records a SAMPLES frame of this mask holds */
unsigned wire_max_records(uint16_t channels);
/* the ERROR code's name ("crc", ...) */
const char *wire_error_name(unsigned code);

#endif
