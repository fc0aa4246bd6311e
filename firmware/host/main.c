/* The host build: the firmware as a POSIX process, its byte link a TCP socket or a
 * pseudo-terminal, its 10 kHz tick paced by a monotonic clock (--speed realtime) or run as
 * fast as the host reads (--speed max), the plate simulated behind the HAL (sim/).
 *
 *   psychoclick-fw --tcp 127.0.0.1:PORT | --pty [--speed realtime|max] [--plate F,B,G,M,F,B,G,M]
 *
 * The first stdout line is the address it listens on, as psychoclick emulate prints it. One
 * connection at a time; a new connection is a new port (the state before HELLO). */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <arpa/inet.h>
#include <poll.h>
#include <sched.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "../core/device.h"
#include "../hal/hal.h"

#define PERIOD_NS 100000ull

static int realtime = 1;
static uint64_t t0_ns;
static uint64_t tick_due_ns; /* the scheduled start of the period being run */
static char firmware_id[33];

static uint64_t mono_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000000ull + (uint64_t)ts.tv_nsec;
}

/* ---- the platform half of the HAL ---- */

uint32_t hal_millis(void) { return (uint32_t)((mono_ns() - t0_ns) / 1000000ull); }
uint32_t hal_cycles(void) { return (uint32_t)mono_ns(); }
uint32_t hal_cycles_per_us(void) { return 1000; }
uint32_t hal_tick_stamp(void) { return (uint32_t)tick_due_ns; }
void hal_link_kick(void) {}
void hal_tick_lock(void) {}
void hal_tick_unlock(void) {}
const char *hal_firmware_id(void) { return firmware_id; }

/* ---- the link ---- */

static int link_fd = -1;

static void usage(const char *msg)
{
    if (msg)
        fprintf(stderr, "psychoclick-fw: error: %s\n", msg);
    fprintf(stderr, "usage: psychoclick-fw --tcp HOST:PORT | --pty [--speed realtime|max] "
                    "[--plate F0,BW,G,M,F0,BW,G,M]\n");
    exit(2);
}

static int parse_plate(const char *s, wire_plate *p)
{
    double v[8];
    char *end;
    for (int i = 0; i < 8; i++) {
        v[i] = strtod(s, &end);
        if (end == s || !(v[i] > 0) || v[i] > 1e12)
            return 0;
        s = end;
        if (i < 7) {
            if (*s != ',')
                return 0;
            s++;
        }
    }
    if (*s)
        return 0;
    for (int m = 0; m < 2; m++) {
        p->mode[m].resonance_hz = v[4 * m];
        p->mode[m].bandwidth_rad_s = v[4 * m + 1];
        p->mode[m].gain_m_s_per_v = v[4 * m + 2];
        p->mode[m].modal_mass_kg = v[4 * m + 3];
    }
    return 1;
}

static int listen_tcp(const char *spec, char *url, size_t url_len)
{
    char host[256];
    const char *colon = strrchr(spec, ':');
    if (!colon || (size_t)(colon - spec) >= sizeof host)
        usage("--tcp needs HOST:PORT");
    memcpy(host, spec, (size_t)(colon - spec));
    host[colon - spec] = 0;
    if (!host[0])
        strcpy(host, "127.0.0.1");
    char *end;
    long port = strtol(colon + 1, &end, 10);
    if (*end || end == colon + 1 || port < 0 || port > 65535)
        usage("--tcp PORT must be in [0, 65535]");
    struct sockaddr_in a;
    memset(&a, 0, sizeof a);
    a.sin_family = AF_INET;
    a.sin_port = htons((uint16_t)port);
    if (inet_pton(AF_INET, host, &a.sin_addr) != 1)
        usage("--tcp HOST must be an IPv4 address");
    int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    int one = 1;
    setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    if (fd < 0 || bind(fd, (struct sockaddr *)&a, sizeof a) < 0 || listen(fd, 1) < 0) {
        fprintf(stderr, "psychoclick-fw: error: cannot listen on %s:%ld (%s)\n", host, port,
                strerror(errno));
        exit(1);
    }
    socklen_t len = sizeof a;
    getsockname(fd, (struct sockaddr *)&a, &len);
    snprintf(url, url_len, "socket://%s:%u", host, (unsigned)ntohs(a.sin_port));
    if (strcmp(host, "127.0.0.1") != 0)
        fprintf(stderr, "psychoclick-fw: listening on %s exposes the device to that network\n",
                host);
    return fd;
}

