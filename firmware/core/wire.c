/* Little-endian payload codec of docs/wire-protocol.md section 4. */
#include "wire.h"

#include <string.h>

double le_f64(const uint8_t *p)
{
    uint64_t u = le_u64(p);
    double d;
    memcpy(&d, &u, sizeof d);
    return d;
}

void put_u16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}

void put_u32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
    p[2] = (uint8_t)(v >> 16);
    p[3] = (uint8_t)(v >> 24);
}

void put_f32(uint8_t *p, float v)
{
    uint32_t u;
    memcpy(&u, &v, sizeof u);
    put_u32(p, u);
}

void put_f64(uint8_t *p, double v)
{
    uint64_t u;
    memcpy(&u, &v, sizeof u);
    put_u32(p, (uint32_t)u);
    put_u32(p + 4, (uint32_t)(u >> 32));
}

void wire_decode_configure(const uint8_t *p, wire_configure *c)
{
    c->f1_n = le_f64(p);
    c->f2_n = le_f64(p + 8);
    c->release_n = le_f64(p + 16);
    for (int i = 0; i < 4; i++)
        c->setpoint_m_s[i] = le_f64(p + 24 + 8 * i);
    c->drive_frequency_hz = le_f64(p + 56);
    c->response_time_s = le_f64(p + 64);
    c->voltage_limit_v = le_f64(p + 72);
    c->finger_b1_n_s_m[0] = le_f64(p + 80);
    c->finger_b1_n_s_m[1] = le_f64(p + 88);
    c->finger_exponent = le_f64(p + 96);
    c->inversion_delay_samples = le_u32(p + 104);
    c->tail_samples = le_u32(p + 108);
    c->max_samples = le_u32(p + 112);
    c->bending_on = p[116];
    c->longitudinal_on = p[117];
    c->invert_bending_at = p[118];
    c->debounce_samples = p[119];
    c->controller_flags = p[120];
    /* p[121] reserved */
    c->channels = le_u16(p + 122);
    c->decimation = le_u16(p + 124);
    c->samples_per_frame = le_u16(p + 126);
}

void wire_decode_sim_trial(const uint8_t *p, wire_sim_trial *s)
{
    s->seed = le_u64(p);
    s->peak_force_n = le_f64(p + 8);
    s->press_rate_n_s = le_f64(p + 16);
    s->hold_s = le_f64(p + 24);
    s->release_rate_n_s = le_f64(p + 32);
    s->fidelity = p[40];
}

void wire_decode_setpoint(const uint8_t *p, double sp[4])
{
    for (int i = 0; i < 4; i++)
        sp[i] = le_f64(p + 8 * i);
}

size_t wire_encode_hello_info(uint8_t *out, uint32_t capabilities, const char *firmware_id,
                              const wire_plate *plate)
{
    memset(out, 0, WIRE_HELLO_INFO_LEN);
    out[0] = WIRE_MAJOR;
    out[1] = WIRE_MINOR;
    put_u16(out + 2, WIRE_MAX_FRAME);
    put_u32(out + 4, capabilities);
    put_u32(out + 8, WIRE_SAMPLE_RATE_HZ);
    size_t n = strlen(firmware_id);
    memcpy(out + 12, firmware_id, n > 32 ? 32 : n);
    if (!plate)
        return WIRE_HELLO_INFO_LEN;
    out[44] = 1;
    for (int m = 0; m < 2; m++) {
        const wire_mode *md = &plate->mode[m];
        uint8_t *q = out + WIRE_HELLO_INFO_LEN + 32 * m;
        put_f64(q, md->resonance_hz);
        put_f64(q + 8, md->bandwidth_rad_s);
        put_f64(q + 16, md->gain_m_s_per_v);
        put_f64(q + 24, md->modal_mass_kg);
    }
    return WIRE_HELLO_INFO_LEN + WIRE_PLATE_LEN;
}

