/* The device state machine and the control period (device.h). Mirrors the reference
 * device, psychoclick/device/emulator/session.py, wherever docs/wire-protocol.md leaves a
 * choice: the same answers, texts and end rules, so a host cannot tell them apart but for
 * the float32 arithmetic of the loops. */
#include "device.h"

#include <math.h>
#include <string.h>

#include "../hal/hal.h"
#include "click.h"
#include "control.h"
#include "crc32.h"
#include "ring.h"
#include "slip.h"
#include "text.h"

#define HEARTBEAT_MS 250u
#define PARTIAL_FRAME_MS 100u
/* the device's own limit of a trial: 60 s (max_samples 0xFFFFFFFF) */
#define MAX_SAMPLES_CAP 600000u
#define RX_RING 4096u
#define TX_RING 16384u
/* room kept in the transmit ring for the answers to one command (HELLO_INFO and an ERROR,
 * or an ERROR and a SUMMARY, encoded at worst) */
#define REPLY_ROOM 1024u
#define RECORDS 256u /* a power of two */
#define RECORD_MAX 14u
#define EVENTS 8u
#define SP_EVENTS 4u

/* ------------------------------------------------------------------ shared with the tick */

typedef struct {
    uint8_t kind;
    uint32_t k;
} click_event;

typedef struct {
    uint32_t k;
    uint16_t seq;
} sp_event;

/* what a trial runs with, fixed at CONFIGURE (the set-point rows may change while it runs) */
typedef struct {
    wire_configure cfg;
    pi_params pi;
    float sp_rows[6];    /* set-points, m/s: U_B, U_B inverted, U_L */
    float drive_rows[6]; /* what the loops get: the set-points, or the open-loop voltages */
    uint32_t max_samples;
    uint16_t width, per_frame;
} plan;

static struct {
    volatile uint8_t active; /* the tick runs the trial (set by the main loop, cleared by both) */
    uint8_t drive_on;
    plan p;
    uint32_t trial_id;
    uint32_t k; /* samples done */
    uint32_t n_press; /* the simulated press's samples (0: no such end) */
    uint64_t release_end; /* samples at which release + tail ends the trial */
    uint16_t next_record; /* samples until the next recorded one */
    click_logic click;
    pi_state pi[2];
    /* the end, seen by the main loop once ended is set */
    volatile uint8_t ended;
    uint8_t end_reason;
    uint8_t fault; /* WE_SENSOR, WE_TX_OVERFLOW, WE_OVERRUN or 0 */
    uint32_t n;
    /* live set-points, main -> tick */
    volatile uint8_t sp_pending;
    float sp_new[6], drive_new[6];
    uint16_t sp_seq;
    /* figures */
    uint64_t busy_sum, afe_sum;
    uint32_t busy_max, afe_max, core_max, overruns;
} isr;

static float records[RECORDS][RECORD_MAX];
static uint32_t record_stamp[RECORDS]; /* hal_cycles() at the tick that made it */
static volatile uint32_t rec_head, rec_tail;
static click_event events[EVENTS];
static volatile uint32_t ev_head, ev_tail;
static sp_event sp_events[SP_EVENTS];
static volatile uint32_t sp_head, sp_tail;

/* ------------------------------------------------------------------ main-loop state */

static struct {
    wire_plate plate;
    uint32_t caps;
    ring rx, tx;
    slip_decoder dec;
    uint8_t have_frame;    /* dec.body holds a frame not yet handled */
    enum slip_result frame_kind;
    uint32_t rx_last_ms;
    uint16_t tx_seq, rx_expected;
    uint8_t in_session, version_ok;
    uint8_t host_newer; /* the host's HELLO said a newer minor: longer payloads are its */
    uint32_t next_heartbeat_ms, started_ms;
    uint8_t configured, have_sim;
    plan cfg_plan;
    wire_sim_trial sim;
    uint64_t trials_armed; /* the simulated finger's own presses are numbered by it */
    uint16_t records_limit; /* device_limit_records_per_frame */
    /* streaming */
    uint8_t streaming;
    uint32_t records_sent;  /* records in frames sent */
    uint16_t frame_count;
    uint32_t frame_stamp; /* of the frame's last record */
    int32_t sent_k[3];    /* f1, f2, release as sent in EVENT frames (-1: not) */
    float late_max_us;
    device_diag diag;
} dev;

static uint8_t rx_buf[RX_RING], tx_buf[TX_RING];
static uint8_t frame_body[WIRE_MAX_FRAME];
static uint8_t frame_wire[WIRE_MAX_ENCODED];

/* ------------------------------------------------------------------ sending */

static int tx_room(size_t body_len)
{
    return ring_free(&dev.tx) >= 2 * body_len + 2;
}

/* one frame: type, seq, payload (already in frame_body + WIRE_HEADER), CRC, SLIP */
static void send_body(uint8_t type, size_t payload_len)
{
    uint8_t *b = frame_body;
    b[0] = type;
    b[1] = 0;
    put_u16(b + 2, dev.tx_seq);
    dev.tx_seq = (uint16_t)(dev.tx_seq + 1);
    size_t n = WIRE_HEADER + payload_len;
    put_u32(b + n, crc32(b, n));
    size_t len = slip_encode(frame_wire, b, n + WIRE_CRC);
    /* callers checked the room (tx_room); a frame is never split */
    ring_write(&dev.tx, frame_wire, (uint32_t)len);
    hal_link_kick();
}

static uint8_t *payload(void) { return frame_body + WIRE_HEADER; }

static void send_error(uint16_t code, const char *msg, uint16_t ref_seq, uint8_t ref_type)
{
    send_body(WT_ERROR, wire_encode_error(payload(), code, ref_seq, ref_type, msg));
}

static void send_ack(uint16_t seq, uint8_t type)
{
    send_body(WT_ACK, wire_encode_ack(payload(), seq, type));
}

