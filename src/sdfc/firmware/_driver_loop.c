/* DriverLoop: a driver node's 1 kHz tick loop over the wiring harness, compiled, without the GIL.
 *
 * Why: with one driver node per joint (seven processes) on two cores, the Python tick loop of
 * driver_node._shm_loop cost ~110 us of CPU per tick per process and had to take the GIL from the
 * node's executor thread on every tick (a SCHED_FIFO thread waiting for a lock a SCHED_OTHER
 * thread holds: priority inversion). Here the whole hot path runs in C in the calling thread with
 * the GIL released: wait for the sim's wake-up (sem_timedwait), or in real time with frames published
 * ahead sleep to the tick's start on this driver's own clock (clock_nanosleep to the header's
 * release_ns, then straight to the next tick's), read the frame under the seqlock,
 * sample the trajectory plan, take M_k/G_k, run each joint's compiled firmware (_firmware.c),
 * write the duties under the seqlock, post ``done`` (lock-step), and append one output row per
 * tick to a ring that another thread drains (driver state, telemetry, lateness, faults).
 *
 * What it mirrors, operation for operation (the Python code is the reference and stays the
 * ``tick_loop: python`` path): sdfc.wiring.HarnessDriver._read / wait_frame / answer (frame layout
 * and seqlock protocol in wiring.py's module docstring), sdfc.plan.PlanBuffer (sample_tick, add,
 * reset) and sdfc.trajectory.Trajectory / Segment sampling, driver_node._take_dynamics_shm (the
 * lock-step wait for dynamics(k-1) on the 20-tick grid), the elapsed-tick and Hall-history logic of
 * driver_node._shm_loop, and LocalDrivers.home / step. Same doubles, same operation order, built
 * with the flags of sdfc.firmware.kernel (no FMA contraction, no fast-math), so a lock-step run gives
 * the Python loop's duties bit for bit (src/tests/test_driver_loop.py).
 *
 * What stays in Python (the run() caller and the other threads): attaching to the harness and
 * claiming the joints (HarnessDriver.attach; this loop maps the same segment by name), re-attaching
 * after the sim went away, re-homing decisions on a new epoch (run() returns an event and waits to
 * be told the home reference), the lock-step warnings while waiting for dynamics (run() returns
 * "dyn_wait" every 50 ms of waiting), publishing (drain() hands the rows out), parameters.
 *
 * Memory ordering: the seqlock uses C11 acquire loads / release stores and fences, so it is
 * correct on weakly ordered CPUs too (wiring.py's docstring: the Python side relies on x86 TSO).
 *
 * Threads: run() from one thread (the tick thread); push_dynamics, plan_*, drain, the lock and
 * the setters from any thread. One pthread mutex guards the firmware, the plans, the dynamics and
 * the ring; the tick thread holds it only while it computes a tick (a few us), never while it waits.
 * Python threads may hold it (``with loop:``) to call the Firmware objects' methods (configure,
 * reset, counters) safely between ticks: the tick thread never needs the GIL, so this cannot
 * deadlock.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <pthread.h>
#include <semaphore.h>
#include <signal.h>
#include <stdint.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "_firmware.h"

#define MAXJ 7                 /* wiring.MAX_JOINTS */
#define NJ_ARM 7               /* trajectory.N_JOINTS: plans and dynamics are arm-wide */
#define TICK_S 0.001           /* trajectory.TICK_S */
#define HIST_TICKS 9           /* wiring.HALL_HISTORY_TICKS */
#define SEQLOCK_RETRIES 100    /* wiring.SEQLOCK_RETRIES */
#define MAX_PLANS 64
#define MAX_DYN 64
#define DYN_SLICE_S 0.05       /* driver_node._take_dynamics_shm's wait slice */
#define ROW_FIXED 6            /* tick, lateness_ns, flags, epoch, release_ns, work_ns */
#define ROW_PER_JOINT 11       /* q_hall, qd_f, i_servo, i_sdfc, i_total, i_meas, duty, status, q_d, qd_d, qdd_d */

/* wiring.py layout (version 3) */
#define MAGIC 0x57464453u
#define LAYOUT_VERSION 3
#define TICK_NS 1000000LL      /* wiring.TICK_NS: the next tick starts this long after the last one's release */
#define HEADER_BYTES 128
#define RECORD_BYTES 64
#define H_VERSION 4
#define H_NJOINTS 6
#define H_SEQ 8
#define H_EPOCH 16
#define H_TICK 24
#define H_MODE 32
#define H_STATE 36
#define H_SIM_PID 40
#define H_DEADLINE 56
#define H_SIM_HEARTBEAT 48     /* the sim's stamp, written as the frame's last field before the seqlock ends */
#define H_INSTANCE 72
#define H_RELEASE 80           /* when the drivers act on the frames: the tick's start on their clock */
#define S_CURRENT 8
#define S_HALL 16
#define S_HALL_HIST 60
#define D_SEQ 0
#define D_TICK 8
#define D_EPOCH 16
#define D_DUTY 24
#define D_HEARTBEAT 32
#define D_PID 40
#define D_ANSWERS 48
#define D_SKIPPED 52
#define D_TORN 60
#define ST_CLOSED 2
#define MODE_REALTIME 1

/* row flags */
#define ROW_POST 1            /* publish the driver state of this tick (state grid, kinematics grid, first tick) */
#define ROW_HOMED 2           /* the joints were (re-)homed on this tick */
#define ROW_REALTIME 4

/* ---------------------------------------------------------------- trajectory plans (plan.py) */
typedef struct { double t0, s0, v0, a; } Phase;
typedef struct {
    double t_start, q_start[NJ_ARM], delta[NJ_ARM], decel, duration, s_end, q_end[NJ_ARM];
    int n_phases;
    Phase *phases;
} Segment;
typedef struct {
    double t_begin, q_hold[NJ_ARM];
    int n_seg;
    Segment *segs;
} Trajectory;

static void traj_free(Trajectory *t) {
    if (t->segs) {
        for (int i = 0; i < t->n_seg; i++)
            free(t->segs[i].phases);
        free(t->segs);
    }
    t->segs = NULL;
    t->n_seg = 0;
}

/* plan.trajectory_to_floats' layout -> Trajectory; -1 on a malformed array (plan.unpack already
   validated it in Python: this is a second guard, not the user-facing error) */
