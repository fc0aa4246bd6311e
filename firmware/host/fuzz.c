/* The frame fuzzer: random and mutated frames into the device (core/device.c with the
 * simulated plate, on the test clock of host/testlib.c), built with ASan and UBSan
 * (make -C firmware fuzz). A seeded generator, so a failure is reproduced by its seed.
 *
 *   fuzz-frames [FRAMES [SEED]]     (default 1000000 frames, seed 1)
 *
 * Every case knows what docs/wire-protocol.md says the device answers: the harness keeps a
 * model of the session (in session, version, the host's sequence number, configured,
 * streaming) and checks, for each frame, the answers in order (ACK, HELLO_INFO, HEARTBEAT,
 * SUMMARY, and each ERROR's code), ignoring the stream's SAMPLES and EVENT frames. Every
 * frame the device sends must be well formed: its CRC, its sequence number (+1 a frame,
 * 0 at HELLO_INFO), a known type, the payload size of its type, an ERROR text of printable
 * ASCII within 200 bytes. A crash, a hang (a trial that does not end), an out-of-bounds
 * access or undefined behaviour stops it (the sanitizers abort); a wrong answer is counted
 * and the first ones printed. Exit status 0 only if every answer was the documented one. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../core/crc32.h"
#include "../core/device.h"
#include "../core/slip.h"
#include "../core/wire.h"

/* testlib.c */
void fw_dev_init(unsigned capabilities);
void fw_dev_set_ms(uint32_t ms);
void fw_dev_link_reset(void);
void fw_dev_sensor_fault_at(uint32_t k);

#define CAPS (CAP_SIMULATION | CAP_LIVE_SETPOINT | CAP_OPEN_LOOP | CAP_SETPOINT_CHANNEL)

static uint64_t rng_state;