static uint8_t heartbeat_state(void)
{
    return dev.streaming ? STATE_STREAMING : dev.configured ? STATE_CONFIGURED : STATE_IDLE;
}

static void send_heartbeat(uint32_t token)
{
    send_body(WT_HEARTBEAT, wire_encode_heartbeat(payload(), token,
                                                  hal_millis() - dev.started_ms,
                                                  heartbeat_state()));
}

/* ------------------------------------------------------------------ configuration */

/* The ranges of docs/wire-protocol.md section 4 (the reference device's
 * psychoclick/device/ranges.py, field for field and in its order, with its messages:
 * "'NAME' must be RULE (got NAME=VALUE)"). Every comparison is written so that NaN fails. */

static const char *const SETPOINT_NAMES[4] = {"u_bd_m_s", "u_bq_m_s", "u_ld_m_s", "u_lq_m_s"};
static const char *const THRESHOLD_NAMES[3] = {"bending_on", "longitudinal_on",
                                               "invert_bending_at"};

typedef struct {
    double lo, hi;
    uint8_t lo_open, hi_open;
    const char *text; /* the interval as the message says it, unit included */
} range;

static int in_range(double x, const range *r)
{
    if (!isfinite(x))
        return 0;
    int above = r->lo_open ? x > r->lo : x >= r->lo;
    int below = r->hi_open ? x < r->hi : x <= r->hi;
    return above && below;
}

static void plate_band(const wire_plate *p, double *lo, double *hi)
{
    /* PlateParameters.band_hz(): both modes within two full bandwidths */
    for (int m = 0; m < 2; m++) {
        const wire_mode *md = &p->mode[m];
        double half = 2 * md->bandwidth_rad_s / (2 * 3.141592653589793);
        double a = md->resonance_hz - half, b = md->resonance_hz + half;
        if (m == 0 || a < *lo)
            *lo = a;
        if (m == 0 || b > *hi)
            *hi = b;
    }
}

/* "'name' must be RULE (got name=VALUE)" */
static int fail_f(text *t, const char *name, const char *rule, double v)
{
    text_s(text_s(text_s(text_s(t, "'"), name), "' must be "), rule);
    text_s(text_f(text_s(text_s(text_s(t, " (got "), name), "="), v), ")");
    return WE_BAD_VALUE;
}

static int fail_u(text *t, const char *name, const char *rule, uint64_t v)
{
    text_s(text_s(text_s(text_s(t, "'"), name), "' must be "), rule);
    text_s(text_u(text_s(text_s(text_s(t, " (got "), name), "="), v), ")");
    return WE_BAD_VALUE;
}

static int check_in(text *t, const char *name, double v, const range *r)
{
    if (in_range(v, r))
        return 0;
    char rule[64] = "in ";
    size_t n = strlen(r->text);
    memcpy(rule + 3, r->text, n + 1);
    return fail_f(t, name, rule, v);
}

static const range SETPOINT_RANGE = {-10.0, 10.0, 0, 0, "[-10, 10] m/s"};

static int check_setpoints(const double sp[4], text *t)
{
    for (int i = 0; i < 4; i++)
        if (check_in(t, SETPOINT_NAMES[i], sp[i], &SETPOINT_RANGE))
            return WE_BAD_VALUE;
    return 0;
}