static int traj_parse(const double *d, Py_ssize_t n, Trajectory *out) {
    Py_ssize_t i = 0;
    memset(out, 0, sizeof *out);
#define TAKE(cnt) do { if (i + (cnt) > n) goto bad; } while (0)
    TAKE(1 + NJ_ARM + 1);
    out->t_begin = d[i++];
    for (int j = 0; j < NJ_ARM; j++) out->q_hold[j] = d[i++];
    double ns = d[i++];
    if (!(ns >= 0 && ns <= 10000) || ns != (double)(int)ns) goto bad;
    out->n_seg = (int)ns;
    out->segs = out->n_seg ? calloc((size_t)out->n_seg, sizeof(Segment)) : NULL;
    if (out->n_seg && !out->segs) goto bad;
    for (int s = 0; s < out->n_seg; s++) {
        Segment *g = &out->segs[s];
        TAKE(1 + 1 + 2 * NJ_ARM + 3 + NJ_ARM + 1);
        i++;                                   /* kind: sampling does not depend on it */
        g->t_start = d[i++];
        for (int j = 0; j < NJ_ARM; j++) g->q_start[j] = d[i++];
        for (int j = 0; j < NJ_ARM; j++) g->delta[j] = d[i++];
        g->decel = d[i++];
        g->duration = d[i++];
        g->s_end = d[i++];
        for (int j = 0; j < NJ_ARM; j++) g->q_end[j] = d[i++];
        double np = d[i++];
        if (!(np >= 0 && np <= 10000) || np != (double)(int)np) goto bad;
        g->n_phases = (int)np;
        TAKE(4 * g->n_phases);
        g->phases = g->n_phases ? malloc(sizeof(Phase) * (size_t)g->n_phases) : NULL;
        if (g->n_phases && !g->phases) goto bad;
        for (int p = 0; p < g->n_phases; p++) {
            g->phases[p].t0 = d[i++];
            g->phases[p].s0 = d[i++];
            g->phases[p].v0 = d[i++];
            g->phases[p].a = d[i++];
        }
    }
#undef TAKE
    if (i != n) goto bad;
    return 0;
bad:
    traj_free(out);
    return -1;
}

/* Trajectory.sample(t) -> q, qd, qdd (Segment.sample, Segment.path_state, bisect_right - 1) */
static void traj_sample(const Trajectory *tr, double t, double *q, double *qd, double *qdd) {
    int si = -1;
    for (int s = 0; s < tr->n_seg; s++) {          /* bisect_right(starts, t) - 1 */
        if (tr->segs[s].t_start <= t) si = s;
        else break;
    }
    if (si < 0) {
        for (int j = 0; j < NJ_ARM; j++) { q[j] = tr->q_hold[j]; qd[j] = 0.0; qdd[j] = 0.0; }
        return;
    }
    const Segment *g = &tr->segs[si];
    double tau = t - g->t_start;
    if (tau >= g->duration) {
        for (int j = 0; j < NJ_ARM; j++) { q[j] = g->q_end[j]; qd[j] = 0.0; qdd[j] = 0.0; }
        return;
    }
    if (!(tau >= 0.0)) tau = 0.0;                 /* max(tau, 0.0) */
    int pi = 0;
    for (int p = 0; p < g->n_phases; p++) {        /* max(0, bisect_right(phase_t0, tau) - 1) */
        if (g->phases[p].t0 <= tau) pi = p;
        else break;
    }
    const Phase *ph = &g->phases[pi];
    double dt = tau - ph->t0;
    double s = ph->s0 + ph->v0 * dt + 0.5 * ph->a * dt * dt;
    double sd = ph->v0 + ph->a * dt;
    double sdd = ph->a;
    for (int j = 0; j < NJ_ARM; j++) {
        q[j] = g->q_start[j] + g->delta[j] * s;
        qd[j] = g->delta[j] * sd;
        qdd[j] = g->delta[j] * sdd;
    }
}

/* ---------------------------------------------------------------- the loop object */
typedef struct { long long tick; double M[NJ_ARM], G[NJ_ARM]; } Dyn;

typedef struct {
    PyObject_HEAD
    pthread_mutex_t mu;
    pthread_cond_t dyn_cv, out_cv;
    volatile int stop;
    /* harness */
    int attached;
    unsigned char *base;
    size_t size;
    sem_t *wake, *done;
    int n_h;                        /* joints of the harness */
    int n;                          /* joints this driver owns */
    int idx[MAXJ];                  /* their harness indices, attach order */
    unsigned long long last_tick, last_epoch;
    int have_last;                  /* last_tick valid (HarnessDriver._last_tick >= 0) */
    long long torn_retries, torn_written;
    double slice_s;
    unsigned long long instance;
    /* the frame being worked on */
    int pending;                    /* a frame is read and not yet answered */
    int pending_stage;              /* 0 fresh, 1 realtime told, 2 epoch told, 3 sampled, 4 waiting for dynamics */
    int new_epoch;                  /* Frame.new_epoch */
    unsigned long long f_tick, f_epoch, f_deadline, f_published, f_release_at;
    long long next_release;         /* real time, frames published ahead: our next tick's start [ns], 0 = none */
    int f_mode;
    int f_hall[MAXJ];
    double f_cur[MAXJ];
    unsigned int f_hist[MAXJ];
    long long f_lateness, f_release, f_woke, f_work;   /* [ns] (real time; 0 in lock-step) */
    double f_q[NJ_ARM], f_qd[NJ_ARM], f_qdd[NJ_ARM];   /* the plan's setpoints of this tick */
    double dyn_waited;
    int realtime_told;
    /* firmware */
    PyObject *fw_obj[MAXJ];
    sdfc_fw *fw[MAXJ];
    int need_home;
    int home_on_grid;            /* set_home(q, on_grid): HallDecoder.home's on_grid (a rejoin) */
    double home_ref[NJ_ARM];
    long home_failures;
    char home_error[256];
    char tick_error[320];
    long long last_k;               /* driver_node._shm_loop's last_k */
    long long epoch_first_tick;
    long long ticks_missed, ticks_from_hall_history;
    /* settings */
    int wait_for_dynamics, state_every, kin_period;
    long long debug_delay_ns;
    /* plans (PlanBuffer) */
    Trajectory plans[MAX_PLANS];
    int n_plans;
    double q_initial[NJ_ARM];
    long long last_plan_id;
    long long plans_received, plans_late;
    double last_sampled_t;
    /* dynamics */
    Dyn dyn[MAX_DYN];
    int n_dyn;
    long long dyn_applied, dyn_duplicates, dyn_dropped;
    long long dyn_waits, dyn_wait_ns;   /* lock-step: ticks that waited for dynamics(k-1), and how long [ns] */
    /* output ring */
    double *ring;
    int ring_rows, row_width, head, count;
    long long rows_lost;
    int post_pending;
} DriverLoop;

static inline unsigned long long ld64(const DriverLoop *s, size_t off) {
    return __atomic_load_n((const unsigned long long *)(s->base + off), __ATOMIC_ACQUIRE);
}
static inline unsigned int ld32(const DriverLoop *s, size_t off) {
    return __atomic_load_n((const unsigned int *)(s->base + off), __ATOMIC_ACQUIRE);
}
static inline void st64(DriverLoop *s, size_t off, unsigned long long v) {
    __atomic_store_n((unsigned long long *)(s->base + off), v, __ATOMIC_RELEASE);
}
static inline void st32(DriverLoop *s, size_t off, unsigned int v) {
    __atomic_store_n((unsigned int *)(s->base + off), v, __ATOMIC_RELEASE);
}
static inline double ldf(const DriverLoop *s, size_t off) {
    unsigned long long u = ld64(s, off);
    double x;
    memcpy(&x, &u, 8);
    return x;
}
static inline void stf(DriverLoop *s, size_t off, double x) {
    unsigned long long u;
    memcpy(&u, &x, 8);
    st64(s, off, u);
}
static inline size_t sim_rec(int j) { return HEADER_BYTES + (size_t)RECORD_BYTES * j; }
static inline size_t drv_rec(const DriverLoop *s, int j) { return HEADER_BYTES + (size_t)RECORD_BYTES * (s->n_h + j); }