size_t wire_encode_ack(uint8_t *out, uint16_t acked_seq, uint8_t acked_type)
{
    put_u16(out, acked_seq);
    out[2] = acked_type;
    out[3] = 0;
    return WIRE_ACK_LEN;
}

size_t wire_encode_event(uint8_t *out, uint32_t trial_id, uint32_t k, uint8_t kind,
                         uint16_t ref_seq)
{
    put_u32(out, trial_id);
    put_u32(out + 4, k);
    out[8] = kind;
    out[9] = 0;
    put_u16(out + 10, ref_seq);
    return WIRE_EVENT_LEN;
}

size_t wire_encode_summary(uint8_t *out, const wire_summary *s)
{
    put_u32(out, s->trial_id);
    put_u32(out + 4, s->n_samples);
    put_u32(out + 8, (uint32_t)s->k_f1);
    put_u32(out + 12, (uint32_t)s->k_f2);
    put_u32(out + 16, (uint32_t)s->k_release);
    out[20] = s->flags;
    out[21] = s->end_reason;
    out[22] = out[23] = 0;
    put_u32(out + 24, s->overruns);
    put_f32(out + 28, s->busy_mean_us);
    put_f32(out + 32, s->busy_max_us);
    put_f32(out + 36, s->late_max_us);
    return WIRE_SUMMARY_LEN;
}

size_t wire_encode_error(uint8_t *out, uint16_t code, uint16_t ref_seq, uint8_t ref_type,
                         const char *text)
{
    put_u16(out, code);
    put_u16(out + 2, ref_seq);
    out[4] = ref_type;
    out[5] = 0;
    size_t n = strlen(text);
    if (n > WIRE_ERROR_TEXT) {
        /* cut on a UTF-8 character boundary (the texts are ASCII, but say so once) */
        n = WIRE_ERROR_TEXT;
        while (n > 0 && ((uint8_t)text[n] & 0xC0) == 0x80)
            n--;
    }
    memcpy(out + WIRE_ERROR_HEADER, text, n);
    return WIRE_ERROR_HEADER + n;
}

size_t wire_encode_heartbeat(uint8_t *out, uint32_t token, uint32_t uptime_ms, uint8_t state)
{
    put_u32(out, token);
    put_u32(out + 4, uptime_ms);
    out[8] = state;
    out[9] = out[10] = out[11] = 0;
    return WIRE_HEARTBEAT_LEN;
}

void wire_encode_samples_header(uint8_t *out, uint32_t trial_id, uint32_t first, uint16_t count,
                                uint16_t stride, uint16_t channels)
{
    put_u32(out, trial_id);
    put_u32(out + 4, first);
    put_u16(out + 8, count);
    put_u16(out + 10, stride);
    put_u16(out + 12, channels);
    out[14] = out[15] = 0;
}

unsigned wire_record_width(uint16_t channels)
{
    if (channels == 0 || (channels & ~CH_KNOWN))
        return 0;
    return ((channels & CH_FORCE) ? 1u : 0u) + ((channels & CH_VELOCITY) ? 4u : 0u) +
           ((channels & CH_VOLTAGE) ? 4u : 0u) + ((channels & CH_SETPOINT) ? 4u : 0u) +
           ((channels & CH_TRUE_FORCE) ? 1u : 0u);
}

unsigned wire_max_records(uint16_t channels)
{
    unsigned w = wire_record_width(channels);
    return w ? (WIRE_MAX_PAYLOAD - WIRE_SAMPLES_HEADER) / (4u * w) : 0u;
}

const char *wire_error_name(unsigned code)
{
    static const char *const names[] = {
        "?", "crc", "sequence_gap", "version_mismatch", "unknown_type", "bad_length",
        "bad_value", "unsupported", "bad_state", "overrun", "sensor", "tx_overflow", "internal",
    };
    return code < sizeof names / sizeof names[0] ? names[code] : "?";
}