/* the CONFIGURE's ranges: 0, or the ERROR code with its text in t */
static int check_configure(const wire_configure *c, text *t)
{
    text_init(t);
    static const range f1 = {0.0, 100.0, 1, 0, "(0, 100] N"};
    static const range rt = {0.0, 1.0, 1, 0, "(0, 1] s"};
    static const range vmax = {0.0, 1000.0, 1, 0, "(0, 1000] V"};
    static const range damping = {0.0, 1000.0, 0, 0, "[0, 1000] N s/m"};
    static const range exponent = {0.0, 2.0, 1, 0, "(0, 2]"};
    if (check_in(t, "f1_n", c->f1_n, &f1) || check_setpoints(c->setpoint_m_s, t) ||
        check_in(t, "response_time_s", c->response_time_s, &rt) ||
        check_in(t, "voltage_limit_v", c->voltage_limit_v, &vmax) ||
        check_in(t, "finger_bending_n_s_m_at_1n", c->finger_b1_n_s_m[0], &damping) ||
        check_in(t, "finger_longitudinal_n_s_m_at_1n", c->finger_b1_n_s_m[1], &damping) ||
        check_in(t, "finger_force_exponent", c->finger_exponent, &exponent))
        return WE_BAD_VALUE;
    if (!(isfinite(c->f2_n) && c->f1_n < c->f2_n && c->f2_n <= 100.0)) {
        text_s(t, "'f2_n' must be in ('f1_n', 100] N (got f1_n=");
        text_s(text_f(text_s(text_f(t, c->f1_n), ", f2_n="), c->f2_n), ")");
        return WE_BAD_VALUE;
    }
    if (!(isfinite(c->release_n) && 0.0 <= c->release_n && c->release_n < c->f1_n)) {
        text_s(t, "'release_n' must be in [0, 'f1_n') N (got f1_n=");
        text_s(text_f(text_s(text_f(t, c->f1_n), ", release_n="), c->release_n), ")");
        return WE_BAD_VALUE;
    }
    double lo = 0, hi = 0;
    plate_band(&dev.plate, &lo, &hi);
    if (!(isfinite(c->drive_frequency_hz) && lo <= c->drive_frequency_hz &&
          c->drive_frequency_hz <= hi)) {
        text_s(text_f2(text_s(text_f2(text_s(t, "'drive_frequency_hz' must be in the plate's band ["),
                                      lo), ", "), hi), "] Hz");
        text_s(text_f(text_s(t, " (got drive_frequency_hz="), c->drive_frequency_hz), ")");
        return WE_BAD_VALUE;
    }
    if (!(c->response_time_s >= 2.0 / WIRE_SAMPLE_RATE_HZ))
        return fail_f(t, "response_time_s", "at least two sample periods (0.0002 s)",
                      c->response_time_s);
    if (c->inversion_delay_samples > 100000u)
        return fail_u(t, "inversion_delay_samples", "in [0, 100000]", c->inversion_delay_samples);
    if (c->tail_samples > MAX_SAMPLES_CAP && c->tail_samples != WIRE_NO_LIMIT)
        return fail_u(t, "tail_samples", "in [0, 600000] or 0xFFFFFFFF (no limit)",
                      c->tail_samples);
    if ((c->max_samples < 1 || c->max_samples > MAX_SAMPLES_CAP) && c->max_samples != WIRE_NO_LIMIT)
        return fail_u(t, "max_samples", "in [1, 600000] or 0xFFFFFFFF (no limit)", c->max_samples);
    const uint8_t codes[3] = {c->bending_on, c->longitudinal_on, c->invert_bending_at};
    for (int i = 0; i < 3; i++)
        if (codes[i] > AT_NEVER)
            return fail_u(t, THRESHOLD_NAMES[i], "in [0, 2]", codes[i]);
    if (c->invert_bending_at != AT_NEVER && !(c->bending_on < c->invert_bending_at)) {
        /* only a mode switched on by an earlier event can be inverted */
        text_s(t, "'invert_bending_at' must be 2 (never), or 1 (f2) after 'bending_on' 0 (f1) "
                  "(got bending_on=");
        text_s(text_u(text_s(text_u(t, c->bending_on), ", invert_bending_at="),
                      c->invert_bending_at), ")");
        return WE_BAD_VALUE;
    }
    if (c->debounce_samples < 1)
        return fail_u(t, "debounce_samples", "in [1, 255]", c->debounce_samples);
    if (c->decimation < 1 || c->decimation > 1000)
        return fail_u(t, "decimation", "in [1, 1000]", c->decimation);
    if (c->samples_per_frame < 1)
        return fail_u(t, "samples_per_frame", "in [1, 65535]", c->samples_per_frame);
    /* unknown bits are refused, not ignored: a session must not record a controller or a
     * stream the device did not run */
    if (c->controller_flags & ~CF_KNOWN) {
        text_s(text_hex(text_s(t, "'controller_flags' must be bits 0-4 only (got controller_flags="),
                        c->controller_flags, 2), ")");
        return WE_BAD_VALUE;
    }
    if (!(c->channels & CH_FORCE) || (c->channels & ~CH_KNOWN)) {
        text_s(text_hex(text_s(t, "'channels' must be bits 0-4 only, bit 0 (force) set (got "
                                  "channels="), c->channels, 4), ")");
        return WE_BAD_VALUE;
    }
    static const struct {
        uint16_t bit;
        uint32_t cap;
        uint8_t is_flag;
        const char *rule;
    } needs[3] = {
        {CF_OPEN_LOOP, CAP_OPEN_LOOP, 1, "open loop (bit 4) with capability open_loop"},
        {CH_SETPOINT, CAP_SETPOINT_CHANNEL, 0,
         "the setpoint channel (bit 3) with capability setpoint_channel"},
        {CH_TRUE_FORCE, CAP_SIMULATION, 0,
         "the true_force channel (bit 4) with capability simulation"},
    };
    for (int i = 0; i < 3; i++) {
        uint16_t field = needs[i].is_flag ? c->controller_flags : c->channels;
        if ((field & needs[i].bit) && !(dev.caps & needs[i].cap)) {
            const char *name = needs[i].is_flag ? "controller_flags" : "channels";
            text_s(text_s(text_s(text_s(t, "'"), name), "' must be "), needs[i].rule);
            text_s(text_hex(text_s(text_s(text_s(t, " (got "), name), "="), field, 0), ")");
            return WE_UNSUPPORTED;
        }
    }
    return 0;
}

/* the set-point rows from the four set-points (in double where the host computes in double) */
static void setpoint_rows(const wire_configure *c, const double sp[4], float sp_rows[6],
                          float drive_rows[6])
{
    double rows[3][2] = {{sp[0], sp[1]}, {-sp[0], -sp[1]}, {sp[2], sp[3]}};
    for (int r = 0; r < 3; r++) {
        sp_rows[2 * r] = (float)rows[r][0];
        sp_rows[2 * r + 1] = (float)rows[r][1];
        if (c->controller_flags & CF_OPEN_LOOP) {
            double v[2];
            open_loop_voltage(&dev.plate.mode[r == 2 ? 1 : 0], c->drive_frequency_hz, rows[r], v);
            drive_rows[2 * r] = (float)v[0];
            drive_rows[2 * r + 1] = (float)v[1];
        } else {
            drive_rows[2 * r] = sp_rows[2 * r];
            drive_rows[2 * r + 1] = sp_rows[2 * r + 1];
        }
    }
}

static void make_plan(plan *p, const wire_configure *c)
{
    p->cfg = *c;
    pi_tune(&p->pi, &dev.plate, c->drive_frequency_hz, c->response_time_s, c->voltage_limit_v,
            c->finger_b1_n_s_m, c->finger_exponent, c->controller_flags);
    setpoint_rows(c, c->setpoint_m_s, p->sp_rows, p->drive_rows);
    p->max_samples = c->max_samples == WIRE_NO_LIMIT ? MAX_SAMPLES_CAP : c->max_samples;
    p->width = (uint16_t)wire_record_width(c->channels);
    unsigned most = wire_max_records(c->channels);
    p->per_frame = (uint16_t)(c->samples_per_frame < most ? c->samples_per_frame : most);
    if (p->per_frame > dev.records_limit)
        p->per_frame = dev.records_limit;
}

/* ------------------------------------------------------------------ the control period */

static int fired_at(uint8_t code, int32_t *k)
{
    *k = code == AT_F1 ? isr.click.k_f1 : code == AT_F2 ? isr.click.k_f2 : -1;
    return *k >= 0;
}