static long long mono_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (long long)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

/* the tick lock from a thread that holds the GIL: released while waiting, so that no thread ever
   waits for the lock while holding the GIL (a holder of the lock may be waiting for the GIL) */
static void lock_nogil(DriverLoop *s) {
    if (pthread_mutex_trylock(&s->mu) == 0) return;
    Py_BEGIN_ALLOW_THREADS
    pthread_mutex_lock(&s->mu);
    Py_END_ALLOW_THREADS
}

static void detach_harness(DriverLoop *s) {
    if (s->base) munmap(s->base, s->size);
    if (s->wake) sem_close(s->wake);
    if (s->done) sem_close(s->done);
    s->base = NULL;
    s->wake = s->done = NULL;
    s->attached = 0;
    s->pending = 0;
}

/* ---------------------------------------------------------------- plans */
static void plans_reset(DriverLoop *s, const double *q_initial) {
    for (int i = 0; i < s->n_plans; i++) traj_free(&s->plans[i]);
    memcpy(s->q_initial, q_initial, sizeof s->q_initial);
    memset(&s->plans[0], 0, sizeof(Trajectory));
    memcpy(s->plans[0].q_hold, q_initial, sizeof s->q_initial);
    s->plans[0].t_begin = 0.0;
    s->n_plans = 1;
    s->last_plan_id = -1;
    s->plans_received = 0;
    s->plans_late = 0;
    s->last_sampled_t = -INFINITY;
}

/* PlanBuffer.sample_tick(k) (trajectory_at drops the plans before the one in force) */
static void plans_sample(DriverLoop *s, long long k, double *q, double *qd, double *qdd) {
    double t = (double)k * TICK_S;
    s->last_sampled_t = t;
    int i = -1;
    for (int p = 0; p < s->n_plans; p++) {          /* bisect_right(begins, t) - 1 */
        if (s->plans[p].t_begin <= t) i = p;
        else break;
    }
    if (i < 0) i = 0;
    if (i > 0) {
        for (int p = 0; p < i; p++) traj_free(&s->plans[p]);
        memmove(&s->plans[0], &s->plans[i], sizeof(Trajectory) * (size_t)(s->n_plans - i));
        s->n_plans -= i;
    }
    traj_sample(&s->plans[0], t, q, qd, qdd);
}

/* ---------------------------------------------------------------- dynamics */
/* driver_node._take_dynamics_shm, without its wait: the newest dynamics older than k (None: 0) */
static int dyn_take(DriverLoop *s, long long k, double *M, double *G) {
    int best = -1;
    for (int i = 0; i < s->n_dyn; i++)
        if (s->dyn[i].tick < k && (best < 0 || s->dyn[i].tick > s->dyn[best].tick)) best = i;
    if (best < 0) return 0;
    memcpy(M, s->dyn[best].M, sizeof s->dyn[best].M);
    memcpy(G, s->dyn[best].G, sizeof s->dyn[best].G);
    long long t = s->dyn[best].tick;
    int w = 0;
    for (int i = 0; i < s->n_dyn; i++)
        if (s->dyn[i].tick >= k) s->dyn[w++] = s->dyn[i];
    s->n_dyn = w;
    s->dyn_applied = t;
    return 1;
}

static int dyn_has(const DriverLoop *s, long long t) {
    for (int i = 0; i < s->n_dyn; i++)
        if (s->dyn[i].tick == t) return 1;
    return 0;
}

/* ---------------------------------------------------------------- frame read (HarnessDriver._read) */
/* 1: a new frame is in s->f_*, 0: nothing new */
static int read_frame(DriverLoop *s) {
    unsigned long long s1, epoch = 0, tick = 0, deadline = 0, published = 0, release_at = 0;
    unsigned int mode = 0;
    int ok = 0;
    for (int attempt = 0; attempt < SEQLOCK_RETRIES; attempt++) {
        s1 = ld64(s, H_SEQ);
        if (s1 & 1) {
            s->torn_retries++;
            if (attempt > 3) sched_yield();
            continue;
        }
        epoch = ld64(s, H_EPOCH);
        tick = ld64(s, H_TICK);
        if (epoch == 0 || (s->have_last && tick == s->last_tick && epoch == s->last_epoch)) return 0;
        mode = ld32(s, H_MODE);
        deadline = ld64(s, H_DEADLINE);
        published = ld64(s, H_SIM_HEARTBEAT);
        release_at = ld64(s, H_RELEASE);
        for (int k = 0; k < s->n; k++) {
            size_t r = sim_rec(s->idx[k]);
            s->f_hall[k] = (int)ld32(s, r + S_HALL);
            s->f_cur[k] = ldf(s, r + S_CURRENT);
            s->f_hist[k] = ld32(s, r + S_HALL_HIST);
        }
        __atomic_thread_fence(__ATOMIC_ACQUIRE);
        if (ld64(s, H_SEQ) == s1) { ok = 1; break; }
        s->torn_retries++;
    }
    if (!ok) return 0;
    if (epoch != s->last_epoch) {
        s->new_epoch = 1;
    } else if (s->have_last && tick > s->last_tick + 1) {
        unsigned int gap = (unsigned int)(tick - s->last_tick - 1);
        for (int k = 0; k < s->n; k++) {
            size_t a = drv_rec(s, s->idx[k]) + D_SKIPPED;
            st32(s, a, ld32(s, a) + gap);
        }
    }
    s->f_tick = tick;
    s->f_epoch = epoch;
    s->f_mode = (int)mode;
    s->f_deadline = deadline;
    s->f_published = published;
    s->f_release_at = release_at;
    s->last_tick = tick;
    s->last_epoch = epoch;
    s->have_last = 1;
    return 1;
}

/* clock_nanosleep to an absolute CLOCK_MONOTONIC time [ns] (wiring.Sleeper) */
static void sleep_until(long long t_ns) {
    struct timespec ts = {(time_t)(t_ns / 1000000000LL), (long)(t_ns % 1000000000LL)};
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR) {}
}

static void heartbeat(DriverLoop *s, long long now) {
    for (int k = 0; k < s->n; k++) st64(s, drv_rec(s, s->idx[k]) + D_HEARTBEAT, (unsigned long long)now);
}

static int sim_gone(DriverLoop *s) {
    if (ld32(s, H_STATE) == ST_CLOSED) return 1;
    pid_t pid = (pid_t)ld32(s, H_SIM_PID);
    if (pid <= 0) return 1;
    if (kill(pid, 0) == 0) return 0;
    return errno != EPERM;            /* wiring._pid_alive */
}

static void drain_sem(sem_t *sem) {
    while (sem_trywait(sem) == 0) {}
}