static int open_pty(char *url, size_t url_len)
{
    int master = posix_openpt(O_RDWR | O_NOCTTY | O_CLOEXEC);
    if (master < 0 || grantpt(master) < 0 || unlockpt(master) < 0) {
        fprintf(stderr, "psychoclick-fw: error: no pseudo-terminal (%s)\n", strerror(errno));
        exit(1);
    }
    const char *name = ptsname(master);
    /* the slave stays open here, in raw mode: a host may close and reopen the port */
    int slave = open(name, O_RDWR | O_NOCTTY | O_CLOEXEC);
    struct termios tio;
    if (slave < 0 || tcgetattr(slave, &tio) < 0) {
        fprintf(stderr, "psychoclick-fw: error: cannot open %s (%s)\n", name, strerror(errno));
        exit(1);
    }
    cfmakeraw(&tio);
    tcsetattr(slave, TCSANOW, &tio);
    snprintf(url, url_len, "serial://%s", name);
    fcntl(master, F_SETFL, fcntl(master, F_GETFL) | O_NONBLOCK);
    return master;
}

/* write what the core queued; 0 if the link is gone */
static int flush_tx(void)
{
    for (;;) {
        uint32_t n;
        const uint8_t *p = device_tx_peek(&n);
        if (n == 0)
            return 1;
        ssize_t w = write(link_fd, p, n);
        if (w > 0) {
            device_tx_consume((uint32_t)w);
            continue;
        }
        if (w < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR))
            return 1;
        if (w < 0 && errno == EIO)
            return 1; /* a pty nobody has open: the bytes wait */
        return 0;
    }
}

/* read what the host sent, as much as the device's receive ring takes; 0 if the link is gone */
static int read_rx(void)
{
    static uint8_t buf[4096];
    for (;;) {
        uint32_t room = device_rx_free();
        if (room == 0)
            return 1; /* the rest waits in the socket until the device drains its ring */
        ssize_t r = read(link_fd, buf, room < sizeof buf ? room : sizeof buf);
        if (r > 0) {
            device_rx_push(buf, (size_t)r);
            continue;
        }
        if (r == 0)
            return 0;
        if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR || errno == EIO)
            return 1;
        return 0;
    }
}

/* Serve one connection (or the pty) until it closes. */
static void serve(int is_pty)
{
    uint64_t next_tick = 0; /* realtime: the next period's scheduled start (0: no trial) */
    for (;;) {
        uint64_t now = mono_ns();
        if (realtime) {
            if (device_tick_ready() || (next_tick && device_streaming())) {
                if (!next_tick)
                    next_tick = now; /* the ARM: sample 0 starts now */
                int ran = 0;
                while (now >= next_tick && ran < 1000) {
                    tick_due_ns = next_tick;
                    device_tick();
                    if (mono_ns() > next_tick + PERIOD_NS)
                        device_tick_overrun(); /* the period's work ended after its deadline */
                    next_tick += PERIOD_NS;
                    ran++;
                    device_poll();
                    if (!flush_tx())
                        return;
                    now = mono_ns();
                }
            }
            if (!device_streaming())
                next_tick = 0;
        } else {
            for (int i = 0; i < 256 && device_tick_ready(); i++) {
                tick_due_ns = mono_ns();
                device_tick();
            }
        }
        device_poll();
        if (!flush_tx())
            return;
        uint32_t pending;
        device_tx_peek(&pending);
        struct pollfd pfd = {link_fd, device_rx_free() ? POLLIN : 0, 0};
        if (pending)
            pfd.events |= POLLOUT;
        struct timespec wait = {0, 10000000}; /* idle: heartbeats are 250 ms apart */
        if (realtime && next_tick) {
            uint64_t t = mono_ns();
            uint64_t d = next_tick > t ? next_tick - t : 0;
            wait.tv_sec = 0;
            wait.tv_nsec = (long)d;
        } else if (!realtime && device_tick_ready()) {
            wait.tv_nsec = 0;
        }
        int r = ppoll(&pfd, 1, &wait, NULL);
        if (r < 0 && errno != EINTR)
            return;
        if (r > 0 && (pfd.revents & POLLIN) && !read_rx())
            return;
        if (r > 0 && (pfd.revents & (POLLHUP | POLLERR)) && !(pfd.revents & POLLIN)) {
            if (is_pty) {
                /* nobody has the port open: wait for the host to open it again */
                struct timespec nap = {0, 20000000};
                nanosleep(&nap, NULL);
                continue;
            }
            return;
        }
    }
}