static void push_event(uint8_t kind, uint32_t k)
{
    uint32_t h = ev_head;
    if (h - ev_tail < EVENTS) { /* at most three a trial: never full */
        events[h % EVENTS].kind = kind;
        events[h % EVENTS].k = k;
        RING_BARRIER();
        ev_head = h + 1;
    }
}

static void end_in_tick(uint8_t reason, uint8_t fault)
{
    isr.end_reason = reason;
    isr.fault = fault;
    isr.n = isr.k;
    isr.active = 0;
    RING_BARRIER();
    isr.ended = 1;
}

void device_tick(void)
{
    uint32_t c0 = hal_cycles();
    if (!isr.active) {
        if (isr.drive_on) {
            static const float zero[4] = {0, 0, 0, 0};
            hal_write_voltages(zero);
            isr.drive_on = 0;
        }
        return;
    }
    const plan *p = &isr.p;
    uint32_t k = isr.k;
    if (isr.sp_pending) {
        /* new set-points from this period on (SETPOINT during a trial) */
        memcpy(isr.p.sp_rows, isr.sp_new, sizeof isr.sp_new);
        memcpy(isr.p.drive_rows, isr.drive_new, sizeof isr.drive_new);
        uint32_t h = sp_head;
        if (h - sp_tail < SP_EVENTS) {
            sp_events[h % SP_EVENTS].k = k;
            sp_events[h % SP_EVENTS].seq = isr.sp_seq;
            RING_BARRIER();
            sp_head = h + 1;
        }
        RING_BARRIER();
        isr.sp_pending = 0;
    }
    float force, u[4], v[4];
    uint32_t a0 = hal_cycles();
    int bad = hal_read_force(&force);
    hal_read_velocities(u);
    uint32_t afe = hal_cycles() - a0;
    if (bad || !isfinite(force)) {
        end_in_tick(END_ABORTED, WE_SENSOR);
        return;
    }
    if (!(isfinite(u[0]) && isfinite(u[1]) && isfinite(u[2]) && isfinite(u[3]))) {
        end_in_tick(END_ABORTED, WE_INTERNAL); /* the lock-in gave no number: stop the drive */
        return;
    }
    unsigned fired = click_step(&isr.click, force, k);
    if (fired & FIRED_F1)
        push_event(EV_F1, k);
    if (fired & FIRED_F2)
        push_event(EV_F2, k);
    if (fired & FIRED_RELEASE)
        push_event(EV_RELEASE, k);
    /* which mode is driven at which set-point (section 4, steps 1-2) */
    int released = isr.click.state == CLICK_RELEASED;
    int32_t k_on, k_inv;
    int on_b = !released && fired_at(p->cfg.bending_on, &k_on);
    int on_l = !released && fired_at(p->cfg.longitudinal_on, &k_on);
    int inverted = on_b && fired_at(p->cfg.invert_bending_at, &k_inv) &&
                   (uint64_t)k >= (uint64_t)k_inv + p->cfg.inversion_delay_samples;
    const float *cmd_b = p->drive_rows + (inverted ? 2 : 0);
    const float *cmd_l = p->drive_rows + 4;
    float load = (p->pi.flags & CF_LOAD_COMPENSATION) ? pi_load(&p->pi, force) : 0.0f;
    pi_step(&p->pi, 0, &isr.pi[0], on_b, cmd_b, u, load, v);
    pi_step(&p->pi, 1, &isr.pi[1], on_l, cmd_l, u + 2, load, v + 2);
    uint32_t a1 = hal_cycles();
    hal_write_voltages(v);
    afe += hal_cycles() - a1;
    isr.drive_on = 1;
    if (isr.next_record == 0) {
        uint32_t h = rec_head;
        if (h - rec_tail >= RECORDS) {
            isr.k = k + 1;
            end_in_tick(END_ABORTED, WE_TX_OVERFLOW); /* the link did not drain */
            return;
        }
        float *r = records[h % RECORDS];
        unsigned j = 0;
        uint16_t ch = p->cfg.channels;
        if (ch & CH_FORCE)
            r[j++] = force;
        if (ch & CH_VELOCITY)
            for (int i = 0; i < 4; i++)
                r[j++] = u[i];
        if (ch & CH_VOLTAGE)
            for (int i = 0; i < 4; i++)
                r[j++] = v[i];
        if (ch & CH_SETPOINT) {
            const float *sb = p->sp_rows + (inverted ? 2 : 0);
            r[j++] = on_b ? sb[0] : 0.0f;
            r[j++] = on_b ? sb[1] : 0.0f;
            r[j++] = on_l ? p->sp_rows[4] : 0.0f;
            r[j++] = on_l ? p->sp_rows[5] : 0.0f;
        }
#ifdef FW_SIMULATION
        if (ch & CH_TRUE_FORCE)
            r[j++] = sim_true_force();
#endif
        record_stamp[h % RECORDS] = hal_tick_stamp();
        RING_BARRIER();
        rec_head = h + 1;
        isr.next_record = p->cfg.decimation;
    }
    isr.next_record--;
    uint32_t n = isr.k = k + 1;
    if ((fired & FIRED_RELEASE) && p->cfg.tail_samples != WIRE_NO_LIMIT)
        isr.release_end = (uint64_t)k + 1 + p->cfg.tail_samples;
    /* the end: the press is over, release + tail, max_samples (the emulator's priority when
     * two coincide) */
    if (isr.n_press && n >= isr.n_press)
        end_in_tick(END_PRESS_OVER, 0);
    else if ((uint64_t)n >= isr.release_end)
        end_in_tick(END_RELEASED, 0);
    else if (n >= p->max_samples)
        end_in_tick(END_MAX_SAMPLES, 0);
    uint32_t busy = hal_cycles() - c0;
    uint32_t core = busy - afe;
    isr.busy_sum += busy;
    isr.afe_sum += afe;
    if (busy > isr.busy_max)
        isr.busy_max = busy;
    if (afe > isr.afe_max)
        isr.afe_max = afe;
    if (core > isr.core_max)
        isr.core_max = core;
}