/* HarnessDriver.answer */
static void answer(DriverLoop *s, const double *duties) {
    long long now = mono_ns();
    for (int k = 0; k < s->n; k++) {
        size_t r = drv_rec(s, s->idx[k]);
        unsigned long long sq = (ld64(s, r + D_SEQ) + 1) | 1;
        st64(s, r + D_SEQ, sq);
        __atomic_thread_fence(__ATOMIC_RELEASE);
        st64(s, r + D_TICK, s->f_tick);
        st64(s, r + D_EPOCH, s->f_epoch);
        stf(s, r + D_DUTY, duties[k]);
        st64(s, r + D_SEQ, sq + 1);
        st64(s, r + D_HEARTBEAT, (unsigned long long)now);
        st32(s, r + D_ANSWERS, ld32(s, r + D_ANSWERS) + 1);
    }
    if (s->torn_retries != s->torn_written) {
        s->torn_written = s->torn_retries;
        for (int k = 0; k < s->n; k++)
            st32(s, drv_rec(s, s->idx[k]) + D_TORN, (unsigned int)(s->torn_retries & 0xFFFFFFFFu));
    }
    if (s->f_mode != MODE_REALTIME) sem_post(s->done);
}

static double *ring_slot(DriverLoop *s) {
    if (s->count == s->ring_rows) {           /* full: the oldest row is lost (counted) */
        s->head = (s->head + 1) % s->ring_rows;
        s->count--;
        s->rows_lost++;
    }
    int i = (s->head + s->count) % s->ring_rows;
    s->count++;
    return s->ring + (size_t)i * s->row_width;
}

static void abs_timeout(struct timespec *ts, double seconds) {
    clock_gettime(CLOCK_REALTIME, ts);    /* sem_timedwait and default condvars: CLOCK_REALTIME */
    long long ns = (long long)(seconds * 1e9);
    ts->tv_sec += ns / 1000000000LL;
    ts->tv_nsec += ns % 1000000000LL;
    if (ts->tv_nsec >= 1000000000L) { ts->tv_sec++; ts->tv_nsec -= 1000000000L; }
}

/* ---------------------------------------------------------------- one tick (the pending frame) */
enum { EV_NONE, EV_IDLE, EV_SIM_GONE, EV_REALTIME, EV_NEW_EPOCH, EV_DYN_WAIT, EV_STOPPED, EV_NOT_ATTACHED,
       EV_TICK_ERROR };

/* run the pending frame as far as it goes without Python; returns EV_NONE when it was answered */
static int run_pending(DriverLoop *s) {
    long long k = (long long)s->f_tick;
    int realtime = s->f_mode == MODE_REALTIME;
    if (s->pending_stage == 0) {
        long long now = mono_ns();
        long long at = (long long)s->f_release_at;
        s->next_release = 0;
        if (realtime && at) {
            if (at > now)                    /* published ahead: the tick starts at R_k on our clock */
                sleep_until(at < now + TICK_NS ? at : now + TICK_NS);
            if (at > (long long)s->f_published) s->next_release = at + TICK_NS;   /* the next frame is there by then */
            now = mono_ns();
        }
        long long from = at > (long long)s->f_published ? at : (long long)s->f_published;
        s->f_lateness = (realtime && at) ? now - at : 0;
        s->f_release = (realtime && s->f_published) ? now - from : 0;
        s->f_woke = now;
        s->pending_stage = 1;
        if (!s->realtime_told) {             /* the first frame, lock-step or real time */
            s->realtime_told = 1;
            return EV_REALTIME;              /* the caller asks for SCHED_FIFO for this thread */
        }
    }
    if (s->pending_stage == 1) {
        s->pending_stage = 2;
        if (s->new_epoch) return EV_NEW_EPOCH;   /* the caller re-homes (set_home) and resets */
    }
    double *q = s->f_q, *qd = s->f_qd, *qdd = s->f_qdd, M[NJ_ARM], G[NJ_ARM];
    pthread_mutex_lock(&s->mu);
    if (s->pending_stage == 2) {              /* sampled once, before any wait (as _shm_loop does) */
        plans_sample(s, k, q, qd, qdd);
        s->pending_stage = 3;
        s->dyn_waited = 0.0;
    }
    int need = !realtime && s->wait_for_dynamics && k >= 1 && (k - 1) % s->kin_period == 0 &&
               k - 1 >= s->epoch_first_tick;
    if (need && !dyn_has(s, k - 1) && !s->stop) {
        long long t_wait = mono_ns();
        if (s->pending_stage == 3) { s->dyn_waits++; s->pending_stage = 4; }
        while (!dyn_has(s, k - 1) && !s->stop) {
            struct timespec ts;
            abs_timeout(&ts, DYN_SLICE_S);
            if (pthread_cond_timedwait(&s->dyn_cv, &s->mu, &ts) == ETIMEDOUT) {
                s->dyn_waited += DYN_SLICE_S;
                s->dyn_wait_ns += mono_ns() - t_wait;
                pthread_mutex_unlock(&s->mu);
                return EV_DYN_WAIT;          /* the caller repeats the state / warns, then run() again */
            }
        }
        s->dyn_wait_ns += mono_ns() - t_wait;
    }
    if (s->stop) {
        pthread_mutex_unlock(&s->mu);
        return EV_STOPPED;
    }
    int have_dyn = dyn_take(s, k, M, G);
    /* elapsed ticks and the Hall history (driver_node._shm_loop) */
    long long elapsed = (0 <= s->last_k && s->last_k < k && !s->new_epoch) ? k - s->last_k : 1;
    if (elapsed > 1) s->ticks_missed += elapsed - 1;
    s->last_k = k;
    int missed[MAXJ][HIST_TICKS];
    int n_missed = 0;
    if (elapsed > 1) {
        for (int i = 0; i < s->n; i++) {
            unsigned int h = s->f_hist[i];
            long long nm = elapsed - 1;
            long long known = (long long)(h >> 28) - 1;
            if (known < nm) nm = known;
            int c = 0;
            for (long long m = nm; m > 0; m--) missed[i][c++] = (int)((h >> (3 * m)) & 7u);
            if (i == 0) n_missed = c;
        }
        s->ticks_from_hall_history += n_missed;
        elapsed -= n_missed;
    }
    int flags = realtime ? ROW_REALTIME : 0;
    /* _tick_core: home first (with this frame's Hall codes), then LocalDrivers.step */
    if (s->need_home) {
        int ok = 1;
        for (int i = 0; i < s->n; i++) {
            const char *err = NULL;
            int j = s->idx[i];
            if (sdfc_fw_home(s->fw[i], s->home_ref[j], s->f_hall[i], s->home_on_grid, &err) < 0) {
                s->home_failures++;
                snprintf(s->home_error, sizeof s->home_error, "%s", err ? err : "homing failed");
                ok = 0;
                break;
            }
        }
        if (ok) { s->need_home = 0; flags |= ROW_HOMED; }
        elapsed = 1;
        n_missed = 0;
    }
    if (have_dyn)
        for (int i = 0; i < s->n; i++) sdfc_fw_set_dynamics(s->fw[i], M[s->idx[i]], G[s->idx[i]]);
    double duties[MAXJ];
    sdfc_fw_out o[MAXJ];
    for (int i = 0; i < s->n; i++) {
        int j = s->idx[i];
        sdfc_fw_tick(s->fw[i], s->f_hall[i], s->f_cur[i], 1, q[j], qd[j], qdd[j], 0, 0.0, elapsed,
                     n_missed ? missed[i] : NULL, n_missed, &o[i]);
        duties[i] = o[i].duty;
        if (s->fw[i]->tick_error) {          /* where the Python tick raises: no answer, the caller raises */
            snprintf(s->tick_error, sizeof s->tick_error, "tick %lld, joint index %d: %s", k, j, s->fw[i]->tick_error);
            s->pending = 0;
            s->pending_stage = 0;
            pthread_mutex_unlock(&s->mu);
            return EV_TICK_ERROR;
        }
    }
    pthread_mutex_unlock(&s->mu);
    if (s->debug_delay_ns > 0) {
        struct timespec d = {(time_t)(s->debug_delay_ns / 1000000000LL), (long)(s->debug_delay_ns % 1000000000LL)};
        while (nanosleep(&d, &d) == -1 && errno == EINTR) {}
    }
    answer(s, duties);
    s->f_work = realtime ? mono_ns() - s->f_woke : 0;
    /* the output row (driver_node._after_tick's state and telemetry) */
    int post = (k % s->state_every == 0) || (k % s->kin_period == 0) || (k == s->epoch_first_tick);
    if (post) flags |= ROW_POST;
    pthread_mutex_lock(&s->mu);
    double *row = ring_slot(s);
    row[0] = (double)k;
    row[1] = (double)s->f_lateness;
    row[2] = (double)flags;
    row[3] = (double)s->f_epoch;
    row[4] = (double)s->f_release;
    row[5] = (double)s->f_work;
    for (int i = 0; i < s->n; i++) {
        double *r = row + ROW_FIXED + ROW_PER_JOINT * i;
        int j = s->idx[i];
        r[0] = o[i].q_hall_rad; r[1] = o[i].qd_filtered_rad_s; r[2] = o[i].i_servo_a; r[3] = o[i].i_sdfc_a;
        r[4] = o[i].i_total_a; r[5] = o[i].i_measured_a; r[6] = o[i].duty; r[7] = (double)o[i].status;
        r[8] = q[j]; r[9] = qd[j]; r[10] = qdd[j];
    }
    if (post) {
        s->post_pending = 1;
        pthread_cond_broadcast(&s->out_cv);
    }
    pthread_mutex_unlock(&s->mu);
    s->new_epoch = 0;
    s->pending = 0;
    s->pending_stage = 0;
    return EV_NONE;
}