int main(int argc, char **argv)
{
    const char *tcp = NULL;
    int pty = 0;
    wire_plate plate = {{{34100.0, 440.0, 2 * 1.4 / 60, 0.007}, {34250.0, 377.0, 2 * 1.2 / 60, 0.007}}};
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--tcp") && i + 1 < argc)
            tcp = argv[++i];
        else if (!strcmp(argv[i], "--pty"))
            pty = 1;
        else if (!strcmp(argv[i], "--speed") && i + 1 < argc) {
            const char *s = argv[++i];
            if (!strcmp(s, "realtime"))
                realtime = 1;
            else if (!strcmp(s, "max"))
                realtime = 0;
            else
                usage("--speed must be realtime or max");
        } else if (!strcmp(argv[i], "--plate") && i + 1 < argc) {
            if (!parse_plate(argv[++i], &plate))
                usage("--plate needs 8 positive numbers: resonance_hz, bandwidth_rad_s, "
                      "gain_m_s_per_v, modal_mass_kg of the bending then the longitudinal mode");
        } else if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) {
            usage(NULL);
        } else {
            usage("unknown argument");
        }
    }
    if (!!tcp == pty)
        usage("one of --tcp HOST:PORT or --pty is required");
    signal(SIGPIPE, SIG_IGN);
    prctl(PR_SET_TIMERSLACK, 1UL, 0, 0, 0); /* ppoll wakes within microseconds, not 50 us */
    if (realtime) {
        /* a real-time priority keeps the other processes of a busy machine from delaying
         * the tick (the process sleeps between periods: it takes ~1 % of a core) */
        struct sched_param sp = {.sched_priority = 10};
        if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0)
            fprintf(stderr, "psychoclick-fw: no real-time priority (%s): the tick may run "
                            "late on a busy machine (the SUMMARY counts it)\n", strerror(errno));
    }
    t0_ns = mono_ns();
    snprintf(firmware_id, sizeof firmware_id, "psychoclick-fw/host (%s)",
             realtime ? "realtime" : "max");
    device_init(&plate, CAP_SIMULATION | CAP_LIVE_SETPOINT | CAP_OPEN_LOOP | CAP_SETPOINT_CHANNEL);
    char url[300];
    if (pty) {
        link_fd = open_pty(url, sizeof url);
        printf("listening on %s\n", url);
        fflush(stdout);
        for (;;)
            serve(1);
    }
    int server = listen_tcp(tcp, url, sizeof url);
    printf("listening on %s\n", url);
    fflush(stdout);
    for (;;) {
        int fd = accept4(server, NULL, NULL, SOCK_CLOEXEC);
        if (fd < 0) {
            if (errno == EINTR)
                continue;
            return 1;
        }
        int one = 1;
        setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
        fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK);
        link_fd = fd;
        device_link_reset();
        serve(0);
        close(fd);
        link_fd = -1;
        device_link_reset();
    }
}