void device_tick_overrun(void)
{
    if (isr.active || isr.ended)
        isr.overruns++;
}

void device_tick_lost(void)
{
    if (isr.active)
        end_in_tick(END_ABORTED, WE_OVERRUN);
}

/* ------------------------------------------------------------------ trials, main side */

static uint32_t records_available(void) { return rec_head - rec_tail; }

static void trial_figures(wire_summary *s, uint32_t n)
{
    float per_us = (float)hal_cycles_per_us();
    s->overruns = isr.overruns;
    s->busy_mean_us = (float)((double)isr.busy_sum / (double)(n ? n : 1)) / per_us;
    s->busy_max_us = (float)isr.busy_max / per_us;
    s->late_max_us = dev.late_max_us;
    device_diag *d = &dev.diag;
    d->trial_id = isr.trial_id;
    d->periods = isr.k;
    d->total_sum = isr.busy_sum;
    d->afe_sum = isr.afe_sum;
    d->total_max = isr.busy_max;
    d->afe_max = isr.afe_max;
    d->core_max = isr.core_max;
    d->overruns = isr.overruns;
}

static void send_summary(uint32_t n, uint8_t reason)
{
    wire_summary s;
    s.trial_id = isr.trial_id;
    s.n_samples = n;
    s.k_f1 = dev.sent_k[0];
    s.k_f2 = dev.sent_k[1];
    s.k_release = dev.sent_k[2];
    /* the flags of what streamed (click.detect_events: no f1 sets no_f1 and no_f2 only) */
    if (s.k_f1 < 0)
        s.flags = SF_NO_F1 | SF_NO_F2;
    else
        s.flags = (uint8_t)((s.k_f2 < 0 ? SF_NO_F2 : 0) | (s.k_release < 0 ? SF_NO_RELEASE : 0));
    s.end_reason = reason;
    trial_figures(&s, n);
    send_body(WT_SUMMARY, wire_encode_summary(payload(), &s));
}

static void finish_streaming(void)
{
    dev.streaming = 0;
    dev.next_heartbeat_ms = hal_millis() + HEARTBEAT_MS;
    if (isr.sp_pending) {
        /* a SETPOINT the trial ended before applying: it is already the configured one,
         * for the next trial (acknowledged after the SUMMARY) */
        isr.sp_pending = 0;
        send_ack(isr.sp_seq, WT_SETPOINT);
    }
}

/* EVENT setpoint_applied and the ACK of each SETPOINT the tick applied */
static void send_setpoint_events(void)
{
    while (sp_head != sp_tail && tx_room(64)) {
        sp_event e = sp_events[sp_tail % SP_EVENTS];
        send_body(WT_EVENT, wire_encode_event(payload(), isr.trial_id, e.k,
                                              EV_SETPOINT_APPLIED, e.seq));
        send_ack(e.seq, WT_SETPOINT);
        RING_BARRIER();
        sp_tail = sp_tail + 1;
    }
}

/* The main loop ends the trial (ABORT, a link fault, a HELLO): the tick stops now; what it
 * measured but did not stream is dropped, and the SUMMARY counts the samples that streamed
 * (as the reference device does). */
static void abort_streaming(void)
{
    if (!dev.streaming)
        return;
    hal_tick_lock();
    isr.active = 0;
    hal_tick_unlock();
    rec_tail = rec_head;
    ev_tail = ev_head;
    send_setpoint_events();
    uint16_t stride = isr.p.cfg.decimation;
    uint32_t n = dev.records_sent ? (dev.records_sent - 1) * stride + 1 : 0;
    send_summary(n, END_ABORTED);
    isr.ended = 0;
    finish_streaming();
}

static void send_due_events(uint32_t last_sample, int all)
{
    while (ev_head != ev_tail) {
        click_event e = events[ev_tail % EVENTS];
        if (!all && e.k > last_sample)
            break;
        if (!tx_room(WIRE_HEADER + WIRE_EVENT_LEN + WIRE_CRC))
            return;
        send_body(WT_EVENT, wire_encode_event(payload(), isr.trial_id, e.k, e.kind, 0));
        dev.sent_k[e.kind - 1] = (int32_t)e.k;
        RING_BARRIER();
        ev_tail = ev_tail + 1;
    }
}

/* send the SAMPLES frame being built; 0 if the link has no room for it yet */
static int send_samples(void)
{
    size_t len = WIRE_SAMPLES_HEADER + 4u * isr.p.width * dev.frame_count;
    if (ring_free(&dev.tx) < 2 * (WIRE_HEADER + len + WIRE_CRC) + 2 + REPLY_ROOM)
        return 0;
    uint16_t stride = isr.p.cfg.decimation;
    wire_encode_samples_header(payload(), isr.trial_id, dev.records_sent * stride,
                               dev.frame_count, stride, isr.p.cfg.channels);
    send_body(WT_SAMPLES, len);
    uint32_t now = hal_cycles();
    float late = (float)(now - dev.frame_stamp) / (float)hal_cycles_per_us();
    if (late > dev.late_max_us)
        dev.late_max_us = late;
    dev.records_sent += dev.frame_count;
    dev.frame_count = 0;
    send_due_events((dev.records_sent - 1) * stride, 0);
    return 1;
}