/* ---------------------------------------------------------------- Python methods */
static PyObject *ev_tuple(DriverLoop *s, int ev) {
    switch (ev) {
    case EV_IDLE: return Py_BuildValue("(s)", "idle");
    case EV_SIM_GONE: return Py_BuildValue("(s)", "sim_gone");
    case EV_NOT_ATTACHED: return Py_BuildValue("(s)", "not_attached");
    case EV_STOPPED: return Py_BuildValue("(s)", "stopped");
    case EV_REALTIME: return Py_BuildValue("(sKs)", "schedule", s->f_tick, s->f_mode == MODE_REALTIME ? "realtime" : "lockstep");
    case EV_NEW_EPOCH: return Py_BuildValue("(sKK)", "new_epoch", s->f_tick, s->f_epoch);
    case EV_DYN_WAIT: return Py_BuildValue("(sKd)", "dyn_wait", s->f_tick, s->dyn_waited);
    case EV_TICK_ERROR: return Py_BuildValue("(ss)", "tick_error", s->tick_error);
    }
    Py_RETURN_NONE;
}

/* run(timeout_s) -> event tuple: runs ticks until something needs Python or no frame came within
   timeout_s [s]: ("idle",), ("sim_gone",), ("schedule", k, mode) (the first frame: ask for SCHED_FIFO),
   ("new_epoch", k, epoch),
   ("dyn_wait", k, waited_s), ("stopped",), ("not_attached",), ("tick_error", message) (where the
   Python firmware raises; the tick is not answered) */
static PyObject *DL_run(DriverLoop *s, PyObject *args) {
    double timeout_s;
    if (!PyArg_ParseTuple(args, "d", &timeout_s)) return NULL;
    if (!s->attached) return ev_tuple(s, EV_NOT_ATTACHED);
    int ev = EV_NONE;
    Py_BEGIN_ALLOW_THREADS
    long long until = mono_ns() + (long long)(timeout_s * 1e9);
    while (ev == EV_NONE) {
        if (s->stop) { ev = EV_STOPPED; break; }
        if (s->pending) {
            ev = run_pending(s);
            if (ev != EV_NONE) break;
            until = mono_ns() + (long long)(timeout_s * 1e9);   /* idle is counted from the last tick */
            continue;
        }
        if (read_frame(s)) {
            int v;
            if (sem_getvalue(s->wake, &v) == 0 && v > 1) drain_sem(s->wake);   /* posts piled up */
            s->pending = 1;
            s->pending_stage = 0;
            continue;
        }
        long long now = mono_ns();
        double remaining = (until - now) / 1e9;
        if (remaining <= 0) { ev = EV_IDLE; break; }
        if (remaining > s->slice_s) remaining = s->slice_s;
        if (s->next_release) {              /* our next tick's start: sleep to it, not to the sim's post */
            long long t = s->next_release;
            s->next_release = 0;
            if (now < t && t <= now + (long long)(remaining * 1e9)) {
                sleep_until(t);
                continue;
            }
        }
        struct timespec ts;
        abs_timeout(&ts, remaining);
        if (sem_timedwait(s->wake, &ts) != 0) {
            heartbeat(s, mono_ns());
            if (sim_gone(s)) ev = EV_SIM_GONE;
        }
    }
    Py_END_ALLOW_THREADS
    return ev_tuple(s, ev);
}

static int double_list(PyObject *seq, double *out, int n, const char *what) {
    PyObject *f = PySequence_Fast(seq, what);
    if (!f) return -1;
    if (PySequence_Fast_GET_SIZE(f) != n) {
        PyErr_Format(PyExc_ValueError, "%s: expected %d values, got %zd", what, n, PySequence_Fast_GET_SIZE(f));
        Py_DECREF(f);
        return -1;
    }
    for (int i = 0; i < n; i++) {
        out[i] = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(f, i));
        if (out[i] == -1.0 && PyErr_Occurred()) { Py_DECREF(f); return -1; }
    }
    Py_DECREF(f);
    return 0;
}

/* attach(name, joints, n_joints, slice_s, instance): map harness ``name`` (already created by the
   sim and claimed by HarnessDriver.attach for ``joints``, harness indices in attach order) */