static uint64_t rnd(void)
{
    /* splitmix64 */
    uint64_t z = (rng_state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}
static uint32_t below(uint32_t n) { return (uint32_t)(rnd() % n); }
static double uniform(double a, double b) { return a + (b - a) * (double)(rnd() >> 11) * 0x1p-53; }

/* ------------------------------------------------------------------ the model */

static struct {
    int in_session, version_ok, configured, streaming;
    int newer; /* the HELLO said a newer minor: the device takes longer payloads */
    uint16_t seq; /* the host's next sequence number */
    uint32_t trial_id;
    unsigned max_samples, decimation, width;
} m;

static uint32_t now_ms;
/* what the CONFIGURE being sent holds; the model takes it once the device ACKs it */
static unsigned cfg_max_samples, cfg_decimation, cfg_width;

static void configured(void)
{
    m.configured = 1;
    m.max_samples = cfg_max_samples;
    m.decimation = cfg_decimation;
    m.width = cfg_width;
}

/* ------------------------------------------------------------------ the device's answers */

typedef struct {
    uint8_t type;
    uint16_t code; /* ERROR code, or ACK's acked type */
    uint32_t n;    /* SUMMARY n_samples */
    uint8_t end;   /* SUMMARY end reason */
} answer;

#define MAX_ANSWERS 64
static answer got[MAX_ANSWERS];
static int n_got;
static uint32_t records_seen; /* SAMPLES records of the trial streaming */
static slip_decoder out_dec;
static uint16_t dev_seq;
static int dev_seq_known;
static unsigned long frames_out, malformed;
static char first_problem[512];

static void problem(const char *what)
{
    if (!first_problem[0])
        snprintf(first_problem, sizeof first_problem, "%s", what);
}

static void take_frame(const uint8_t *b, size_t len)
{
    frames_out++;
    if (len < 8 || crc32(b, len - 4) != le_u32(b + len - 4)) {
        malformed++;
        problem("a device frame with a bad CRC or too short");
        return;
    }
    uint8_t type = b[0];
    uint16_t seq = le_u16(b + 2);
    const uint8_t *p = b + 4;
    size_t plen = len - 8;
    if (type == WT_HELLO_INFO) {
        dev_seq_known = 1;
        dev_seq = 0;
    }
    if (dev_seq_known && seq != dev_seq) {
        malformed++;
        problem("a device frame out of sequence");
    }
    dev_seq = (uint16_t)(seq + 1);
    size_t want = 0;
    switch (type) {
    case WT_HELLO_INFO: want = plen == WIRE_HELLO_INFO_LEN + WIRE_PLATE_LEN ? plen : 0; break;
    case WT_ACK: want = WIRE_ACK_LEN; break;
    case WT_EVENT: want = WIRE_EVENT_LEN; break;
    case WT_SUMMARY: want = WIRE_SUMMARY_LEN; break;
    case WT_HEARTBEAT: want = WIRE_HEARTBEAT_LEN; break;
    case WT_SAMPLES:
        if (plen >= WIRE_SAMPLES_HEADER) {
            unsigned w = wire_record_width(le_u16(p + 12));
            want = WIRE_SAMPLES_HEADER + 4u * w * le_u16(p + 8);
            records_seen += le_u16(p + 8);
        }
        break;
    case WT_ERROR:
        want = plen >= WIRE_ERROR_HEADER && plen <= WIRE_ERROR_HEADER + WIRE_ERROR_TEXT ? plen : 0;
        for (size_t i = WIRE_ERROR_HEADER; i < plen; i++)
            if (p[i] < 0x20 || p[i] > 0x7E)
                want = 0;
        break;
    default: break;
    }
    if (want == 0 || plen != want) {
        malformed++;
        problem("a device frame of an unknown type or a wrong size");
        return;
    }
    if (type == WT_SAMPLES || type == WT_EVENT)
        return; /* the stream, not an answer */
    if (n_got < MAX_ANSWERS) {
        answer *a = &got[n_got++];
        a->type = type;
        a->code = type == WT_ERROR ? le_u16(p) : type == WT_ACK ? p[2] : 0;
        a->n = type == WT_SUMMARY ? le_u32(p + 4) : 0;
        a->end = type == WT_SUMMARY ? p[21] : 0;
    }
}

static void drain(void)
{
    uint8_t buf[4096];
    for (;;) {
        uint32_t n;
        const uint8_t *p = device_tx_peek(&n);
        if (n == 0)
            return;
        if (n > sizeof buf)
            n = sizeof buf;
        memcpy(buf, p, n);
        device_tx_consume(n);
        for (uint32_t i = 0; i < n; i++) {
            enum slip_result r = slip_feed(&out_dec, buf[i]);
            if (r == SLIP_FRAME)
                take_frame(out_dec.body, out_dec.len);
            else if (r != SLIP_MORE) {
                malformed++;
                problem("the device sent an overlong frame");
            }
        }
    }
}

static void settle(void)
{
    for (int i = 0; i < 64; i++) {
        device_poll();
        drain();
    }
}

/* push bytes into the device, polling while its receive ring is full */
static void push(const uint8_t *data, size_t n)
{
    unsigned idle = 0;
    while (n) {
        size_t k = device_rx_push(data, n);
        data += k;
        n -= k;
        device_poll();
        drain();
        idle = k ? 0 : idle + 1;
        if (idle > 100000) {
            fprintf(stderr, "fuzz: the device takes no more bytes (hang)\n");
            exit(3);
        }
    }
}

static uint8_t body[2 * WIRE_MAX_FRAME + 64], wire_buf[4 * WIRE_MAX_FRAME + 256];

static void send_raw_body(size_t len)
{
    size_t n = slip_encode(wire_buf, body, len);
    push(wire_buf, n);
}

/* a frame: type, flags (random: receivers ignore them), seq, payload, CRC */
static size_t make_frame(uint8_t type, uint16_t seq, const uint8_t *payload, size_t plen)
{
    body[0] = type;
    body[1] = (uint8_t)(rnd() & 1 ? rnd() : 0);
    put_u16(body + 2, seq);
    memcpy(body + 4, payload, plen);
    put_u32(body + 4 + plen, crc32(body, 4 + plen));
    return plen + 8;
}

static void send_frame(uint8_t type, const uint8_t *payload, size_t plen)
{
    send_raw_body(make_frame(type, m.seq, payload, plen));
    m.seq = (uint16_t)(m.seq + 1);
}

/* ------------------------------------------------------------------ expectations */

static unsigned long mismatches;
static char mismatch_text[8][256];

typedef struct {
    const char *name;
    unsigned long tried, matched;
} kind_count;

enum {
    K_PING, K_CRC, K_SHORT, K_UNKNOWN, K_LENGTH, K_BAD_CONFIGURE, K_CONFIGURE, K_SIM,
    K_BAD_SIM, K_ARM, K_SEQ_GAP, K_HELLO, K_BEFORE_HELLO, K_GARBAGE, K_OVERLONG, K_SETPOINT,
    K_BAD_SETPOINT, K_ABORT, K_TIMEOUT, K_HEARTBEAT, K_STATE, K_SENSOR, K_COUNT
};
static kind_count kinds[K_COUNT] = {
    {"ping", 0, 0}, {"crc", 0, 0}, {"short frame", 0, 0}, {"unknown type", 0, 0},
    {"bad length", 0, 0}, {"bad value CONFIGURE", 0, 0}, {"CONFIGURE", 0, 0},
    {"SIM_TRIAL", 0, 0}, {"bad SIM_TRIAL", 0, 0}, {"ARM", 0, 0}, {"sequence gap", 0, 0},
    {"HELLO", 0, 0}, {"before HELLO", 0, 0}, {"random bytes", 0, 0},
    {"overlong frame", 0, 0}, {"SETPOINT", 0, 0}, {"bad SETPOINT", 0, 0}, {"ABORT", 0, 0},
    {"partial frame timeout", 0, 0}, {"heartbeat", 0, 0}, {"bad state", 0, 0},
    {"sensor fault", 0, 0},
};
static unsigned long frames_in;

/* expected answers: "A<type>" ACK of type, "E<code>", "I" HELLO_INFO, "H" HEARTBEAT,
 * "S" SUMMARY (aborted), "s" SUMMARY (any end); written as a small array */
typedef struct {
    char what;
    uint16_t v;
} want_t;

static void check(int kind, const want_t *want, int n_want)
{
    kinds[kind].tried++;
    int ok = n_got == n_want;
    for (int i = 0; ok && i < n_want; i++) {
        const answer *a = &got[i];
        switch (want[i].what) {
        case 'A': ok = a->type == WT_ACK && a->code == want[i].v; break;
        case 'E': ok = a->type == WT_ERROR && a->code == want[i].v; break;
        case 'I': ok = a->type == WT_HELLO_INFO; break;
        case 'H': ok = a->type == WT_HEARTBEAT; break;
        case 'S': ok = a->type == WT_SUMMARY && a->end == END_ABORTED; break;
        case 's': ok = a->type == WT_SUMMARY; break;
        default: ok = 0;
        }
    }
    if (ok) {
        kinds[kind].matched++;
    } else {
        if (mismatches < 8) {
            char *t = mismatch_text[mismatches];
            int k = snprintf(t, 256, "%s: expected", kinds[kind].name);
            for (int i = 0; i < n_want && k < 200; i++)
                k += snprintf(t + k, (size_t)(256 - k), " %c%u", want[i].what, want[i].v);
            k += snprintf(t + k, (size_t)(256 - k), ", got");
            for (int i = 0; i < n_got && k < 240; i++)
                k += snprintf(t + k, (size_t)(256 - k), " %02x/%u", got[i].type, got[i].code);
        }
        mismatches++;
    }
    n_got = 0;
}

/* the answers every case expects when the session is not ready for commands */
static int not_ready(want_t *w)
{
    if (!m.in_session) {
        w[0] = (want_t){'E', WE_BAD_STATE};
        return 1;
    }
    if (!m.version_ok) {
        w[0] = (want_t){'E', WE_VERSION};
        return 1;
    }
    return 0;
}

/* a link fault (CRC, a short or overlong frame) or a HELLO ends a streaming trial */
static int abort_summary(want_t *w)
{
    if (!m.streaming)
        return 0;
    m.streaming = 0;
    *w = (want_t){'S', 0};
    return 1;
}

/* ------------------------------------------------------------------ messages */

static void valid_configure(uint8_t *p)
{
    memset(p, 0, WIRE_CONFIGURE_LEN);
    double f1 = uniform(0.05, 5.0), f2 = f1 + uniform(0.01, 3.0), rel = uniform(0.0, f1 * 0.99);
    put_f64(p, f1);
    put_f64(p + 8, f2);
    put_f64(p + 16, rel);
    for (int i = 0; i < 4; i++)
        put_f64(p + 24 + 8 * i, uniform(-1.0, 1.0));
    put_f64(p + 56, uniform(34100.0, 34300.0));
    put_f64(p + 64, uniform(2e-4, 0.02));
    put_f64(p + 72, uniform(1.0, 300.0));
    put_f64(p + 80, uniform(0, 10));
    put_f64(p + 88, uniform(0, 10));
    put_f64(p + 96, rnd() & 1 ? 0.5 : uniform(0.1, 2.0));
    put_u32(p + 104, below(100));
    put_u32(p + 108, rnd() & 1 ? WIRE_NO_LIMIT : below(200));
    cfg_max_samples = 1 + below(250);
    put_u32(p + 112, cfg_max_samples);
    uint8_t b_on = (uint8_t)below(3);
    p[116] = b_on;
    p[117] = (uint8_t)below(3);
    p[118] = b_on == AT_NEVER ? AT_NEVER : (uint8_t)(b_on + 1 + below((unsigned)(2 - b_on)));
    p[119] = (uint8_t)(1 + below(5));
    p[120] = (uint8_t)below(32);
    uint16_t ch = (uint16_t)(CH_FORCE | (below(16) << 1));
    put_u16(p + 122, ch);
    cfg_decimation = 1 + below(7);
    put_u16(p + 124, (uint16_t)cfg_decimation);
    put_u16(p + 126, (uint16_t)(1 + below(120)));
    cfg_width = wire_record_width(ch);
}

/* one field of a valid CONFIGURE out of its range */
static void bad_configure(uint8_t *p)
{
    valid_configure(p);
    static const double bad[] = {(double)NAN, (double)INFINITY, -(double)(double)INFINITY, -1.0, 0.0, 1e300, -1e-300};
    double x = bad[below(7)];
    switch (below(16)) {
    case 0: put_f64(p, rnd() & 1 ? 100.5 : x > 0 && x < 100 ? -1 : x); break;      /* f1 */
    case 1: put_f64(p + 8, le_f64(p) - uniform(0, 1)); break;                         /* f2 <= f1 */
    case 2: put_f64(p + 16, le_f64(p) + uniform(0, 1)); break;                        /* release >= f1 */
    case 3: put_f64(p + 24 + 8 * below(4), rnd() & 1 ? (double)NAN : uniform(10.01, 1e9) * (rnd() & 1 ? 1 : -1)); break;
    case 4: put_f64(p + 56, rnd() & 1 ? (double)NAN : uniform(0, 33000)); break;              /* drive */
    case 5: put_f64(p + 64, rnd() & 1 ? uniform(0, 1.9e-4) : uniform(1.01, 10)); break;
    case 6: put_f64(p + 72, rnd() & 1 ? -uniform(0, 5) : uniform(1000.1, 1e6)); break;
    case 7: put_f64(p + 80 + 8 * below(2), rnd() & 1 ? (double)NAN : -uniform(0.001, 5)); break;
    case 8: put_f64(p + 96, rnd() & 1 ? 0.0 : uniform(2.001, 10)); break;
    case 9: put_u32(p + 104, 100001u + below(1000000)); break;
    case 10: put_u32(p + 112, rnd() & 1 ? 0u : 600001u + below(1000000)); break;
    case 11: p[116 + below(3)] = (uint8_t)(3 + below(253)); break;
    case 12: { /* the inversion not after the bending mode's switch-on */
        uint8_t b = (uint8_t)below(2);
        p[116] = b;
        p[118] = (uint8_t)below(b + 1u);
        break;
    }
    case 13: if (rnd() & 1) p[119] = 0; else put_u32(p + 108, 600001u + below(4000000000u)); break;
    case 14: p[120] = (uint8_t)(0x20 | below(224)); break;
    default: {
        unsigned which = below(3);
        if (which == 0)
            put_u16(p + 122, (uint16_t)(le_u16(p + 122) & ~CH_FORCE));
        else if (which == 1)
            put_u16(p + 122, (uint16_t)(le_u16(p + 122) | (0x20 << below(11))));
        else
            put_u16(p + 124, rnd() & 1 ? 0 : (uint16_t)(1001 + below(60000)));
        break;
    }
    }
}

static void ping(int kind)
{
    uint8_t p[16] = {0};
    put_u32(p, (uint32_t)rnd());
    /* a newer minor's PING may be longer: the device reads its token */
    send_frame(WT_PING, p, m.newer && (rnd() & 1) ? 4 + below(12) : 4);
    frames_in++;
    settle();
    want_t w[2];
    int n = not_ready(w);
    if (!n)
        w[n++] = (want_t){'H', 0};
    check(kind, w, n);
}

static void hello(void)
{
    uint8_t p[16];
    size_t len = below(5) ? 4 : below(11);
    for (size_t i = 0; i < len; i++)
        p[i] = (uint8_t)rnd();
    int major_ok = below(8) != 0;
    if (len >= 1)
        p[0] = major_ok ? WIRE_MAJOR : (uint8_t)(2 + below(250));
    uint16_t seq = below(3) ? 0 : (uint16_t)rnd();
    send_raw_body(make_frame(WT_HELLO, seq, p, len));
    frames_in++;
    settle();
    want_t w[3];
    int n = 0;
    if (len < 2 || (major_ok && len < 4)) {
        /* too short to read: answered, nothing changes */
        w[n++] = (want_t){'E', WE_BAD_LENGTH};
        check(K_HELLO, w, n);
        return;
    }
    n = abort_summary(w);
    w[n++] = (want_t){'I', 0};
    m.in_session = 1;
    m.version_ok = major_ok;
    m.configured = 0;
    m.seq = 1; /* the HELLO is frame 0, whatever its seq */
    m.newer = p[1] > WIRE_MINOR;
    if (!m.version_ok)
        w[n++] = (want_t){'E', WE_VERSION};
    check(K_HELLO, w, n);
}

/* run the armed trial to its end (it must end by max_samples) */
static void run_trial(void)
{
    for (unsigned k = 0; k < 100000 && m.streaming; k++) {
        if (device_tick_ready())
            device_tick();
        device_poll();
        drain();
        for (int i = 0; i < n_got; i++)
            if (got[i].type == WT_SUMMARY) {
                m.streaming = 0;
                unsigned want_records = (got[i].n + m.decimation - 1) / m.decimation;
                if (got[i].end != END_ABORTED && records_seen != want_records) {
                    mismatches++;
                    problem("a trial's records and its SUMMARY disagree");
                }
            }
        if (!device_streaming() && m.streaming) {
            mismatches++;
            problem("the device stopped streaming without a SUMMARY");
            m.streaming = 0;
        }
    }
    if (m.streaming) {
        fprintf(stderr, "fuzz: a trial did not end (hang)\n");
        exit(3);
    }
    n_got = 0;
}

/* ------------------------------------------------------------------ the cases */

static void one_case(void)
{
    want_t w[8];
    int n = 0;
    uint8_t p[WIRE_MAX_FRAME + 16];
    memset(p, 0, sizeof p);
    unsigned pick = below(1000);
    if (pick < 60) { /* valid PING */
        ping(K_PING);
    } else if (pick < 160) { /* one flipped bit: CRC error, the frame is lost */
        valid_configure(p);
        size_t len = make_frame((uint8_t)(1 + below(7)), m.seq, p, below(140));
        size_t bit = below((uint32_t)(8 * len));
        body[bit / 8] ^= (uint8_t)(1u << (bit % 8));
        send_raw_body(len);
        frames_in++;
        settle();
        w[n++] = (want_t){'E', WE_CRC};
        n += abort_summary(w + n);
        check(K_CRC, w, n);
    } else if (pick < 200) { /* shorter than its header and CRC */
        size_t len = 1 + below(7);
        for (size_t i = 0; i < len; i++)
            body[i] = (uint8_t)rnd();
        send_raw_body(len);
        frames_in++;
        settle();
        w[n++] = (want_t){'E', WE_BAD_LENGTH};
        n += abort_summary(w + n);
        check(K_SHORT, w, n);
    } else if (pick < 260) { /* an unknown or a device -> host type */
        uint8_t type;
        do
            type = (uint8_t)rnd();
        while (type >= WT_HELLO && type <= WT_PING);
        send_frame(type, p, below(64));
        frames_in++;
        settle();
        if (!(n = not_ready(w)))
            w[n++] = (want_t){'E', WE_UNKNOWN_TYPE};
        check(K_UNKNOWN, w, n);
    } else if (pick < 330) { /* a command of the wrong size */
        static const uint8_t types[6] = {WT_CONFIGURE, WT_SIM_TRIAL, WT_ARM, WT_ABORT, WT_SETPOINT, WT_PING};
        static const size_t sizes[6] = {128, 44, 4, 4, 32, 4};
        unsigned t = below(6);
        size_t len;
        do /* longer payloads are a newer minor's, read up to ours: only shorter ones then */
            len = m.newer ? below((uint32_t)sizes[t]) : below(200);
        while (len == sizes[t]);
        for (size_t i = 0; i < len; i++)
            p[i] = (uint8_t)rnd();
        send_frame(types[t], p, len);
        frames_in++;
        settle();
        if (!(n = not_ready(w)))
            w[n++] = (want_t){'E', WE_BAD_LENGTH};
        check(K_LENGTH, w, n);
    } else if (pick < 420) { /* CONFIGURE with a value out of range */
        bad_configure(p);
        send_frame(WT_CONFIGURE, p, WIRE_CONFIGURE_LEN);
        frames_in++;
        settle();
        if (!(n = not_ready(w))) {
            w[n++] = (want_t){'E', m.streaming ? WE_BAD_STATE : WE_BAD_VALUE};
            if (!m.streaming)
                m.configured = 0; /* a refused CONFIGURE unconfigures the device */
        }
        check(K_BAD_CONFIGURE, w, n);
    } else if (pick < 500) { /* a valid CONFIGURE */
        valid_configure(p);
        send_frame(WT_CONFIGURE, p, WIRE_CONFIGURE_LEN);
        frames_in++;
        settle();
        if (!(n = not_ready(w))) {
            if (m.streaming) {
                w[n++] = (want_t){'E', WE_BAD_STATE};
            } else {
                w[n++] = (want_t){'A', WT_CONFIGURE};
                configured();
            }
        }
        check(K_CONFIGURE, w, n);
    } else if (pick < 540) { /* SIM_TRIAL, valid or not */
        memset(p, 0, WIRE_SIM_TRIAL_LEN);
        put_u32(p, (uint32_t)rnd());
        put_u32(p + 4, (uint32_t)rnd());
        double v[4] = {uniform(0.1, 3), uniform(1, 50), uniform(0, 0.3), uniform(1, 50)};
        int bad = below(2), code = 0;
        unsigned fidelity = 0;
        if (bad) {
            unsigned what = below(6);
            if (what < 4) {
                static const double too_big[4] = {500.0, 1e6, 3600.0, 1e6};
                static const double too_small[4] = {0.0, 1e-3, 0.0, 1e-3};
                switch (below(4)) {
                case 0: v[what] = too_big[what] * (1 + uniform(1e-12, 10)); break;
                case 1: v[what] = what == 0 ? -uniform(0, 1) : too_small[what] - uniform(1e-9, 1e-3); break;
                case 2: v[what] = (double)NAN; break;
                default: v[what] = below(2) ? (double)INFINITY : -(double)INFINITY; break;
                }
                if (what == 0 && below(4) == 0)
                    v[0] = 0.0;
                code = WE_BAD_VALUE;
            } else if (what == 4) {
                fidelity = 1;
                code = WE_UNSUPPORTED;
            } else {
                fidelity = 2 + below(250);
                code = WE_BAD_VALUE;
            }
        }
        for (int i = 0; i < 4; i++)
            put_f64(p + 8 + 8 * i, v[i]);
        p[40] = (uint8_t)fidelity;
        send_frame(WT_SIM_TRIAL, p, WIRE_SIM_TRIAL_LEN);
        frames_in++;
        settle();
        if (!(n = not_ready(w))) {
            w[n++] = code ? (want_t){'E', (uint16_t)code} : (want_t){'A', WT_SIM_TRIAL};
            if (code)
                m.configured = 0; /* a refused SIM_TRIAL unconfigures the device */
        }
        check(bad ? K_BAD_SIM : K_SIM, w, n);
    } else if (pick < 560) { /* ARM, then the trial: sometimes interrupted */
        uint32_t id = m.trial_id + 1 + below(3);
        put_u32(p, id);
        send_frame(WT_ARM, p, 4);
        frames_in++;
        device_poll();
        drain();
        if ((n = not_ready(w))) {
            settle();
            check(K_ARM, w, n);
            return;
        }
        if (m.streaming || !m.configured) {
            settle();
            w[n++] = (want_t){'E', WE_BAD_STATE};
            check(K_ARM, w, n);
            return;
        }
        w[n++] = (want_t){'A', WT_ARM};
        check(K_ARM, w, n);
        m.streaming = 1;
        m.trial_id = id; /* the trial the device runs now */
        records_seen = 0;
        if (below(3) == 0) {
            /* run a few periods, then let another case strike mid-trial */
            for (unsigned k = 0, stop = below(m.max_samples); k < stop && device_tick_ready(); k++) {
                device_tick();
                device_poll();
                drain();
            }
            for (int i = 0; i < n_got; i++)
                if (got[i].type == WT_SUMMARY)
                    m.streaming = 0;
            n_got = 0;
            return;
        }
        run_trial();
    } else if (pick < 600) { /* a sequence gap: the device reports it and forgets its configuration */
        uint16_t gap = (uint16_t)(1 + below(65535));
        m.seq = (uint16_t)(m.seq + gap);
        uint8_t q[4] = {0};
        send_frame(WT_PING, q, 4);
        frames_in++;
        settle();
        if (!m.in_session) {
            w[n++] = (want_t){'E', WE_BAD_STATE};
        } else {
            w[n++] = (want_t){'E', WE_SEQUENCE_GAP};
            n += abort_summary(w + n);
            m.configured = 0;
            w[n++] = m.version_ok ? (want_t){'H', 0} : (want_t){'E', WE_VERSION};
        }
        check(K_SEQ_GAP, w, n);
    } else if (pick < 640) {
        hello();
    } else if (pick < 650) { /* the link drops (a new TCP connection): before HELLO again */
        fw_dev_link_reset();
        drain();
        m.in_session = 0;
        m.streaming = 0;
        m.configured = 0;
        n_got = 0;
        slip_reset(&out_dec);
        dev_seq_known = 0;
        uint8_t q[4] = {0};
        send_frame((uint8_t)(2 + below(6)), q, 4);
        frames_in++;
        settle();
        w[n++] = (want_t){'E', WE_BAD_STATE};
        check(K_BEFORE_HELLO, w, n);
    } else if (pick < 760) { /* random bytes, then a resynchronising HELLO */
        size_t len = 1 + below(600);
        for (size_t i = 0; i < len; i++)
            wire_buf[i] = below(4) ? (uint8_t)rnd() : (uint8_t)(0xC0 + below(32));
        push(wire_buf, len);
        frames_in++;
        settle();
        kinds[K_GARBAGE].tried++;
        kinds[K_GARBAGE].matched++; /* any answer, as long as it is well formed */
        uint8_t end = SLIP_END;
        push(&end, 1); /* whatever frame the bytes left open ends here */
        settle();
        for (int i = 0; i < n_got; i++)
            if (got[i].type == WT_SUMMARY)
                m.streaming = 0;
        n_got = 0;
        hello();
    } else if (pick < 780) { /* an overlong frame: ended (> 4096 bytes), or never ended */
        int ended = below(2);
        size_t len = ended ? WIRE_MAX_FRAME + 1 + below(4000) : WIRE_MAX_ENCODED + 1;
        for (size_t i = 0; i < len; i++)
            wire_buf[i] = (uint8_t)(1 + below(0xBF));
        push(wire_buf, len);
        if (ended) {
            uint8_t end = SLIP_END;
            push(&end, 1);
        }
        frames_in++;
        settle();
        w[n++] = (want_t){'E', WE_BAD_LENGTH};
        n += abort_summary(w + n);
        check(K_OVERLONG, w, n);
    } else if (pick < 840) { /* SETPOINT, valid or not */
        int bad = below(3) == 0;
        for (int i = 0; i < 4; i++)
            put_f64(p + 8 * i, uniform(-2, 2));
        if (bad)
            put_f64(p + 8 * below(4), below(2) ? (double)NAN : uniform(10.001, 1e12) * (below(2) ? 1 : -1));
        send_frame(WT_SETPOINT, p, WIRE_SETPOINT_LEN);
        frames_in++;
        settle();
        if (m.streaming && !bad) {
            /* applied at the next period: EVENT, then ACK; or the trial ended first */
            if (device_tick_ready())
                device_tick();
            settle();
        }
        if (!(n = not_ready(w))) {
            if (bad) {
                w[n++] = (want_t){'E', WE_BAD_VALUE};
            } else {
                w[n++] = (want_t){'A', WT_SETPOINT};
                /* the period that applied them may have been the trial's last */
                for (int i = 0; m.streaming && i < n_got; i++)
                    if (got[i].type == WT_SUMMARY) {
                        m.streaming = 0;
                        n = 0;
                        if (i == 0)
                            w[n++] = (want_t){'s', 0};
                        w[n++] = (want_t){'A', WT_SETPOINT};
                        if (i > 0)
                            w[n++] = (want_t){'s', 0};
                    }
            }
        }
        check(bad ? K_BAD_SETPOINT : K_SETPOINT, w, n);
    } else if (pick < 870) { /* ABORT: the trial's SUMMARY, then the ACK */
        put_u32(p, below(4) ? m.trial_id : (uint32_t)rnd());
        int match = le_u32(p) == m.trial_id;
        send_frame(WT_ABORT, p, 4);
        frames_in++;
        settle();
        if (!(n = not_ready(w))) {
            if (m.streaming && match) {
                w[n++] = (want_t){'S', 0};
                m.streaming = 0;
            }
            w[n++] = (want_t){'A', WT_ABORT};
        }
        check(K_ABORT, w, n);
    } else if (pick < 890) { /* a torn frame, discarded 100 ms after its last byte */
        uint8_t q[4] = {0};
        size_t len = make_frame(WT_PING, m.seq, q, 4);
        size_t enc = slip_encode(wire_buf, body, len);
        push(wire_buf, 1 + below((uint32_t)enc - 2)); /* never its END */
        settle();
        now_ms += 101 + below(1000);
        fw_dev_set_ms(now_ms);
        settle();
        n_got = 0; /* heartbeats may have come */
        frames_in++;
        ping(K_TIMEOUT); /* answered: the torn bytes are gone */
    } else if (pick < 900) { /* unsolicited heartbeats, every 250 ms in a session */
        if (m.streaming)
            run_trial();
        n_got = 0;
        now_ms += 250;
        fw_dev_set_ms(now_ms);
        settle();
        if (m.in_session)
            w[n++] = (want_t){'H', 0};
        check(K_HEARTBEAT, w, n);
    } else if (pick < 930) { /* commands in the wrong state */
        uint8_t q[4] = {0};
        if (m.streaming) {
            valid_configure(p);
            send_frame(WT_CONFIGURE, p, WIRE_CONFIGURE_LEN);
        } else {
            send_frame(WT_ARM, q, 4);
        }
        frames_in++;
        settle();
        if (!(n = not_ready(w))) {
            if (m.streaming || !m.configured)
                w[n++] = (want_t){'E', WE_BAD_STATE};
            else {
                /* configured and idle: the ARM starts a trial */
                w[n++] = (want_t){'A', WT_ARM};
                m.streaming = 1;
                m.trial_id = 0;
                records_seen = 0;
            }
        }
        check(K_STATE, w, n);
        if (m.streaming)
            run_trial();
    } else if (pick < 935) { /* the force sensor fails mid-trial: ERROR sensor, SUMMARY */
        if (m.streaming)
            run_trial();
        n_got = 0;
        if (!m.in_session || !m.version_ok || !m.configured)
            return;
        fw_dev_sensor_fault_at(below(m.max_samples));
        put_u32(p, ++m.trial_id);
        send_frame(WT_ARM, p, 4);
        frames_in++;
        m.streaming = 1;
        records_seen = 0;
        for (unsigned k = 0; k < 100000 && device_streaming(); k++) {
            if (device_tick_ready())
                device_tick();
            device_poll();
            drain();
        }
        m.streaming = 0;
        fw_dev_sensor_fault_at(UINT32_MAX);
        /* the fault comes before max_samples unless the trial ended at its release */
        w[n++] = (want_t){'A', WT_ARM};
        w[n++] = (want_t){'E', WE_SENSOR};
        w[n++] = (want_t){'S', 0};
        check(K_SENSOR, w, n);
    } else { /* a valid PING under a random flags byte, or nothing: the common case */
        ping(K_PING);
    }
}

int main(int argc, char **argv)
{
    unsigned long frames = argc > 1 ? strtoul(argv[1], NULL, 10) : 1000000ul;
    rng_state = argc > 2 ? strtoull(argv[2], NULL, 10) : 1;
    fw_dev_init(CAPS);
    slip_reset(&out_dec);
    hello();
    while (frames_in < frames)
        one_case();
    if (m.streaming)
        run_trial();
    unsigned long tried = 0, matched = 0;
    printf("fuzz-frames: %lu frames in, %lu frames out\n", frames_in, frames_out);
    for (int k = 0; k < K_COUNT; k++) {
        printf("fuzz-frames: %-22s %9lu tried %9lu documented answer\n", kinds[k].name,
               kinds[k].tried, kinds[k].matched);
        tried += kinds[k].tried;
        matched += kinds[k].matched;
    }
    printf("fuzz-frames: total %lu cases, %lu with the documented answer, %lu wrong, "
           "%lu malformed device frames\n", tried, matched, mismatches, malformed);
    for (unsigned long i = 0; i < mismatches && i < 8; i++)
        printf("fuzz-frames: wrong answer: %s\n", mismatch_text[i]);
    if (first_problem[0])
        printf("fuzz-frames: first problem: %s\n", first_problem);
    return mismatches || malformed ? 1 : 0;
}