static void pump_stream(void)
{
    if (!dev.streaming)
        return;
    send_setpoint_events();
    uint16_t width = isr.p.width;
    for (;;) {
        if (dev.frame_count == isr.p.per_frame) {
            if (!send_samples())
                return;
            continue;
        }
        if (!records_available())
            break;
        uint32_t t = rec_tail;
        uint8_t *dst = payload() + WIRE_SAMPLES_HEADER + 4u * width * dev.frame_count;
        for (unsigned j = 0; j < width; j++)
            put_f32(dst + 4 * j, records[t % RECORDS][j]);
        dev.frame_stamp = record_stamp[t % RECORDS];
        RING_BARRIER();
        rec_tail = t + 1;
        dev.frame_count++;
    }
    if (!isr.ended || records_available())
        return;
    /* the tick ended the trial and everything it measured is in frames: the last one */
    if (dev.frame_count && !send_samples())
        return;
    if (isr.fault && !tx_room(WIRE_HEADER + WIRE_ERROR_HEADER + WIRE_ERROR_TEXT + WIRE_CRC))
        return;
    if (!tx_room(256))
        return;
    send_due_events(0, 1);
    if (ev_head != ev_tail)
        return;
    uint16_t stride = isr.p.cfg.decimation;
    uint32_t n = isr.n;
    if (isr.fault) {
        text t;
        text_init(&t);
        if (isr.fault == WE_SENSOR)
            text_u(text_s(&t, "the force sensor failed at sample "), isr.n);
        else if (isr.fault == WE_INTERNAL)
            text_s(text_u(text_s(&t, "the velocity readings at sample "), isr.n),
                   " are not finite: the drive was stopped");
        else if (isr.fault == WE_TX_OVERFLOW)
            text_s(text_u(text_s(&t, "samples were dropped at sample "), isr.n),
                   ": the link did not drain");
        else
            text_s(text_u(text_s(&t, "the control loop missed a 100 us period at sample "), isr.n),
                   " (a period was lost)");
        send_error(isr.fault, t.buf, 0, 0);
        n = dev.records_sent ? (dev.records_sent - 1) * stride + 1 : 0;
    }
    send_summary(n, isr.end_reason);
    isr.ended = 0;
    finish_streaming();
}

static void start_trial(uint32_t trial_id)
{
    const plan *p = &dev.cfg_plan;
    memset(&isr.click, 0, sizeof isr.click);
    isr.p = *p;
    isr.trial_id = trial_id;
    isr.k = 0;
    isr.n_press = 0;
    isr.release_end = UINT64_MAX;
    isr.next_record = 0;
    click_init(&isr.click, p->cfg.f1_n, p->cfg.f2_n, p->cfg.release_n, p->cfg.debounce_samples);
    memset(isr.pi, 0, sizeof isr.pi);
    isr.ended = 0;
    isr.fault = 0;
    isr.sp_pending = 0;
    isr.busy_sum = isr.afe_sum = 0;
    isr.busy_max = isr.afe_max = isr.core_max = isr.overruns = 0;
    rec_head = rec_tail = 0;
    ev_head = ev_tail = 0;
    sp_head = sp_tail = 0;
    dev.trials_armed++;
#ifdef FW_SIMULATION
    sim_press press;
    uint64_t seed;
    if (dev.have_sim) {
        press.peak_force_n = dev.sim.peak_force_n;
        press.press_rate_n_s = dev.sim.press_rate_n_s;
        press.hold_s = dev.sim.hold_s;
        press.release_rate_n_s = dev.sim.release_rate_n_s;
        seed = dev.sim.seed;
    } else {
        sim_default_press(dev.trials_armed, &press, &seed);
    }
    sim_finger finger = {{p->cfg.finger_b1_n_s_m[0], p->cfg.finger_b1_n_s_m[1]},
                         p->cfg.finger_exponent};
    sim_arm(&press, seed, &finger, p->cfg.release_n, p->cfg.drive_frequency_hz);
    isr.n_press = sim_press_samples(); /* at least the approach and the tail: > 0 */
#endif
    dev.have_sim = 0; /* a SIM_TRIAL is for the next ARM only */
    dev.streaming = 1;
    dev.records_sent = 0;
    dev.frame_count = 0;
    dev.sent_k[0] = dev.sent_k[1] = dev.sent_k[2] = -1;
    dev.late_max_us = 0;
    RING_BARRIER();
    hal_tick_lock();
    isr.active = 1;
    hal_tick_unlock();
}

/* ------------------------------------------------------------------ commands */

static const char *message_name(uint8_t type)
{
    switch (type) {
    case WT_HELLO: return "Hello";
    case WT_CONFIGURE: return "Configure";
    case WT_SIM_TRIAL: return "SimTrial";
    case WT_ARM: return "Arm";
    case WT_ABORT: return "Abort";
    case WT_SETPOINT: return "Setpoint";
    case WT_PING: return "Ping";
    default: return "?";
    }
}

static size_t message_size(uint8_t type)
{
    switch (type) {
    case WT_HELLO: return WIRE_HELLO_LEN;
    case WT_CONFIGURE: return WIRE_CONFIGURE_LEN;
    case WT_SIM_TRIAL: return WIRE_SIM_TRIAL_LEN;
    case WT_SETPOINT: return WIRE_SETPOINT_LEN;
    default: return WIRE_U32_LEN;
    }
}

static void hello(uint16_t seq, const uint8_t *pl, size_t len)
{
    /* bytes 0-1 are the version in every version; a newer minor may send more. Too short
     * to read (or 1.0's shorter than its 4 bytes): answered, and nothing changes. */
    if (len < 2 || (pl[0] == WIRE_MAJOR && len < WIRE_HELLO_LEN)) {
        text t;
        text_init(&t);
        text_s(text_u(text_s(&t, "Hello has "), len), " payload bytes, not 4 or more");
        send_error(WE_BAD_LENGTH, t.buf, seq, WT_HELLO);
        return;
    }
    abort_streaming();
    /* the HELLO is frame 0 of the new session, whatever its seq says */
    dev.tx_seq = 0;
    dev.rx_expected = 1;
    dev.in_session = 1;
    dev.version_ok = pl[0] == WIRE_MAJOR;
    dev.host_newer = pl[1] > WIRE_MINOR;
    dev.configured = dev.have_sim = 0;
    dev.next_heartbeat_ms = hal_millis() + HEARTBEAT_MS;
    send_body(WT_HELLO_INFO, wire_encode_hello_info(payload(), dev.caps, hal_firmware_id(),
                                                    &dev.plate));
    if (!dev.version_ok)
        send_error(WE_VERSION, "the device speaks protocol 1", seq, WT_HELLO);
}