static PyObject *DL_attach(DriverLoop *s, PyObject *args) {
    const char *name;
    PyObject *joints;
    int n_h;
    double slice_s;
    unsigned long long instance;
    if (!PyArg_ParseTuple(args, "sOidK", &name, &joints, &n_h, &slice_s, &instance)) return NULL;
    PyObject *f = PySequence_Fast(joints, "joints");
    if (!f) return NULL;
    Py_ssize_t n = PySequence_Fast_GET_SIZE(f);
    if (n < 1 || n > MAXJ || n_h < 1 || n_h > MAXJ) {
        Py_DECREF(f);
        return PyErr_Format(PyExc_ValueError, "attach: %zd joints of a %d-joint harness", n, n_h);
    }
    int idx[MAXJ], lo = MAXJ;
    for (Py_ssize_t i = 0; i < n; i++) {
        long v = PyLong_AsLong(PySequence_Fast_GET_ITEM(f, i));
        if ((v == -1 && PyErr_Occurred()) || v < 0 || v >= n_h) {
            Py_DECREF(f);
            if (!PyErr_Occurred()) PyErr_Format(PyExc_ValueError, "attach: joint index %ld outside 0..%d", v, n_h - 1);
            return NULL;
        }
        idx[i] = (int)v;
        if (v < lo) lo = (int)v;
    }
    Py_DECREF(f);
    if (n != s->n)
        return PyErr_Format(PyExc_ValueError, "attach: %zd joints for a loop of %d firmware", n, s->n);
    if (s->attached) detach_harness(s);
    char path[96], sem_w[112], sem_d[112];
    snprintf(path, sizeof path, "/%s", name);
    snprintf(sem_w, sizeof sem_w, "/%s.w%d", name, lo);
    snprintf(sem_d, sizeof sem_d, "/%s.done", name);
    int fd = shm_open(path, O_RDWR, 0);
    if (fd < 0) return PyErr_SetFromErrnoWithFilename(PyExc_OSError, path);
    struct stat st;
    size_t need = HEADER_BYTES + 2 * (size_t)RECORD_BYTES * n_h;
    if (fstat(fd, &st) != 0 || (size_t)st.st_size < need) {
        close(fd);
        return PyErr_Format(PyExc_OSError, "%s: %lld bytes, a %d-joint harness needs %zu", path,
                            (long long)st.st_size, n_h, need);
    }
    void *base = mmap(NULL, need, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
    close(fd);
    if (base == MAP_FAILED) return PyErr_SetFromErrnoWithFilename(PyExc_OSError, path);
    sem_t *w = sem_open(sem_w, 0), *d = sem_open(sem_d, 0);
    if (w == SEM_FAILED || d == SEM_FAILED) {
        int e = errno;
        if (w != SEM_FAILED) sem_close(w);
        if (d != SEM_FAILED) sem_close(d);
        munmap(base, need);
        errno = e;
        return PyErr_SetFromErrnoWithFilename(PyExc_OSError, w == SEM_FAILED ? sem_w : sem_d);
    }
    s->base = base;
    s->size = need;
    s->wake = w;
    s->done = d;
    s->n_h = n_h;
    memcpy(s->idx, idx, sizeof idx);
    s->slice_s = slice_s;
    s->instance = instance;
    s->have_last = 0;
    s->next_release = 0;
    s->last_tick = 0;
    s->last_epoch = 0;
    s->pending = 0;
    s->pending_stage = 0;
    s->new_epoch = 1;
    s->torn_written = -1;
    s->attached = 1;
    Py_RETURN_NONE;
}

static PyObject *DL_detach(DriverLoop *s, PyObject *Py_UNUSED(a)) {
    detach_harness(s);
    Py_RETURN_NONE;
}

/* set_home(q_ref, on_grid=False): home every joint on the next tick, from q_ref (arm-wide [rad]) and that
   tick's Hall codes (LocalDrivers.home); epoch_first_tick = the pending frame's tick; the last_k chain restarts */
static PyObject *DL_set_home(DriverLoop *s, PyObject *args) {
    PyObject *q;
    int on_grid = 0;
    if (!PyArg_ParseTuple(args, "O|p", &q, &on_grid)) return NULL;
    double ref[NJ_ARM];
    if (double_list(q, ref, NJ_ARM, "set_home") < 0) return NULL;
    lock_nogil(s);
    memcpy(s->home_ref, ref, sizeof ref);
    s->home_on_grid = on_grid;
    s->need_home = 1;
    s->epoch_first_tick = s->pending ? (long long)s->f_tick : 0;
    pthread_mutex_unlock(&s->mu);
    Py_RETURN_NONE;
}

static PyObject *DL_push_dynamics(DriverLoop *s, PyObject *args) {
    long long tick;
    PyObject *Mo, *Go;
    if (!PyArg_ParseTuple(args, "LOO", &tick, &Mo, &Go)) return NULL;
    Dyn d;
    d.tick = tick;
    if (double_list(Mo, d.M, NJ_ARM, "M_k") < 0 || double_list(Go, d.G, NJ_ARM, "G_k") < 0) return NULL;
    int taken = 0;
    lock_nogil(s);
    if (tick > s->dyn_applied && !dyn_has(s, tick)) {
        if (s->n_dyn == MAX_DYN) {          /* never in practice (one per 20 ticks): drop the oldest */
            int o = 0;
            for (int i = 1; i < s->n_dyn; i++) if (s->dyn[i].tick < s->dyn[o].tick) o = i;
            s->dyn[o] = s->dyn[--s->n_dyn];
            s->dyn_dropped++;
        }
        s->dyn[s->n_dyn++] = d;
        taken = 1;
        pthread_cond_broadcast(&s->dyn_cv);
    } else {
        s->dyn_duplicates++;
    }
    pthread_mutex_unlock(&s->mu);
    return PyBool_FromLong(taken);
}

static PyObject *DL_clear_dynamics(DriverLoop *s, PyObject *Py_UNUSED(a)) {
    lock_nogil(s);
    s->n_dyn = 0;
    s->dyn_applied = -1;
    pthread_mutex_unlock(&s->mu);
    Py_RETURN_NONE;
}

static PyObject *DL_plan_reset(DriverLoop *s, PyObject *args) {
    PyObject *q;
    if (!PyArg_ParseTuple(args, "O", &q)) return NULL;
    double qi[NJ_ARM];
    if (double_list(q, qi, NJ_ARM, "plan_reset") < 0) return NULL;
    lock_nogil(s);
    plans_reset(s, qi);
    pthread_mutex_unlock(&s->mu);
    Py_RETURN_NONE;
}

/* plan_add(plan_id, floats): PlanBuffer.add with the trajectory in plan.trajectory_to_floats' layout */
static PyObject *DL_plan_add(DriverLoop *s, PyObject *args) {
    long long plan_id;
    PyObject *data;
    if (!PyArg_ParseTuple(args, "LO", &plan_id, &data)) return NULL;
    PyObject *f = PySequence_Fast(data, "plan");
    if (!f) return NULL;
    Py_ssize_t n = PySequence_Fast_GET_SIZE(f);
    double *buf = malloc(sizeof(double) * (size_t)(n ? n : 1));
    if (!buf) { Py_DECREF(f); return PyErr_NoMemory(); }
    for (Py_ssize_t i = 0; i < n; i++) {
        buf[i] = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(f, i));
        if (buf[i] == -1.0 && PyErr_Occurred()) { free(buf); Py_DECREF(f); return NULL; }
    }
    Py_DECREF(f);
    Trajectory tr;
    int bad = traj_parse(buf, n, &tr);
    free(buf);
    if (bad) return PyErr_Format(PyExc_ValueError, "plan_add: not a trajectory in plan.trajectory_to_floats' layout");
    int taken = 0;
    lock_nogil(s);
    if (plan_id > s->last_plan_id) {
        s->last_plan_id = plan_id;
        s->plans_received++;
        if (tr.t_begin <= s->last_sampled_t) s->plans_late++;
        int i = 0;                                   /* bisect_left(begins, t_begin) */
        while (i < s->n_plans && s->plans[i].t_begin < tr.t_begin) i++;
        for (int p = i; p < s->n_plans; p++) traj_free(&s->plans[p]);
        s->n_plans = i;
        if (s->n_plans == MAX_PLANS) {               /* never in practice: sampling drops old ones */
            traj_free(&s->plans[0]);
            memmove(&s->plans[0], &s->plans[1], sizeof(Trajectory) * (MAX_PLANS - 1));
            s->n_plans--;
        }
        s->plans[s->n_plans++] = tr;
        taken = 1;
    }
    pthread_mutex_unlock(&s->mu);
    if (!taken) traj_free(&tr);
    return PyBool_FromLong(taken);
}