static void setpoints_between_trials(const double sp[4])
{
    if (!dev.configured)
        return; /* before any CONFIGURE: acknowledged, no effect */
    memcpy(dev.cfg_plan.cfg.setpoint_m_s, sp, sizeof dev.cfg_plan.cfg.setpoint_m_s);
    setpoint_rows(&dev.cfg_plan.cfg, sp, dev.cfg_plan.sp_rows, dev.cfg_plan.drive_rows);
}

static int check_sim_trial(const wire_sim_trial *s, text *t)
{
    static const range ranges[4] = {
        {0.0, 500.0, 1, 0, "(0, 500] N"}, {1e-3, 1e6, 0, 0, "[0.001, 1e+06] N/s"},
        {0.0, 3600.0, 0, 0, "[0, 3600] s"}, {1e-3, 1e6, 0, 0, "[0.001, 1e+06] N/s"}};
    static const char *const names[4] = {"peak_force_n", "press_rate_n_s", "hold_s",
                                         "release_rate_n_s"};
    const double v[4] = {s->peak_force_n, s->press_rate_n_s, s->hold_s, s->release_rate_n_s};
    text_init(t);
    for (int i = 0; i < 4; i++)
        if (check_in(t, names[i], v[i], &ranges[i]))
            return WE_BAD_VALUE;
    if (s->fidelity > 1)
        return fail_u(t, "fidelity", "0 (averaged) or 1 (carrier)", s->fidelity);
    if (s->fidelity == 1) {
        text_s(t, "'fidelity' must be 0 (averaged): the firmware simulates the averaged plate "
                  "(eq. 8) only (got fidelity=1)");
        return WE_UNSUPPORTED;
    }
    return 0;
}

/* returns 0 when the frame is handled, 1 to be called again later with it */
static int command(uint8_t type, uint16_t seq, const uint8_t *pl, size_t len)
{
    text t;
    if (type < WT_CONFIGURE || type > WT_PING) {
        text_init(&t);
        text_s(text_hex(text_s(&t, "type "), type, 2), " is not a command");
        send_error(WE_UNKNOWN_TYPE, t.buf, seq, type);
        return 0;
    }
    /* a newer minor only appends fields: its longer payloads are read up to ours */
    if (len != message_size(type) && !(dev.host_newer && len > message_size(type))) {
        text_init(&t);
        text_s(text_s(&t, message_name(type)), " has ");
        text_u(text_s(text_u(&t, len), " payload bytes, not "), message_size(type));
        send_error(WE_BAD_LENGTH, t.buf, seq, type);
        return 0;
    }
    switch (type) {
    case WT_CONFIGURE: {
        if (dev.streaming) {
            send_error(WE_BAD_STATE, "CONFIGURE during a trial", seq, type);
            return 0;
        }
        wire_configure c;
        wire_decode_configure(pl, &c);
        int code = check_configure(&c, &t);
        if (code) {
            /* an ARM sent after it must not run an older configuration */
            dev.configured = dev.have_sim = 0;
            send_error((uint16_t)code, t.buf, seq, type);
            return 0;
        }
        make_plan(&dev.cfg_plan, &c);
        dev.configured = 1;
        break;
    }
    case WT_SIM_TRIAL: {
        if (!(dev.caps & CAP_SIMULATION)) {
            send_error(WE_UNSUPPORTED, "SIM_TRIAL is for an emulator: this firmware measures a "
                                       "real finger", seq, type);
            return 0;
        }
        wire_sim_trial s;
        wire_decode_sim_trial(pl, &s);
        int code = check_sim_trial(&s, &t);
        if (code) {
            /* nor an ARM run a press the host did not send */
            dev.configured = dev.have_sim = 0;
            send_error((uint16_t)code, t.buf, seq, type);
            return 0;
        }
        dev.sim = s;
        dev.have_sim = 1;
        break;
    }
    case WT_ARM:
        if (dev.streaming || !dev.configured) {
            send_error(WE_BAD_STATE, "ARM needs a CONFIGURE and no trial streaming", seq, type);
            return 0;
        }
        send_ack(seq, type); /* the ACK means the stream starts now */
        start_trial(le_u32(pl));
        return 0;
    case WT_ABORT:
        if (dev.streaming && le_u32(pl) == isr.trial_id)
            abort_streaming();
        break;
    case WT_SETPOINT: {
        double sp[4];
        wire_decode_setpoint(pl, sp);
        text_init(&t);
        if (check_setpoints(sp, &t)) { /* changes nothing */
            send_error(WE_BAD_VALUE, t.buf, seq, type);
            return 0;
        }
        if (dev.streaming) {
            if (isr.sp_pending)
                return 1; /* the tick has not taken the last one yet */
            memcpy(dev.cfg_plan.cfg.setpoint_m_s, sp, sizeof sp);
            setpoint_rows(&isr.p.cfg, sp, isr.sp_new, isr.drive_new);
            setpoint_rows(&dev.cfg_plan.cfg, sp, dev.cfg_plan.sp_rows, dev.cfg_plan.drive_rows);
            isr.sp_seq = seq;
            RING_BARRIER();
            isr.sp_pending = 1;
            return 0; /* EVENT setpoint_applied and the ACK once the tick applied them */
        }
        setpoints_between_trials(sp);
        break;
    }
    case WT_PING:
        send_heartbeat(le_u32(pl));
        return 0;
    default:
        break;
    }
    send_ack(seq, type);
    return 0;
}