/* plan_sample(k) -> (q, qd, qdd): PlanBuffer.sample_tick (tests) */
static PyObject *DL_plan_sample(DriverLoop *s, PyObject *args) {
    long long k;
    if (!PyArg_ParseTuple(args, "L", &k)) return NULL;
    double q[NJ_ARM], qd[NJ_ARM], qdd[NJ_ARM];
    lock_nogil(s);
    plans_sample(s, k, q, qd, qdd);
    pthread_mutex_unlock(&s->mu);
    PyObject *out = PyTuple_New(3);
    double *v[3] = {q, qd, qdd};
    for (int a = 0; a < 3; a++) {
        PyObject *l = PyList_New(NJ_ARM);
        for (int j = 0; j < NJ_ARM; j++) PyList_SET_ITEM(l, j, PyFloat_FromDouble(v[a][j]));
        PyTuple_SET_ITEM(out, a, l);
    }
    return out;
}

/* drain(timeout_s) -> bytes: the output rows since the last drain (float64, row_width each), waiting
   up to timeout_s [s] for a row to publish (ROW_POST) when there is none yet */
static PyObject *DL_drain(DriverLoop *s, PyObject *args) {
    double timeout_s;
    if (!PyArg_ParseTuple(args, "d", &timeout_s)) return NULL;
    double *tmp = NULL;
    int rows = 0;
    Py_BEGIN_ALLOW_THREADS
    pthread_mutex_lock(&s->mu);   /* (GIL released here) */
    if (!s->post_pending && timeout_s > 0 && !s->stop) {
        struct timespec ts;
        abs_timeout(&ts, timeout_s);
        while (!s->post_pending && !s->stop)
            if (pthread_cond_timedwait(&s->out_cv, &s->mu, &ts) == ETIMEDOUT) break;
    }
    rows = s->count;
    if (rows) {
        tmp = malloc(sizeof(double) * (size_t)rows * s->row_width);
        if (tmp) {
            for (int r = 0; r < rows; r++)
                memcpy(tmp + (size_t)r * s->row_width, s->ring + (size_t)((s->head + r) % s->ring_rows) * s->row_width,
                       sizeof(double) * s->row_width);
            s->head = (s->head + rows) % s->ring_rows;
            s->count = 0;
        }
    }
    s->post_pending = 0;
    pthread_mutex_unlock(&s->mu);
    Py_END_ALLOW_THREADS
    if (rows && !tmp) return PyErr_NoMemory();
    PyObject *b = PyBytes_FromStringAndSize((const char *)tmp, (Py_ssize_t)(sizeof(double) * (size_t)rows * s->row_width));
    free(tmp);
    return b;
}

static PyObject *DL_request_stop(DriverLoop *s, PyObject *Py_UNUSED(a)) {
    lock_nogil(s);
    s->stop = 1;
    pthread_cond_broadcast(&s->dyn_cv);
    pthread_cond_broadcast(&s->out_cv);
    pthread_mutex_unlock(&s->mu);
    if (s->wake) sem_post(s->wake);
    Py_RETURN_NONE;
}

static PyObject *DL_configure(DriverLoop *s, PyObject *args, PyObject *kw) {
    static char *names[] = {"wait_for_dynamics", "state_every", "debug_delay_ns", NULL};
    int wfd = -1, every = -1;
    long long delay = -1;
    if (!PyArg_ParseTupleAndKeywords(args, kw, "|$piL", names, &wfd, &every, &delay)) return NULL;
    if (every == 0 || every < -1) return PyErr_Format(PyExc_ValueError, "state_every %d must be >= 1 [ticks]", every);
    lock_nogil(s);
    if (wfd >= 0) s->wait_for_dynamics = wfd;
    if (every > 0) s->state_every = every;
    if (delay >= 0) s->debug_delay_ns = delay;
    pthread_mutex_unlock(&s->mu);
    Py_RETURN_NONE;
}

static PyObject *DL_counters(DriverLoop *s, PyObject *Py_UNUSED(a)) {
    lock_nogil(s);
    PyObject *d = Py_BuildValue(
        "{s:L,s:L,s:L,s:L,s:L,s:L,s:L,s:L,s:L,s:l,s:s,s:L,s:i,s:L,s:d}",
        "ticks_missed", s->ticks_missed, "ticks_from_hall_history", s->ticks_from_hall_history,
        "torn_retries", s->torn_retries, "plans_received", s->plans_received, "plans_late", s->plans_late,
        "last_plan_id", s->last_plan_id, "dynamics_duplicates", s->dyn_duplicates,
        "dynamics_dropped", s->dyn_dropped, "rows_lost", s->rows_lost, "home_failures", s->home_failures,
        "home_error", s->home_error, "epoch_first_tick", s->epoch_first_tick, "plans_held", s->n_plans,
        "dynamics_waits", s->dyn_waits, "dynamics_wait_s", s->dyn_wait_ns / 1e9);
    pthread_mutex_unlock(&s->mu);
    return d;
}

static PyObject *DL_enter(DriverLoop *s, PyObject *Py_UNUSED(a)) {
    Py_BEGIN_ALLOW_THREADS
    pthread_mutex_lock(&s->mu);
    Py_END_ALLOW_THREADS
    Py_INCREF(s);
    return (PyObject *)s;
}

static PyObject *DL_exit(DriverLoop *s, PyObject *Py_UNUSED(a)) {
    pthread_mutex_unlock(&s->mu);
    Py_RETURN_FALSE;
}

static int DL_init(DriverLoop *s, PyObject *args, PyObject *kw) {
    static char *names[] = {"firmware", "q_initial", "state_every", "kinematics_period", "wait_for_dynamics",
                            "ring_rows", NULL};
    PyObject *fws, *q0;
    int every = 10, kin = 20, wfd = 1, ring_rows = 8192;
    if (s->ring) {
        PyErr_SetString(PyExc_RuntimeError, "DriverLoop is initialised once");
        return -1;
    }
    if (!PyArg_ParseTupleAndKeywords(args, kw, "OO|$iipi", names, &fws, &q0, &every, &kin, &wfd, &ring_rows))
        return -1;
    if (every < 1 || kin < 1 || ring_rows < 16) {
        PyErr_Format(PyExc_ValueError, "state_every %d, kinematics_period %d must be >= 1, ring_rows %d >= 16",
                     every, kin, ring_rows);
        return -1;
    }
    PyObject *f = PySequence_Fast(fws, "firmware");
    if (!f) return -1;
    Py_ssize_t n = PySequence_Fast_GET_SIZE(f);
    if (n < 1 || n > MAXJ) {
        Py_DECREF(f);
        PyErr_Format(PyExc_ValueError, "firmware: 1..%d Firmware objects, got %zd", MAXJ, n);
        return -1;
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *o = PySequence_Fast_GET_ITEM(f, i);
        sdfc_fw *fw = sdfc_fw_of(o);
        if (!fw) { Py_DECREF(f); return -1; }
        Py_INCREF(o);
        s->fw_obj[i] = o;
        s->fw[i] = fw;
    }
    s->n = (int)n;
    Py_DECREF(f);
    double qi[NJ_ARM];
    if (double_list(q0, qi, NJ_ARM, "q_initial") < 0) return -1;
    s->state_every = every;
    s->kin_period = kin;
    s->wait_for_dynamics = wfd;
    s->row_width = ROW_FIXED + ROW_PER_JOINT * s->n;
    s->ring_rows = ring_rows;
    s->ring = calloc((size_t)ring_rows * s->row_width, sizeof(double));
    if (!s->ring) { PyErr_NoMemory(); return -1; }
    pthread_mutexattr_t ma;   /* recursive: a Python thread inside "with loop:" may call the methods */
    pthread_mutexattr_init(&ma);
    pthread_mutexattr_settype(&ma, PTHREAD_MUTEX_RECURSIVE);
    /* priority inheritance: a Python thread holding the lock runs at the tick thread's SCHED_FIFO
       priority until it lets go (the output thread copying rows, a parameter change) */
    pthread_mutexattr_setprotocol(&ma, PTHREAD_PRIO_INHERIT);
    pthread_mutex_init(&s->mu, &ma);
    pthread_mutexattr_destroy(&ma);
    pthread_cond_init(&s->dyn_cv, NULL);
    pthread_cond_init(&s->out_cv, NULL);
    s->last_k = -1;
    s->dyn_applied = -1;
    s->torn_written = -1;
    memcpy(s->home_ref, qi, sizeof qi);
    plans_reset(s, qi);
    return 0;
}

static void DL_dealloc(DriverLoop *s) {
    detach_harness(s);
    for (int i = 0; i < s->n; i++) Py_XDECREF(s->fw_obj[i]);
    for (int i = 0; i < s->n_plans; i++) traj_free(&s->plans[i]);
    if (s->ring) {
        free(s->ring);
        pthread_mutex_destroy(&s->mu);
        pthread_cond_destroy(&s->dyn_cv);
        pthread_cond_destroy(&s->out_cv);
    }
    Py_TYPE(s)->tp_free((PyObject *)s);
}

static PyObject *DL_get_row_width(DriverLoop *s, void *c) { (void)c; return PyLong_FromLong(s->row_width); }
static PyObject *DL_get_attached(DriverLoop *s, void *c) { (void)c; return PyBool_FromLong(s->attached); }

static PyMethodDef DL_methods[] = {
    {"run", (PyCFunction)DL_run, METH_VARARGS, "run(timeout_s) -> event tuple (GIL released while ticking)"},
    {"attach", (PyCFunction)DL_attach, METH_VARARGS, "attach(name, joints, n_joints, slice_s, instance)"},
    {"detach", (PyCFunction)DL_detach, METH_NOARGS, "unmap the harness"},
    {"set_home", (PyCFunction)DL_set_home, METH_VARARGS, "set_home(q_ref, on_grid=False): home on the next tick"},
    {"push_dynamics", (PyCFunction)DL_push_dynamics, METH_VARARGS, "push_dynamics(tick, M_k, G_k) -> taken"},
    {"clear_dynamics", (PyCFunction)DL_clear_dynamics, METH_NOARGS, "forget held dynamics (new epoch)"},
    {"plan_reset", (PyCFunction)DL_plan_reset, METH_VARARGS, "PlanBuffer.reset with q_initial [rad]"},
    {"plan_add", (PyCFunction)DL_plan_add, METH_VARARGS, "plan_add(plan_id, trajectory floats) -> taken"},
    {"plan_sample", (PyCFunction)DL_plan_sample, METH_VARARGS, "plan_sample(k) -> (q, qd, qdd)"},
    {"drain", (PyCFunction)DL_drain, METH_VARARGS, "drain(timeout_s) -> bytes of float64 rows"},
    {"request_stop", (PyCFunction)DL_request_stop, METH_NOARGS, "make run() and drain() return"},
    {"configure", (PyCFunction)(void (*)(void))DL_configure, METH_VARARGS | METH_KEYWORDS,
     "configure(*, wait_for_dynamics, state_every, debug_delay_ns)"},
    {"counters", (PyCFunction)DL_counters, METH_NOARGS, "counters dict"},
    {"__enter__", (PyCFunction)DL_enter, METH_NOARGS, "hold the tick lock (between ticks)"},
    {"__exit__", (PyCFunction)DL_exit, METH_VARARGS, "release the tick lock"},
    {NULL, NULL, 0, NULL},
};

static PyGetSetDef DL_getset[] = {
    {"row_width", (getter)DL_get_row_width, NULL, "floats per output row", NULL},
    {"attached", (getter)DL_get_attached, NULL, "mapped to a harness", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

static PyTypeObject DriverLoopType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "sdfc.firmware._cfirmware.DriverLoop",
    .tp_basicsize = sizeof(DriverLoop),
    .tp_dealloc = (destructor)DL_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "A driver node's compiled tick loop over the wiring harness (see _driver_loop.c).",
    .tp_methods = DL_methods,
    .tp_getset = DL_getset,
    .tp_init = (initproc)DL_init,
    .tp_new = PyType_GenericNew,
};

int sdfc_loop_register(PyObject *m) {
    if (PyType_Ready(&DriverLoopType) < 0) return -1;
    Py_INCREF(&DriverLoopType);
    if (PyModule_AddObject(m, "DriverLoop", (PyObject *)&DriverLoopType) < 0) {
        Py_DECREF(&DriverLoopType);
        return -1;
    }
    if (PyModule_AddIntConstant(m, "ROW_FIXED", ROW_FIXED) < 0 ||
        PyModule_AddIntConstant(m, "ROW_PER_JOINT", ROW_PER_JOINT) < 0 ||
        PyModule_AddIntConstant(m, "ROW_POST", ROW_POST) < 0 ||
        PyModule_AddIntConstant(m, "ROW_HOMED", ROW_HOMED) < 0 ||
        PyModule_AddIntConstant(m, "ROW_REALTIME", ROW_REALTIME) < 0)
        return -1;
    return 0;
}