static int handle_frame(void)
{
    text t;
    if (dev.frame_kind != SLIP_FRAME) {
        text_init(&t);
        if (dev.frame_kind == SLIP_NO_END)
            text_s(&t, "no frame end within 8194 bytes");
        else
            text_s(&t, "a frame of more than 4096 bytes");
        send_error(WE_BAD_LENGTH, t.buf, 0, 0);
        abort_streaming();
        return 0;
    }
    const uint8_t *b = dev.dec.body;
    size_t len = dev.dec.len;
    if (len < WIRE_HEADER + WIRE_CRC) {
        text_init(&t);
        text_s(text_u(text_s(&t, "a frame of "), len), " byte(s) is shorter than its header and CRC");
        send_error(WE_BAD_LENGTH, t.buf, 0, 0);
        abort_streaming();
        return 0;
    }
    if (crc32(b, len - WIRE_CRC) != le_u32(b + len - WIRE_CRC)) {
        text_init(&t);
        text_s(text_u(text_s(&t, "CRC mismatch in a "), len), "-byte frame (corrupted bytes on the link)");
        send_error(WE_CRC, t.buf, 0, 0);
        /* the lost frame may have been an ABORT or a SETPOINT: the trial stops */
        abort_streaming();
        return 0;
    }
    uint8_t type = b[0];
    uint16_t seq = le_u16(b + 2);
    const uint8_t *pl = b + WIRE_HEADER;
    size_t plen = len - WIRE_HEADER - WIRE_CRC;
    if (type == WT_HELLO) {
        hello(seq, pl, plen);
        return 0;
    }
    if (!dev.in_session) {
        send_error(WE_BAD_STATE, "send HELLO first", seq, type);
        return 0;
    }
    if (seq != dev.rx_expected) {
        /* a SETPOINT held back by the tick is the same frame again: its seq was checked */
        text_init(&t);
        text_u(text_s(text_u(text_s(&t, "expected frame "), dev.rx_expected), ", got "), seq);
        send_error(WE_SEQUENCE_GAP, t.buf, seq, type);
        abort_streaming();
        dev.configured = dev.have_sim = 0; /* the host must configure again */
    }
    dev.rx_expected = (uint16_t)(seq + 1);
    if (!dev.version_ok) {
        send_error(WE_VERSION, "the device speaks protocol 1", seq, type);
        return 0;
    }
    if (command(type, seq, pl, plen)) {
        dev.rx_expected = seq; /* handled again: the same seq is expected */
        return 1;
    }
    return 0;
}

/* ------------------------------------------------------------------ the main loop */

void device_poll(void)
{
    uint32_t now = hal_millis();
    pump_stream();
    for (;;) {
        if (!dev.have_frame) {
            uint8_t byte;
            if (ring_used(&dev.rx) == 0)
                break;
            if (ring_free(&dev.tx) < REPLY_ROOM)
                break;
            while (ring_get(&dev.rx, &byte)) {
                dev.rx_last_ms = now;
                enum slip_result r = slip_feed(&dev.dec, byte);
                if (r != SLIP_MORE) {
                    dev.frame_kind = r;
                    dev.have_frame = 1;
                    break;
                }
            }
            if (!dev.have_frame)
                break;
        }
        if (ring_free(&dev.tx) < REPLY_ROOM)
            break;
        if (handle_frame())
            break; /* held back: the same frame next time */
        dev.have_frame = 0;
        pump_stream();
    }
    if (!dev.have_frame && slip_pending(&dev.dec) && ring_used(&dev.rx) == 0 &&
        now - dev.rx_last_ms > PARTIAL_FRAME_MS)
        slip_reset(&dev.dec); /* a torn frame: resynchronise on the next END */
    if (dev.in_session && !dev.streaming && (int32_t)(now - dev.next_heartbeat_ms) >= 0 &&
        tx_room(WIRE_HEADER + WIRE_HEARTBEAT_LEN + WIRE_CRC)) {
        dev.next_heartbeat_ms = now + HEARTBEAT_MS;
        send_heartbeat(0);
    }
}

void device_init(const wire_plate *plate, uint32_t capabilities)
{
    memset(&isr, 0, sizeof isr);
    memset(&dev, 0, sizeof dev);
    dev.plate = *plate;
    dev.caps = capabilities;
    ring_init(&dev.rx, rx_buf, RX_RING);
    ring_init(&dev.tx, tx_buf, TX_RING);
    slip_reset(&dev.dec);
    dev.started_ms = hal_millis();
    dev.records_limit = UINT16_MAX;
#ifdef FW_SIMULATION
    sim_init(plate);
#endif
}

void device_limit_records_per_frame(uint16_t n) { dev.records_limit = n ? n : 1; }

void device_link_reset(void)
{
    abort_streaming();
    dev.in_session = dev.version_ok = dev.configured = dev.have_sim = 0;
    dev.have_frame = 0;
    slip_reset(&dev.dec);
    dev.rx.head = dev.rx.tail = 0;
    dev.tx.head = dev.tx.tail = 0;
}

size_t device_rx_push(const uint8_t *data, size_t n)
{
    uint32_t room = ring_free(&dev.rx);
    if (n > room)
        n = room;
    ring_write(&dev.rx, data, (uint32_t)n);
    return n;
}

int device_rx_put(uint8_t byte) { return ring_put(&dev.rx, byte); }

uint32_t device_rx_free(void) { return ring_free(&dev.rx); }

const uint8_t *device_tx_peek(uint32_t *n) { return ring_peek(&dev.tx, n); }

void device_tx_consume(uint32_t n) { ring_consume(&dev.tx, n); }

int device_tx_get(uint8_t *byte) { return ring_get(&dev.tx, byte); }

uint32_t device_tx_used(void) { return ring_used(&dev.tx); }

int device_streaming(void) { return dev.streaming; }

int device_tick_ready(void)
{
    return isr.active && rec_head - rec_tail < RECORDS;
}

const device_diag *device_last_diag(void) { return &dev.diag; }
