/*
 * test_oracle.cpp — the independent Eigen oracle (nav7_oracle.hpp) on its
 * own (closed forms, Van Loan, RTS properties, the no-malloc guard) and
 * against the C core (lib/aidnav.h) on a 1250 s simulated mission of
 * ~12 500 filter steps (mission_sim.hpp).
 *
 * Output: one line per test, failures with the quantity, step and size,
 * and the final "passed N failed M" that tests/run_suite.sh counts.
 * Built with -DEIGEN_RUNTIME_NO_MALLOC and without NDEBUG (the guard is an
 * assert); the oracle's processing and smoothing run with
 * Eigen::internal::set_is_malloc_allowed(false).
 */
#ifndef EIGEN_RUNTIME_NO_MALLOC
#error "build with -DEIGEN_RUNTIME_NO_MALLOC: the oracle must run under Eigen's malloc guard"
#endif
#ifdef NDEBUG
#error "the Eigen malloc guard is an assert: do not build this test with NDEBUG"
#endif

#include <sys/types.h>
#include <sys/wait.h>
#include <fcntl.h>
#include <unistd.h>

#include <cinttypes>
#include <cmath>
#include <csignal>
#include <cstdarg>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Dense>
#include <unsupported/Eigen/MatrixFunctions>

#include "nav7_oracle.hpp"
#include "mission_sim.hpp"
#include "aidnav.h"
#include "aidnav_store_mem.h"

using namespace nav7o;

/* ---- a small counting harness --------------------------------------- */
static int g_passed = 0, g_failed = 0;
static bool g_ok = true;
static void fail(const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    std::printf("    FAIL: ");
    std::vprintf(fmt, ap);
    std::printf("\n");
    va_end(ap);
    g_ok = false;
}
#define EXPECT(cond, ...) do { if (!(cond)) fail(__VA_ARGS__); } while (0)
static void run(const char *name, void (*fn)()) {
    g_ok = true;
    std::printf("[ RUN  ] %s\n", name);
    std::fflush(stdout);
    fn();
    std::printf("[ %s ] %s\n", g_ok ? " OK " : "FAIL", name);
    if (g_ok) ++g_passed; else ++g_failed;
}

static const double kPi = 3.14159265358979323846;
static const double kDeg = kPi / 180.0;

/* RAII: Eigen heap allocation forbidden in this scope. */
struct NoMalloc {
    NoMalloc() { Eigen::internal::set_is_malloc_allowed(false); }
    ~NoMalloc() { Eigen::internal::set_is_malloc_allowed(true); }
};

/* The configuration of the mission: the defaults with declination and
 * lever arms, so that those paths are exercised. */
static aidnav_config_t mission_config(bool from_core) {
    aidnav_config_t c;
    if (from_core) aidnav_config_default(&c); else default_config(&c);
    mission::Params P;
    c.declination = P.declination;
    for (int i = 0; i < 3; ++i) {
        c.lever_dvl[i] = P.lever_dvl[i];
        c.lever_transponder[i] = P.lever_tp[i];
    }
    return c;
}

/* ---- 1. the malloc guard is live ------------------------------------ */
/* Runs fn in a child process (stderr silenced) and returns its wait status. */
static int in_child(void (*fn)()) {
    std::fflush(stdout);
    const pid_t pid = fork();
    if (pid == 0) {
        const int fd = open("/dev/null", O_WRONLY);
        if (fd >= 0) dup2(fd, 2);
        fn();
        _exit(0);
    }
    int status = 0;
    waitpid(pid, &status, 0);
    return status;
}
static void child_dynamic_forbidden() {
    NoMalloc guard;
    Eigen::MatrixXd m(5, 5);          /* must assert in Eigen's allocator */
    m.setIdentity();
    std::printf("%g", m(0, 0));
}
static void child_dynamic_allowed() {
    Eigen::MatrixXd m(5, 5);
    m.setIdentity();
    if (m(0, 0) != 1.0) _exit(3);
}
static void child_fixed_forbidden() {
    NoMalloc guard;
    aidnav_config_t c;
    default_config(&c);
    Oracle o(c, 16);                  /* reserve happens here, outside Eigen */
    const Mat7 A = Mat7::Random();
    const Mat7 B = A * A.transpose() + Mat7::Identity();
    const Eigen::LLT<Mat7> llt(B);
    const Mat7 X = llt.solve(A);
    if (!X.allFinite()) _exit(3);
}
static void test_malloc_guard_is_live() {
    int st = in_child(child_dynamic_forbidden);
    EXPECT(WIFSIGNALED(st) && WTERMSIG(st) == SIGABRT,
           "a dynamic Eigen matrix under set_is_malloc_allowed(false) did not abort (status %d)", st);
    st = in_child(child_dynamic_allowed);
    EXPECT(WIFEXITED(st) && WEXITSTATUS(st) == 0, "dynamic matrix with malloc allowed failed (%d)", st);
    st = in_child(child_fixed_forbidden);
    EXPECT(WIFEXITED(st) && WEXITSTATUS(st) == 0,
           "fixed-size 7x7 products/LLT under the guard failed (status %d)", st);
}

/* ---- 2. g(x) --------------------------------------------------------- */
/* g(x) = int_0^x (1 - e^-s)^2 ds; composite Simpson with expm1 (no cancellation). */
static double g_quadrature(double x) {
    const int n = 2000;
    const double h = x / n;
    auto f = [](double s) { const double e = -std::expm1(-s); return e * e; };
    double sum = f(0) + f(x);
    for (int i = 1; i < n; ++i) sum += (i % 2 ? 4.0 : 2.0) * f(i * h);
    return sum * h / 3.0;
}
static void test_g_series_and_closed_form_agree_with_quadrature() {
    const double xs[] = {1e-7, 1e-4, 2.7778e-5, 8.3333e-5, 1e-3, 0.02, 0.0999999, 0.1, 0.1000001, 0.5, 2.0, 10.0};
    for (double x : xs) {
        const double g = g_fn(x), q = g_quadrature(x);
        EXPECT(std::fabs(g - q) <= 1e-11 * q, "g(%g) = %.17g, quadrature %.17g (rel %.2e)", x, g, q,
               std::fabs(g - q) / q);
    }
    /* leading terms x^3/3 - x^4/4 + 7 x^5/60 */
    const double x = 1e-6;
    const double lead = x * x * x / 3 - x * x * x * x / 4 + 7 * std::pow(x, 5) / 60;
    EXPECT(std::fabs(g_fn(x) - lead) <= 1e-15 * lead, "g(1e-6) = %.17g vs series %.17g", g_fn(x), lead);
    /* the two branches meet at 0.1 */
    const double lo = g_fn(std::nextafter(0.1, 0.0)), hi = g_fn(0.1);
    /* the closed form cancels there: 2^-52 * 1.5 / g(0.1) = 1.1e-12 */
    EXPECT(std::fabs(hi - lo) <= 2e-12 * hi, "g jumps at 0.1: %.17g vs %.17g (rel %.2e)", lo, hi,
           std::fabs(hi - lo) / hi);
}

/* ---- 3. closed-form F, Q against a numerical Van Loan expm ----------- */
/* Van Loan (1978): M = [[-A, Qc], [0, A']] dt, expm(M) = [[., G12], [0, G22]],
 * F = G22', Q = F G12.  Done in scaled coordinates x = D x~ (D = typical
 * sizes) so that expm's absolute accuracy is relative for every entry. */
static void van_loan(const aidnav_config_t &c, double dt, double vN, double vE, double tnl,
                     Transition *tr) {
    Mat7 A, Qc;
    continuous_model(c, dt, vN, vE, tnl, &A, &Qc);
    const nav7_params_t &m = c.model;
    Vec7 d;
    d << 1.0, 1.0, m.compass_colored_sigma, m.gyro_colored_sigma, m.compass_colored_sigma,
        m.fix_colored_sigma, m.fix_colored_sigma;
    const Mat7 D = d.asDiagonal(), Di = d.cwiseInverse().asDiagonal();
    const Mat7 As = Di * A * D, Qs = Di * Qc * Di;
    Eigen::Matrix<double, 14, 14> M = Eigen::Matrix<double, 14, 14>::Zero();
    M.topLeftCorner<7, 7>() = -As * dt;
    M.topRightCorner<7, 7>() = Qs * dt;
    M.bottomRightCorner<7, 7>() = As.transpose() * dt;
    const Eigen::Matrix<double, 14, 14> E = M.exp();
    const Mat7 Fs = E.bottomRightCorner<7, 7>().transpose();
    const Mat7 Qd = Fs * E.topRightCorner<7, 7>();
    tr->F = D * Fs * Di;
    tr->Q = D * Qd * D;
}
static void test_transition_closed_form_matches_van_loan() {
    aidnav_config_t c;
    default_config(&c);
    struct Case { double dt, vN, vE, tnl; } cases[] = {
        {0.1, 1.2, -1.6, 0.0}, {0.1, 0.0, 2.0, 0.05}, {0.02, 0.3, 0.1, 0.0},
        {1.0, 2.0, 0.3, 1.0},  {37.5, -1.1, 1.9, 10.0}, {1000.0, 1.5, 1.5, 0.0}};
    for (const Case &k : cases) {
        Transition cf, vl;
        transition_closed_form(c, k.dt, k.vN, k.vE, k.tnl, &cf);
        van_loan(c, k.dt, k.vN, k.vE, k.tnl, &vl);
        double worstF = 0, worstQ = 0;
        for (int i = 0; i < 7; ++i)
            for (int j = 0; j < 7; ++j) {
                /* F: relative to its column scale; Q: to sqrt(Q_ii Q_jj) */
                const double fs = std::max(1.0, std::fabs(cf.F(i, j)));
                worstF = std::max(worstF, std::fabs(cf.F(i, j) - vl.F(i, j)) / fs);
                const double qs = std::sqrt(cf.Q(i, i) * cf.Q(j, j));
                if (qs > 0) worstQ = std::max(worstQ, std::fabs(cf.Q(i, j) - vl.Q(i, j)) / qs);
                else EXPECT(cf.Q(i, j) == 0.0, "Q(%d,%d) not zero", i, j);
            }
        std::printf("    dt %-7g v (%g, %g) nolock %-5g: max |F - F_vl| %.1e, max |Q - Q_vl|/sqrt(QiiQjj) %.1e\n",
                    k.dt, k.vN, k.vE, k.tnl, worstF, worstQ);
        EXPECT(worstF <= 1e-12, "F differs from Van Loan by %.2e at dt %g", worstF, k.dt);
        EXPECT(worstQ <= 1e-9, "Q differs from Van Loan by %.2e at dt %g", worstQ, k.dt);
        /* Q symmetric positive semi-definite */
        EXPECT((cf.Q - cf.Q.transpose()).norm() == 0.0, "Q not symmetric");
        Eigen::SelfAdjointEigenSolver<Mat7> es(cf.Q);
        EXPECT(es.eigenvalues().minCoeff() >= -1e-12 * es.eigenvalues().maxCoeff(), "Q not PSD");
    }
}

/* ---- 4. initialisation and the first step, by hand -------------------- */
static void test_initialisation_matches_model_section_4() {
    aidnav_config_t c;
    default_config(&c);
    c.lever_transponder[0] = 2.0;            /* 2 m forward */
    Oracle o(c, 8);
    NoMalloc guard;
    aidnav_attitude_in_t a = {1000000, 0.0, 0.0, {0, 0, 0}};
    aidnav_heading_in_t h = {1000000, 90.0 * kDeg};
    aidnav_fix_in_t f = {1000000, 60.0 * kDeg, 5.0 * kDeg, 100.0, 0.0, 0.0, 0.0};
    FixResult r;
    EXPECT(o.fix(f, &r) == OR_OK && !r.used_for_init && !o.initialised(),
           "a fix before heading and attitude must not initialise");
    EXPECT(o.attitude(a) == OR_OK && o.heading(h) == OR_OK, "samples refused");
    f.utime = 1100000;
    EXPECT(o.fix(f, &r) == OR_OK && r.used_for_init && o.initialised(), "no initialisation");
    const Solution s = o.solution(0);
    /* transponder 2 m forward, heading east: reference point 2 m west of it */
    EXPECT(std::fabs(s.north) < 1e-12 && std::fabs(s.east + 2.0) < 1e-12,
           "p_fix with lever arm: %g %g (expected 0, -2)", s.north, s.east);
    EXPECT(std::fabs(s.heading - 90.0 * kDeg) < 1e-15, "heading %g", s.heading);
    const double sw = std::sqrt(1.0 + (0.006 * 100.0) * (0.006 * 100.0));  /* slant from depth */
    EXPECT(std::fabs(r.sigma[0] - sw) < 1e-15 && std::fabs(r.sigma[1] - sw) < 1e-15, "sigma %g", r.sigma[0]);
    const Mat7 &P = o.P(0);
    const double sfc2 = 1.5 * 1.5, scc2 = std::pow(2.0 * kDeg, 2), scw2 = std::pow(1.0 * kDeg, 2);
    Mat7 E = Mat7::Zero();
    E(DPN, DPN) = E(DPE, DPE) = sfc2 + sw * sw;
    E(DPN, CN) = E(CN, DPN) = E(DPE, CE) = E(CE, DPE) = E(CN, CN) = E(CE, CE) = sfc2;
    E(DPSI, DPSI) = scc2 + scw2;
    E(DPSI, CPSI) = E(CPSI, DPSI) = E(CPSI, CPSI) = scc2;
    E(BG, BG) = std::pow(10.0 * kDeg / 3600.0, 2);
    EXPECT((P - E).cwiseAbs().maxCoeff() <= 1e-15 * E.cwiseAbs().maxCoeff(), "P0 differs from MODEL §4");
    /* one heading step 0.1 s later, vehicle at rest: x_p = 0, P_p = F P0 F' + Q,
     * then the scalar update with h = [0 0 -1 0 1 0 0], r = sigma_cw^2 */
    h.utime = 1200000;
    h.heading = 91.0 * kDeg;
    EXPECT(o.heading(h) == OR_OK && o.steps() == 2, "heading step");
    Transition tr;
    transition_closed_form(c, 0.1, 0.0, 0.0, 0.1, &tr);   /* no DVL yet: no lock */
    Mat7 Pp = tr.F * E * tr.F.transpose() + tr.Q;
    Vec7 hv = Vec7::Zero();
    hv(DPSI) = -1;
    hv(CPSI) = 1;
    const double S = hv.dot(Pp * hv) + scw2;
    const Vec7 K = Pp * hv / S;
    /* psi_g ran 0.1 s at psi_dot = Omega_e sin(60 deg): the gyro reads zero,
     * so the vehicle turns against the earth rate (MODEL §3) */
    const double nu = 1.0 * kDeg - 7.292115e-5 * std::sin(60.0 * kDeg) * 0.1;
    const Vec7 x1 = K * nu;
    const Mat7 P1 = Pp - K * S * K.transpose();            /* the textbook (non-Joseph) form */
    EXPECT((o.x(1) - x1).cwiseAbs().maxCoeff() <= 1e-15, "x after the heading update differs");
    EXPECT((o.P(1) - P1).cwiseAbs().maxCoeff() <= 1e-12 * P1.cwiseAbs().maxCoeff(),
           "P after the heading update differs by %.2e", (o.P(1) - P1).cwiseAbs().maxCoeff());
    EXPECT(o.solution(1).flags & AIDNAV_F_NO_BOTTOM_LOCK, "no DVL yet must count as no bottom lock");
}

static void test_time_going_backwards_is_refused_and_changes_nothing() {
    aidnav_config_t c;
    default_config(&c);
    Oracle o(c, 8);
    NoMalloc guard;
    aidnav_attitude_in_t a = {1000000, 0.01, 0.02, {0, 0, 0.01}};
    aidnav_heading_in_t h = {1000000, 10.0 * kDeg};
    aidnav_fix_in_t f = {1000000, 60.0 * kDeg, 5.0 * kDeg, 0.0, 120.0, 0.0, 0.0};
    o.attitude(a);
    o.heading(h);
    o.fix(f, nullptr);
    h.utime = 1100000;
    o.heading(h);
    const Solution before = o.solution(1);
    h.utime = 1099999;
    EXPECT(o.heading(h) == OR_E_TIME, "time going backwards accepted");
    EXPECT(o.steps() == 2, "a step was added");
    const Solution after = o.solution(1);
    EXPECT(std::memcmp(&before, &after, sizeof before) == 0, "state changed by a refused sample");
}

/* ---- 5. the mission through the oracle alone ------------------------- */
/* filt, smooth: one solution per output epoch (distinct step time, §5a);
 * Pf, Ps, infl: per record (filter steps and inflation records). */
struct OracleRun {
    std::vector<Solution> filt, smooth;
    std::vector<FixResult> fixes;
    std::vector<int64_t> fix_utime;
    std::vector<Mat7> Pf, Ps;
    std::vector<uint32_t> infl;
    /* per epoch: it holds an inflation record; the flags of its last
     * record alone (filtered) */
    std::vector<char> infl_epoch;
    std::vector<uint32_t> last_flags;
    std::size_t records = 0, gaps = 0, recoveries = 0;
    Status status = OR_OK;
};

/* The missions compared: the fault-free one (it has a 40 m outlier and a
 * burst of 7 bad fixes, so two gate recoveries already), one with a fix
 * step (every fix from 600 s on 30 m north: the gate rejects, recovers,
 * and the smoother must put the jump at the recovery) and one with a
 * logger outage of 300 s (560-860 s, the turn at 450-480 s before it, no
 * sample of any sensor: a data-gap inflation record and no bottom lock
 * through it). */
enum MissionId { M_NORMAL = 0, M_FIXSTEP = 1, M_GAP = 2, M_COUNT = 3 };
static const char *const kMissionName[M_COUNT] = {"normal", "fix step", "gap"};
static mission::Params mission_params(int id) {
    mission::Params P;
    if (id == M_FIXSTEP) {
        P.jump_time = 600.0;
        P.jump_north = 30.0;
    } else if (id == M_GAP) {
        P.gap_start = 560.0;
        P.gap_len = 300.0;
    }
    return P;
}

static const std::vector<mission::Event> &the_mission(int id = M_NORMAL) {
    static std::vector<mission::Event> ev[M_COUNT];
    static bool done[M_COUNT] = {false, false, false};
    if (!done[id]) {
        ev[id] = mission::generate(mission_params(id));
        done[id] = true;
    }
    return ev[id];
}

static void run_oracle(const aidnav_config_t &c, const std::vector<mission::Event> &ev,
                       Oracle::Options opt, OracleRun *out) {
    const std::size_t cap = 20000;
    Oracle o(c, cap, opt);
    out->filt.assign(cap, Solution());
    out->smooth.assign(cap, Solution());
    out->Pf.resize(cap);
    out->Ps.resize(cap);
    out->infl.assign(cap, 0);
    out->infl_epoch.assign(cap, 0);
    out->last_flags.assign(cap, 0);
    out->fixes.reserve(ev.size());
    out->fix_utime.reserve(ev.size());
    std::size_t ne = 0, nr = 0;
    {
        NoMalloc guard;   /* everything Eigen does from here on is fixed-size */
        for (const mission::Event &e : ev) {
            Status st = OR_OK;
            switch (e.kind) {
            case mission::ATTITUDE: st = o.attitude(e.att); break;
            case mission::HEADING: st = o.heading(e.head); break;
            case mission::DVL: st = o.dvl(e.dvl); break;
            case mission::DEPTH: st = o.depth(e.depth); break;
            case mission::FIX: {
                FixResult r;
                st = o.fix(e.fix, &r);
                out->fixes.push_back(r);
                out->fix_utime.push_back(e.utime);
                break;
            }
            }
            if (st != OR_OK) {
                out->status = st;
                return;
            }
        }
        /* filtered: no record changes once a later one exists */
        ne = o.epochs();
        nr = o.steps();
        for (std::size_t i = 0; i < ne; ++i) {
            out->filt[i] = o.epoch(i);
            const std::size_t last = o.epoch_record(i);
            out->infl_epoch[i] = o.inflation(last) != 0;
            out->last_flags[i] = o.solution(last).flags;
        }
        for (std::size_t k = 0; k < nr; ++k) {
            out->Pf[k] = o.P(k);
            out->infl[k] = o.inflation(k);
        }
        out->status = o.smooth();
        for (std::size_t i = 0; i < ne; ++i) out->smooth[i] = o.epoch(i);
        for (std::size_t k = 0; k < nr; ++k) out->Ps[k] = o.P(k);
    }
    out->filt.resize(ne);
    out->smooth.resize(ne);
    out->Pf.resize(nr);
    out->Ps.resize(nr);
    out->infl.resize(nr);
    out->infl_epoch.resize(ne);
    out->last_flags.resize(ne);
    out->records = nr;
    out->gaps = o.gaps();
    out->recoveries = o.recoveries();
}

static const OracleRun &oracle_mission(int id = M_NORMAL) {
    static OracleRun r[M_COUNT];
    static bool done[M_COUNT] = {false, false, false};
    if (!done[id]) {
        run_oracle(mission_config(false), the_mission(id), Oracle::Options(), &r[id]);
        done[id] = true;
    }
    return r[id];
}

/* The oracle in the C core's own float32-increment form (MODEL.md §5: the
 * increments rounded to float, the residue carried into the next step). */
static const OracleRun &oracle_mission_f32(int id) {
    static OracleRun r[M_COUNT];
    static bool done[M_COUNT] = {false, false, false};
    if (!done[id]) {
        Oracle::Options opt;
        opt.float_increments = true;
        run_oracle(mission_config(false), the_mission(id), opt, &r[id]);
        done[id] = true;
    }
    return r[id];
}

static void test_oracle_runs_the_mission_with_more_than_10000_steps() {
    const OracleRun &r = oracle_mission();
    EXPECT(r.status == OR_OK, "oracle status %d", r.status);
    std::size_t prop = 0, rej = 0, rec = 0, nolock = 0, shared = 0;
    for (const Solution &s : r.filt) {
        prop += (s.flags & AIDNAV_F_PROPAGATE_ONLY) != 0;
        rej += (s.flags & AIDNAV_F_FIX_REJECTED) != 0;
        rec += (s.flags & AIDNAV_F_RECOVERY) != 0;
        nolock += (s.flags & AIDNAV_F_NO_BOTTOM_LOCK) != 0;
        shared += (s.flags & AIDNAV_F_HEADING_USED) && (s.flags & AIDNAV_F_FIX_USED);
    }
    std::printf("    %zu steps: %zu propagate-only, %zu with a rejected fix, %zu recoveries, "
                "%zu without bottom lock, %zu heading+fix\n",
                r.filt.size(), prop, rej, rec, nolock, shared);
    EXPECT(r.filt.size() >= 10000, "only %zu steps", r.filt.size());
    EXPECT(prop >= 3, "the compass gap gave %zu propagate-only steps", prop);
    EXPECT(rec >= 1 && rej >= 6, "the bad-fix burst gave %zu rejections, %zu recoveries", rej, rec);
    EXPECT(nolock >= 200, "only %zu no-lock steps", nolock);
}

static void test_gate_rejects_the_outlier_and_recovers_from_the_burst() {
    const OracleRun &r = oracle_mission();
    const std::vector<mission::Event> &ev = the_mission();
    std::size_t fi = 0, good_rejected = 0, good = 0;
    for (const mission::Event &e : ev) {
        if (e.kind != mission::FIX) continue;
        const FixResult &f = r.fixes[fi++];
        if (f.used_for_init) continue;
        if (e.utime == 500000000) EXPECT(!f.accepted, "the 40 m outlier at 500 s was accepted (NIS %g)", f.nis);
        if (e.utime >= 900000000 && e.utime <= 904000000)
            EXPECT(!f.accepted, "bad fix at %" PRId64 " us accepted (NIS %g)", e.utime, f.nis);
        if (e.utime == 905000000) EXPECT(f.recovery, "no recovery at the 6th bad fix (NIS %g)", f.nis);
        if (!e.bad_fix && (e.utime < 906000000 || e.utime > 920000000)) {
            ++good;
            good_rejected += !f.accepted;
        }
    }
    std::printf("    %zu good fixes outside the burst, %zu rejected\n", good, good_rejected);
    EXPECT(good_rejected <= 5, "%zu good fixes rejected", good_rejected);
}

static void smoothed_variance_never_exceeds_filtered_and_last_steps_agree(int id) {
    const OracleRun &r = oracle_mission(id);
    const std::size_t n = r.records;
    double worst = -1;
    std::size_t worst_k = 0;
    int worst_i = 0;
    for (std::size_t k = 0; k < n; ++k)
        for (int i = 0; i < 7; ++i) {
            const double d = (r.Ps[k](i, i) - r.Pf[k](i, i)) / r.Pf[k](i, i);
            if (d > worst) { worst = d; worst_k = k; worst_i = i; }
        }
    EXPECT(worst <= 1e-9, "smoothed variance of state %d exceeds the filtered one at step %zu by %.2e (relative)",
           worst_i, worst_k, worst);
    EXPECT(std::memcmp(&r.Ps[n - 1], &r.Pf[n - 1], sizeof(Mat7)) == 0, "last smoothed P != last filtered P");
    const Solution &a = r.filt.back(), &b = r.smooth.back();
    EXPECT(a.north == b.north && a.east == b.east && a.heading == b.heading &&
           a.compass_error == b.compass_error, "last smoothed estimate != last filtered");
    /* smoothed covariances stay symmetric positive definite */
    std::size_t bad = 0;
    for (std::size_t k = 0; k < n; ++k) bad += Eigen::LLT<Mat7>(r.Ps[k]).info() != Eigen::Success;
    EXPECT(bad == 0, "%zu smoothed covariances not positive definite", bad);
}
static void test_smoothed_variance_never_exceeds_filtered_and_last_steps_agree() {
    for (int id = 0; id < M_COUNT; ++id) smoothed_variance_never_exceeds_filtered_and_last_steps_agree(id);
}

static void test_smoother_beats_filter_against_truth() {
    const OracleRun &r = oracle_mission();
    const std::vector<mission::Event> &ev = the_mission();
    /* truth at the step times: the step times are heading/fix/MRU/DVL stamps */
    std::size_t k = 0, n = 0, in1f = 0, in1s = 0;
    double ef = 0, es = 0, hf = 0, hs = 0;
    /* the filter's origin is the first fix (its lat/lon, error included):
     * its place in the truth's local frame */
    const mission::Params P;
    double RM0, RN0, offN = 0, offE = 0;
    mission::radii(P.lat0, &RM0, &RN0);
    for (const mission::Event &e : ev)
        if (e.kind == mission::FIX) {
            offN = (e.fix.latitude - P.lat0) * RM0;
            offE = (e.fix.longitude - P.lon0) * RN0 * std::cos(P.lat0);
            break;
        }
    for (const mission::Event &e : ev) {
        if (k >= r.filt.size()) break;
        if (e.utime != r.filt[k].utime) continue;
        const Solution &f = r.filt[k], &s = r.smooth[k];
        const double dNf = f.north + offN - e.true_north, dEf = f.east + offE - e.true_east;
        const double dNs = s.north + offN - e.true_north, dEs = s.east + offE - e.true_east;
        ef += dNf * dNf + dEf * dEf;
        es += dNs * dNs + dEs * dEs;
        const double dhf = wrap_pi(f.heading - e.true_heading), dhs = wrap_pi(s.heading - e.true_heading);
        hf += dhf * dhf;
        hs += dhs * dhs;
        in1f += std::fabs(dhf) < f.sigma_heading;
        in1s += std::fabs(dhs) < s.sigma_heading;
        ++n;
        ++k;
        while (k < r.filt.size() && r.filt[k].utime == e.utime) ++k;
    }
    ef = std::sqrt(ef / n);
    es = std::sqrt(es / n);
    hf = std::sqrt(hf / n) / kDeg;
    hs = std::sqrt(hs / n) / kDeg;
    std::printf("    %zu steps vs truth: horizontal RMS filtered %.3f m, smoothed %.3f m; heading RMS "
                "filtered %.3f deg, smoothed %.3f deg; |heading err| < 1 sigma: %.0f%% / %.0f%%\n",
                n, ef, es, hf, hs, 100.0 * in1f / n, 100.0 * in1s / n);
    EXPECT(n > 10000, "only %zu steps matched the truth", n);
    EXPECT(es < ef, "smoothed position RMS %.3f not below filtered %.3f", es, ef);
    EXPECT(hs < hf, "smoothed heading RMS %.3f not below filtered %.3f", hs, hf);
    EXPECT(hs < 1.0, "smoothed heading RMS %.3f deg (compass alone is ~2.2 deg)", hs);
}

/* ---- 5a. inflation records by hand (MODEL.md §5a), both cores ---------- */
/* The vehicle at rest at 60 deg N, heading north, the gyro reading the
 * earth rate; the samples at t go to both cores. */
struct RestPair {
    aidnav_config_t cfg;
    Oracle o;
    aidnav_t *nav;
    std::vector<uint8_t> buf;
    aidnav_mem_t mem;
    lkf_storage_t st;
    explicit RestPair(const aidnav_config_t &c) : cfg(c), o(c, 64), buf(64 * AIDNAV_RECORD_SIZE) {
        static aidnav_t navs[4];
        static int next = 0;
        nav = &navs[next++ % 4];
        aidnav_mem_init(&mem, buf.data(), buf.size());
        st = aidnav_mem_storage(&mem);
        init_status = aidnav_init(nav, &cfg, &st);
    }
    aidnav_status_t init_status;
    const double L = 60.0 * kDeg;
    aidnav_attitude_in_t att(int64_t t) const {
        const double Om = 7.292115e-5;
        return aidnav_attitude_in_t{t, 0.0, 0.0, {Om * std::cos(L), 0.0, -Om * std::sin(L)}};
    }
    /* both statuses: oracle, C */
    std::pair<Status, aidnav_status_t> attitude(int64_t t) {
        const aidnav_attitude_in_t a = att(t);
        return {o.attitude(a), aidnav_attitude(nav, &a)};
    }
    std::pair<Status, aidnav_status_t> heading(int64_t t, double psi = 0.0) {
        const aidnav_heading_in_t h = {t, psi};
        return {o.heading(h), aidnav_heading(nav, &h)};
    }
    std::pair<Status, aidnav_status_t> dvl(int64_t t) {
        const aidnav_dvl_in_t d = {t, {0.0, 0.0, 0.0}, 1};
        return {o.dvl(d), aidnav_dvl(nav, &d)};
    }
    std::pair<Status, aidnav_status_t> fix(int64_t t) {
        const aidnav_fix_in_t f = {t, L, 5.0 * kDeg, 0.0, 100.0, 0.0, 0.0};
        aidnav_fix_result_t r;
        return {o.fix(f, nullptr), aidnav_fix(nav, &f, &r)};
    }
    /* initialised at 1.0 s (DVL sample, bottom-locked, at rest), one
     * heading step at 1.1 s */
    bool start() {
        const std::pair<Status, aidnav_status_t> s[] = {attitude(1000000), heading(1000000), dvl(1000000),
                                                        fix(1000000), heading(1100000)};
        bool ok = true;
        for (const auto &x : s) {
            if (x.first != OR_OK || (x.second != AIDNAV_OK && x.second != AIDNAV_E_NOT_INIT)) ok = false;
            if (!ok) std::printf("    start: oracle %d, C %s\n", x.first, aidnav_status_str(x.second));
        }
        return ok && o.initialised() && nav->initialised;
    }
};

static void test_gap_is_an_inflation_record_and_counts_as_no_lock_whole() {
    aidnav_config_t c;
    aidnav_config_default(&c);   /* the C core needs its timeouts */
    RestPair r(c);
    EXPECT(r.init_status == AIDNAV_OK && r.start(), "start");
    /* nothing for 30 s (> gap_min 10 s), then a heading at 31.1 s */
    EXPECT(r.heading(31100000, 0.01) == std::make_pair(OR_OK, AIDNAV_OK), "heading after the gap refused");
    Oracle &o = r.o;
    EXPECT(o.steps() == 4 && o.epochs() == 3, "oracle: %zu records, %zu epochs (4, 3 expected)", o.steps(), o.epochs());
    EXPECT(aidnav_record_count(r.nav) == 4 && aidnav_epoch_count(r.nav) == 3, "C core: %llu records, %llu epochs",
           (unsigned long long)aidnav_record_count(r.nav), (unsigned long long)aidnav_epoch_count(r.nav));
    EXPECT(aidnav_counters(r.nav)->gaps == 1 && o.gaps() == 1, "gaps: C %llu, oracle %zu",
           (unsigned long long)aidnav_counters(r.nav)->gaps, o.gaps());
    if (o.steps() != 4) return;
    EXPECT(o.inflation(2) == 0 && o.inflation(3) == INFL_GAP, "record 3 is not the gap's inflation record");
    /* §5a: a_N = a_E = (1 m/s * 30 s)^2, a_psi = (0.5 deg/s * 30 s)^2, float32 */
    const double g = 30.0, aN = static_cast<float>(g * g), ap = static_cast<float>(std::pow(0.5 * kDeg * g, 2));
    const Vec3 add = o.inflation_added(3);
    EXPECT(add(0) == aN && add(1) == aN && add(2) == ap, "added %.9g %.9g %.9g, expected %.9g %.9g", add(0), add(1),
           add(2), aN, ap);
    /* §2: the 30-s interval ends 30.1 s after the DVL sample: no lock, all of
     * it (judged at its start, 0.1 s after the sample, it would be locked) */
    Transition tr, ex;
    o.transition_into(2, &tr);
    transition_closed_form(c, 30.0, 0.0, 0.0, 30.0, &ex);
    EXPECT((tr.Q - ex.Q).cwiseAbs().maxCoeff() <= 1e-12 * ex.Q.cwiseAbs().maxCoeff(),
           "the step across the gap is not 30 s without bottom lock (Q_NN %.9g, expected %.9g)", tr.Q(0, 0), ex.Q(0, 0));
    o.transition_into(1, &tr);
    transition_closed_form(c, 0.1, 0.0, 0.0, 0.0, &ex);
    EXPECT((tr.Q - ex.Q).cwiseAbs().maxCoeff() <= 1e-12 * ex.Q.cwiseAbs().maxCoeff(), "step 1 not bottom-locked");
    /* the inflation record: P(2) + diag(a), then the heading update in it */
    o.transition_into(3, &tr);
    Mat7 Q = Mat7::Zero();
    Q(DPN, DPN) = Q(DPE, DPE) = aN;
    Q(DPSI, DPSI) = ap;
    EXPECT(tr.F == Mat7::Identity() && tr.Q == Q, "transition into the inflation record is not F = I, Q = diag(a)");
    const Mat7 Pp = o.P(2) + Q;
    Vec7 h = Vec7::Zero();
    h(DPSI) = -1;
    h(CPSI) = 1;
    const double r2 = c.model.compass_white_sigma * c.model.compass_white_sigma;
    const double S = h.dot(Pp * h) + r2;
    const Vec7 K = Pp * h / S;
    const Mat7 P3 = Pp - K * S * K.transpose();
    EXPECT((o.P(3) - P3).cwiseAbs().maxCoeff() <= 1e-12 * P3.cwiseAbs().maxCoeff(), "P of the inflation record differs");
    const Solution e = o.epoch(2);
    EXPECT(e.utime == 31100000 && (e.flags & AIDNAV_F_HEADING_USED) && (e.flags & AIDNAV_F_NO_BOTTOM_LOCK) &&
           !(e.flags & AIDNAV_F_PROPAGATE_ONLY), "epoch 2 flags 0x%x", e.flags);
    aidnav_solution_t cs;
    EXPECT(aidnav_solution(r.nav, &cs) == AIDNAV_OK && std::fabs(cs.sigma_north - e.sigma_north) <= 1e-9 * e.sigma_north &&
           std::fabs(cs.sigma_heading - e.sigma_heading) <= 1e-9 * e.sigma_heading,
           "C sigma north/heading %.12g %.12g, oracle %.12g %.12g", cs.sigma_north, cs.sigma_heading, e.sigma_north,
           e.sigma_heading);
    std::printf("    30-s gap: sigma north %.3f m (C %.3f), heading %.2f deg (C %.2f)\n", e.sigma_north, cs.sigma_north,
                e.sigma_heading / kDeg, cs.sigma_heading / kDeg);
    {
        NoMalloc guard;
        EXPECT(o.smooth() == OR_OK, "smooth");
    }
    EXPECT((o.epoch(2).flags & AIDNAV_F_GAP) && !(o.epoch(1).flags & AIDNAV_F_GAP), "GAP flag on the wrong epoch");
}

static void test_max_gap_and_the_utime_limit_are_refused_without_change() {
    aidnav_config_t c;
    aidnav_config_default(&c);   /* the C core needs its timeouts */
    c.max_gap = 100.0;
    RestPair r(c);
    EXPECT(r.init_status == AIDNAV_OK && r.start(), "start");
    const Solution before = r.o.epoch(r.o.epochs() - 1);
    const std::size_t n = r.o.steps();
    /* 100.000001 s after the previous sample: refused by both */
    EXPECT(r.heading(101100001) == std::make_pair(OR_E_GAP, AIDNAV_E_GAP), "a gap over max_gap was not refused by both");
    EXPECT(r.attitude(101100001) == std::make_pair(OR_E_GAP, AIDNAV_E_GAP), "attitude over max_gap");
    const Solution after = r.o.epoch(r.o.epochs() - 1);
    EXPECT(r.o.steps() == n && std::memcmp(&before, &after, sizeof before) == 0, "the refused sample changed the oracle");
    /* exactly max_gap: accepted, a data gap */
    EXPECT(r.heading(101100000) == std::make_pair(OR_OK, AIDNAV_OK), "a gap of exactly max_gap refused");
    EXPECT(r.o.gaps() == 1 && aidnav_counters(r.nav)->gaps == 1, "not counted as a gap");
    /* |utime| < 2^62 */
    EXPECT(r.heading(kUtimeLimit) == std::make_pair(OR_E_RANGE, AIDNAV_E_RANGE), "utime 2^62 accepted");
    aidnav_config_t d;
    aidnav_config_default(&d);
    RestPair q(d);
    EXPECT(q.attitude(-kUtimeLimit) == std::make_pair(OR_E_RANGE, AIDNAV_E_RANGE), "utime -2^62 accepted");
    EXPECT(q.attitude(INT64_MIN) == std::make_pair(OR_E_RANGE, AIDNAV_E_RANGE), "utime INT64_MIN accepted");
    EXPECT(q.attitude(-kUtimeLimit + 1) == std::make_pair(OR_OK, AIDNAV_OK), "utime -2^62 + 1 refused");
}

/* The point of §5a: a fix step is put at the recovery, not spread over the
 * mission before it.  The oracle's smoothed track before the step (fixes
 * 30 m north from 600 s on) against the fault-free mission's. */
static void test_fix_step_leaves_the_smoothed_track_before_it() {
    const OracleRun &a = oracle_mission(M_NORMAL), &b = oracle_mission(M_FIXSTEP);
    double df = 0, ds = 0, dl = 0;
    std::size_t n = 0;
    for (std::size_t k = 0; k < std::min(a.smooth.size(), b.smooth.size()); ++k) {
        if (a.smooth[k].utime != b.smooth[k].utime) { fail("epoch %zu at different times", k); return; }
        const double t = a.smooth[k].utime * 1e-6;
        if (t >= 600.0) break;
        df = std::max(df, std::hypot(a.filt[k].north - b.filt[k].north, a.filt[k].east - b.filt[k].east));
        const double d = std::hypot(a.smooth[k].north - b.smooth[k].north, a.smooth[k].east - b.smooth[k].east);
        ds = std::max(ds, d);
        if (t >= 500.0) dl = std::max(dl, d);
        ++n;
    }
    std::printf("    30 m fix step at 600 s: %zu epochs before it; filtered track moved %.3g m, smoothed %.3f m "
                "(%.3f m in the last 100 s)\n", n, df, ds, dl);
    EXPECT(n > 5000 && df == 0.0, "the filtered track before the step moved (%.3g m)", df);
    /* measured 0.356 m (1.2 % of the step, largest just before it: the
     * part of the jump the recovery puts into the colored fix error, which
     * the RTS pass carries back over its 600-s time constant).  Without
     * the inflation record (format 1) the whole jump went back through the
     * mission (issue 10: 190-199 m of a 200 m step). */
    EXPECT(ds < 0.6, "the smoothed track before the step moved by %.3f m", ds);
}

/* ---- 6. against the C core ------------------------------------------- */
/* filt, smooth: one solution per output epoch (aidnav_epoch_count). */
struct CoreRun {
    std::vector<aidnav_solution_t> filt, smooth;
    std::vector<aidnav_fix_result_t> fixes;
    uint64_t records = 0, epochs = 0;
    aidnav_counters_t count{};
    aidnav_status_t status = AIDNAV_OK;
    std::string where;
};

static int collect(void *ctx, const aidnav_solution_t *s) {
    static_cast<std::vector<aidnav_solution_t> *>(ctx)->push_back(*s);
    return 0;
}

static void run_core(const aidnav_config_t &c, const std::vector<mission::Event> &ev, CoreRun *out) {
    static aidnav_t nav;
    const std::size_t cap = 20000;
    std::vector<uint8_t> buf(cap * AIDNAV_RECORD_SIZE);
    aidnav_mem_t mem;
    aidnav_mem_init(&mem, buf.data(), buf.size());
    const lkf_storage_t st = aidnav_mem_storage(&mem);
    out->status = aidnav_init(&nav, &c, &st);
    if (out->status != AIDNAV_OK) { out->where = "aidnav_init"; return; }
    out->filt.assign(cap, aidnav_solution_t());
    std::size_t nsteps = 0;
    for (std::size_t i = 0; i < ev.size(); ++i) {
        const mission::Event &e = ev[i];
        aidnav_status_t s = AIDNAV_OK;
        switch (e.kind) {
        case mission::ATTITUDE: s = aidnav_attitude(&nav, &e.att); break;
        case mission::HEADING: s = aidnav_heading(&nav, &e.head); break;
        case mission::DVL: s = aidnav_dvl(&nav, &e.dvl); break;
        case mission::DEPTH: s = aidnav_depth(&nav, &e.depth); break;
        case mission::FIX: {
            aidnav_fix_result_t r;
            std::memset(&r, 0, sizeof r);
            s = aidnav_fix(&nav, &e.fix, &r);
            out->fixes.push_back(r);
            break;
        }
        }
        if (s != AIDNAV_OK && !(s == AIDNAV_E_NOT_INIT && !nav.initialised)) {
            out->status = s;
            char b[96];
            std::snprintf(b, sizeof b, "event %zu (kind %d, utime %" PRId64 ")", i, e.kind, e.utime);
            out->where = b;
            return;
        }
        aidnav_solution_t sol;
        if (aidnav_solution(&nav, &sol) == AIDNAV_OK) {
            /* the pending record: the latest epoch as it stands */
            const uint64_t k = aidnav_epoch_count(&nav) - 1;
            if (aidnav_record_count(&nav) > cap) { out->status = AIDNAV_E_STORAGE; out->where = "capacity"; return; }
            out->filt[k] = sol;
            nsteps = k + 1;
        }
    }
    out->filt.resize(nsteps);
    out->records = aidnav_record_count(&nav);
    out->epochs = aidnav_epoch_count(&nav);
    out->count = *aidnav_counters(&nav);
    out->status = aidnav_finish(&nav);
    if (out->status != AIDNAV_OK) { out->where = "aidnav_finish"; return; }
    out->smooth.reserve(nsteps);
    out->status = aidnav_smooth(&nav, collect, &out->smooth);
    if (out->status != AIDNAV_OK) out->where = "aidnav_smooth";
}

static const CoreRun &core_mission(int id = M_NORMAL) {
    static CoreRun r[M_COUNT];
    static bool done[M_COUNT] = {false, false, false};
    if (!done[id]) {
        run_core(mission_config(true), the_mission(id), &r[id]);
        done[id] = true;
    }
    return r[id];
}

/* The computed quantities sample by sample (aidnav_deadreckon vs the
 * oracle's p_DR, psi_g, v_n), the two run in lockstep.  Tolerances: both
 * integrate the same rectangle rule in double, so only rounding order
 * differs: 1e-9 m in p_DR (~2.5 km, 12 500 steps), 1e-12 m/s in v_n,
 * 1e-11 rad in psi_g. */
static void test_core_dead_reckoning_agrees_with_oracle_at_every_sample() {
    const aidnav_config_t cfg = mission_config(true);
    const std::vector<mission::Event> &ev = the_mission();
    static aidnav_t nav;
    std::vector<uint8_t> buf(20000 * AIDNAV_RECORD_SIZE);
    aidnav_mem_t mem;
    aidnav_mem_init(&mem, buf.data(), buf.size());
    const lkf_storage_t st = aidnav_mem_storage(&mem);
    if (aidnav_init(&nav, &cfg, &st) != AIDNAV_OK) { fail("aidnav_init"); return; }
    Oracle o(cfg, 20000);
    double wp = 0, wv = 0, wpsi = 0;
    std::size_t kp = 0, kv = 0, kpsi = 0, first = SIZE_MAX, compared = 0;
    NoMalloc guard;
    for (std::size_t i = 0; i < ev.size(); ++i) {
        const mission::Event &e = ev[i];
        switch (e.kind) {
        case mission::ATTITUDE: aidnav_attitude(&nav, &e.att); o.attitude(e.att); break;
        case mission::HEADING: aidnav_heading(&nav, &e.head); o.heading(e.head); break;
        case mission::DVL: aidnav_dvl(&nav, &e.dvl); o.dvl(e.dvl); break;
        case mission::DEPTH: aidnav_depth(&nav, &e.depth); o.depth(e.depth); break;
        case mission::FIX: aidnav_fix(&nav, &e.fix, nullptr); o.fix(e.fix, nullptr); break;
        }
        aidnav_deadreckon_t d;
        const aidnav_status_t ds = aidnav_deadreckon(&nav, &d);
        if (ds != AIDNAV_OK || !o.initialised()) {
            EXPECT(!o.initialised() && !nav.initialised, "event %zu: aidnav_deadreckon %s, oracle initialised %d", i,
                   aidnav_status_str(ds), o.initialised());
            continue;
        }
        ++compared;
        const double dp = std::max(std::fabs(d.north - o.p_dr()(0)), std::fabs(d.east - o.p_dr()(1)));
        const double dv = std::max(std::fabs(d.velocity_north - o.v_n()(0)), std::fabs(d.velocity_east - o.v_n()(1)));
        const double dpsi = std::fabs(wrap_pi(d.heading_gyro - o.psi_g()));
        if (dp > wp) { wp = dp; kp = i; }
        if (dv > wv) { wv = dv; kv = i; }
        if (dpsi > wpsi) { wpsi = dpsi; kpsi = i; }
        if (first == SIZE_MAX && (dp > 1e-9 || dv > 1e-12 || dpsi > 1e-11)) {
            first = i;
            std::printf("    first difference at event %zu (kind %d, t %.6f s): p_DR C (%.12f, %.12f) oracle (%.12f, %.12f); "
                        "v_n C (%.12f, %.12f) oracle (%.12f, %.12f); psi_g C %.12f oracle %.12f\n",
                        i, e.kind, e.utime * 1e-6, d.north, d.east, o.p_dr()(0), o.p_dr()(1), d.velocity_north,
                        d.velocity_east, o.v_n()(0), o.v_n()(1), d.heading_gyro, wrap_2pi(o.psi_g()));
        }
    }
    EXPECT(compared + 300 > ev.size(), "only %zu of %zu samples compared", compared, ev.size());
    std::printf("    %zu samples: max |C - oracle|: p_DR %.2e m (event %zu), v_n %.2e m/s (event %zu), psi_g %.2e rad (event %zu)\n",
                compared, wp, kp, wv, kv, wpsi, kpsi);
    EXPECT(wp <= 1e-9, "p_DR differs by %.3e m at event %zu", wp, kp);
    EXPECT(wv <= 1e-12, "v_n differs by %.3e m/s at event %zu", wv, kv);
    EXPECT(wpsi <= 1e-11, "psi_g differs by %.3e rad at event %zu", wpsi, kpsi);
}

/* The C model layer (nav7_transition, estimate form y = J x + offset)
 * against the oracle's closed forms: F_y = J F_x J, Q_y = J Q_x J, u = du. */
static void test_core_nav7_transition_equals_oracle_closed_form() {
    aidnav_config_t c;
    aidnav_config_default(&c);
    nav7_const_t mc;
    nav7_const_init(&mc, &c.model);
    struct Case { double dt, du[3], tnl; } cases[] = {
        {0.1, {0.05, 0.19, 0.001}, 0.0}, {0.094936, {-0.18, 0.02, -0.004}, 0.03},
        {1.02, {1.5, -1.2, 0.01}, 1.02}, {600.0, {700.0, 900.0, 0.5}, 100.0}};
    Vec7 j;
    j << -1, -1, -1, 1, 1, 1, 1;
    const Mat7 J = j.asDiagonal();
    for (const Case &k : cases) {
        lkf_sparse_t F;
        std::memset(&F, 0, sizeof F);
        double Q[LKF_NPACK(NAV7_N)], u[NAV7_N];
        nav7_transition(&mc, nullptr, k.dt, k.du, k.tnl, &F, Q, u);
        Mat7 Fy = Mat7::Zero(), Qy = Mat7::Zero();
        for (int i = 0; i < F.nnz; ++i) Fy(F.row[i], F.col[i]) += F.val[i];
        for (int i = 0, m = 0; i < 7; ++i)
            for (int l = i; l < 7; ++l, ++m) Qy(i, l) = Qy(l, i) = Q[m];
        Transition tr;
        transition_closed_form(c, k.dt, k.du[0] / k.dt, k.du[1] / k.dt, k.tnl, &tr);
        const Mat7 Fx = J * Fy * J, Qx = J * Qy * J;
        double wf = 0, wq = 0;
        for (int i = 0; i < 7; ++i)
            for (int l = 0; l < 7; ++l) {
                wf = std::max(wf, std::fabs(Fx(i, l) - tr.F(i, l)) / std::max(1.0, std::fabs(tr.F(i, l))));
                const double qs = std::sqrt(tr.Q(i, i) * tr.Q(l, l));
                wq = std::max(wq, qs > 0 ? std::fabs(Qx(i, l) - tr.Q(i, l)) / qs : std::fabs(Qx(i, l)));
            }
        EXPECT(wf <= 1e-14, "dt %g: F differs by %.2e", k.dt, wf);
        EXPECT(wq <= 1e-13, "dt %g: Q differs by %.2e", k.dt, wq);
        EXPECT(u[0] == k.du[0] && u[1] == k.du[1] && u[2] == k.du[2] && u[3] == 0 && u[4] == 0 && u[5] == 0 &&
               u[6] == 0, "dt %g: u = (%g %g %g %g ...) is not the DR increment", k.dt, u[0], u[1], u[2], u[3]);
    }
}

/* A propagate-only step from a zero error state: the estimate must be the
 * dead reckoning itself (MODEL §5, §7: p = p_DR - dp, dp = F * 0 = 0),
 * to the float32 rounding of the increment (2.2 m -> 1.2e-7 m). */
static void test_core_propagate_only_step_from_zero_error_is_dead_reckoning() {
    aidnav_config_t c;
    aidnav_config_default(&c);
    static aidnav_t nav;
    std::vector<uint8_t> buf(64 * AIDNAV_RECORD_SIZE);
    aidnav_mem_t mem;
    aidnav_mem_init(&mem, buf.data(), buf.size());
    const lkf_storage_t st = aidnav_mem_storage(&mem);
    EXPECT(aidnav_init(&nav, &c, &st) == AIDNAV_OK, "aidnav_init");
    Oracle o(c, 64);
    const double Om = 7.292115e-5, L = 60.0 * kDeg;
    for (int n = 0; n <= 11; ++n) {
        const int64_t t = 1000000 + n * 100000;
        /* at rest against the earth: the gyro reads the earth rate */
        aidnav_attitude_in_t a = {t, 0.0, 0.0, {Om * std::cos(L), 0.0, -Om * std::sin(L)}};
        aidnav_dvl_in_t d = {t, {2.0, 0.0, 0.0}, 1};
        EXPECT(aidnav_attitude(&nav, &a) == AIDNAV_OK && aidnav_dvl(&nav, &d) == AIDNAV_OK, "samples refused");
        o.attitude(a);
        o.dvl(d);
        if (n == 0) {
            aidnav_heading_in_t h = {t, 0.0};
            aidnav_fix_in_t f = {t, L, 5.0 * kDeg, 0.0, 100.0, 0.0, 0.0};
            EXPECT(aidnav_heading(&nav, &h) == AIDNAV_OK, "heading refused");
            aidnav_fix_result_t r;
            EXPECT(aidnav_fix(&nav, &f, &r) == AIDNAV_OK && r.used_for_init, "no initialisation");
            o.heading(h);
            o.fix(f, nullptr);
        }
    }
    aidnav_solution_t s;
    aidnav_deadreckon_t dr;
    EXPECT(aidnav_solution(&nav, &s) == AIDNAV_OK && aidnav_deadreckon(&nav, &dr) == AIDNAV_OK, "no solution");
    EXPECT(aidnav_record_count(&nav) == 2 && o.steps() == 2, "records: C %llu, oracle %zu (expected 2)",
           (unsigned long long)aidnav_record_count(&nav), o.steps());
    const Solution so = o.solution(o.steps() - 1);
    std::printf("    after one propagate-only step of %.1f s at 2 m/s north: p_DR %.9f m, C estimate %.9f m "
                "(ratio %.9f), oracle %.9f m\n", s.utime * 1e-6 - 1.0, dr.north, s.north, s.north / dr.north, so.north);
    /* MODEL.md §5: from a zero error state the estimate is the DR increment
     * scaled by the second-order compass term 1 - E[c^2]/2, where at the
     * initial covariance E[c^2] = P0[c_psi,c_psi] + sigma_cw^2 = sigma_cc^2 +
     * sigma_cw^2 (c_hat = 0); with second_order = 0 it is p_DR itself. */
    const double e2 = c.model.compass_colored_sigma * c.model.compass_colored_sigma +
                      c.model.compass_white_sigma * c.model.compass_white_sigma;
    const double expect = dr.north * (1.0 - 0.5 * e2);
    EXPECT(std::fabs(so.north - expect) <= 1e-12, "oracle %.12f vs p_DR (1 - E[c^2]/2) %.12f", so.north, expect);
    EXPECT(std::fabs(s.north - expect) <= 1.2e-7,
           "C core estimate %.9f m after a propagate-only step from zero error, expected %.9f m", s.north, expect);
    {
        /* the same without the second-order term: the estimate is p_DR */
        aidnav_config_t c0 = c;
        c0.second_order = 0;
        Oracle o0(c0, 64);
        for (int n = 0; n <= 11; ++n) {
            const int64_t t = 1000000 + n * 100000;
            aidnav_attitude_in_t a = {t, 0.0, 0.0, {Om * std::cos(L), 0.0, -Om * std::sin(L)}};
            aidnav_dvl_in_t d = {t, {2.0, 0.0, 0.0}, 1};
            o0.attitude(a);
            o0.dvl(d);
            if (n == 0) {
                aidnav_heading_in_t h = {t, 0.0};
                aidnav_fix_in_t f = {t, L, 5.0 * kDeg, 0.0, 100.0, 0.0, 0.0};
                o0.heading(h);
                o0.fix(f, nullptr);
            }
        }
        const Solution s0 = o0.solution(o0.steps() - 1);
        EXPECT(std::fabs(s0.north - dr.north) <= 1e-12, "oracle without the term %.12f vs p_DR %.12f", s0.north, dr.north);
    }
}

static void test_oracle_defaults_equal_aidnav_config_default() {
    aidnav_config_t a, b;
    aidnav_config_default(&a);
    default_config(&b);
    const nav7_params_t &m = a.model, &n = b.model;
    struct F { const char *name; double x, y; } f[] = {
        {"fix_colored_sigma", m.fix_colored_sigma, n.fix_colored_sigma},
        {"fix_colored_tau", m.fix_colored_tau, n.fix_colored_tau},
        {"compass_white_sigma", m.compass_white_sigma, n.compass_white_sigma},
        {"compass_interval", m.compass_interval, n.compass_interval},
        {"compass_colored_sigma", m.compass_colored_sigma, n.compass_colored_sigma},
        {"compass_colored_tau", m.compass_colored_tau, n.compass_colored_tau},
        {"rp_white_sigma", m.rp_white_sigma, n.rp_white_sigma},
        {"mru_interval", m.mru_interval, n.mru_interval},
        {"gyro_colored_sigma", m.gyro_colored_sigma, n.gyro_colored_sigma},
        {"gyro_colored_tau", m.gyro_colored_tau, n.gyro_colored_tau},
        {"gyro_arw", m.gyro_arw, n.gyro_arw},
        {"dvl_white_sigma", m.dvl_white_sigma, n.dvl_white_sigma},
        {"dvl_interval", m.dvl_interval, n.dvl_interval},
        {"nolock_q", m.nolock_q, n.nolock_q},
        {"declination", a.declination, b.declination},
        {"fix_white_a", a.fix_white_a, b.fix_white_a},
        {"fix_white_k", a.fix_white_k, b.fix_white_k},
        {"gate_probability", a.gate_probability, b.gate_probability},
        {"gate_reset", double(a.gate_reset), double(b.gate_reset)},
        {"max_step", a.max_step, b.max_step},
        {"dvl_timeout", a.dvl_timeout, b.dvl_timeout},
        {"use_origin", double(a.use_origin), double(b.use_origin)},
    };
    for (const F &x : f)
        EXPECT(std::fabs(x.x - x.y) <= 1e-15 * std::fabs(x.y), "%s: core %.17g, MODEL.md §9 %.17g",
               x.name, x.x, x.y);
    for (int i = 0; i < 3; ++i)
        EXPECT(a.lever_dvl[i] == 0 && a.lever_transponder[i] == 0, "default lever arms not zero");
}

static void core_runs_the_mission(int id) {
    const CoreRun &c = core_mission(id);
    const char *name = kMissionName[id];
    EXPECT(c.status == AIDNAV_OK, "%s: C core: %s at %s", name, aidnav_status_str(c.status), c.where.c_str());
    const OracleRun &o = oracle_mission(id);
    EXPECT(o.status == OR_OK, "%s: oracle status %d", name, o.status);
    std::size_t o_infl = 0;
    for (uint32_t w : o.infl) o_infl += w != 0;
    std::printf("    %-8s C core %" PRIu64 " records, %" PRIu64 " epochs (%" PRIu64 " inflation records, %" PRIu64
                " gaps, %" PRIu64 " recoveries); oracle %zu records, %zu epochs (%zu, %zu, %zu)\n",
                name, c.records, c.epochs, c.count.inflations, c.count.gaps, c.count.gate_recoveries, o.records,
                o.filt.size(), o_infl, o.gaps, o.recoveries);
    EXPECT(c.records == o.records, "%s: C core %" PRIu64 " records, oracle %zu", name, c.records, o.records);
    EXPECT(c.epochs == o.filt.size() && c.filt.size() == o.filt.size(),
           "%s: C core %" PRIu64 " epochs (%zu filtered solutions), oracle %zu", name, c.epochs, c.filt.size(),
           o.filt.size());
    EXPECT(c.records - c.epochs == c.count.inflations, "%s: C records - epochs %" PRIu64 " != inflations %" PRIu64,
           name, c.records - c.epochs, c.count.inflations);
    EXPECT(c.count.inflations == o_infl && c.count.gaps == o.gaps && c.count.gate_recoveries == o.recoveries,
           "%s: inflations/gaps/recoveries C %" PRIu64 "/%" PRIu64 "/%" PRIu64 ", oracle %zu/%zu/%zu", name,
           c.count.inflations, c.count.gaps, c.count.gate_recoveries, o_infl, o.gaps, o.recoveries);
    EXPECT(c.smooth.size() == c.filt.size(), "%s: C core delivered %zu smoothed solutions for %zu epochs", name,
           c.smooth.size(), c.filt.size());
    const std::size_t n = std::min(c.filt.size(), o.filt.size());
    for (std::size_t k = 0; k < n; ++k)
        if (c.filt[k].utime != o.filt[k].utime) {
            fail("%s: epoch %zu: C core at %" PRId64 " us, oracle at %" PRId64 " us (first mismatch)", name, k,
                 c.filt[k].utime, o.filt[k].utime);
            break;
        }
    for (std::size_t k = 0; k < std::min(c.smooth.size(), o.smooth.size()); ++k)
        if (c.smooth[k].utime != o.smooth[k].utime) {
            fail("%s: smoothed epoch %zu at %" PRId64 " us, oracle at %" PRId64 " us", name, k, c.smooth[k].utime,
                 o.smooth[k].utime);
            break;
        }
    for (std::size_t k = 1; k < o.filt.size(); ++k)
        if (!(o.filt[k].utime > o.filt[k - 1].utime)) {
            fail("%s: oracle epochs %zu, %zu not at increasing times", name, k - 1, k);
            break;
        }
}
/* What the fault missions must contain, or their agreement would not cover
 * the inflation records. */
static void test_core_runs_the_missions() {
    for (int id = 0; id < M_COUNT; ++id) core_runs_the_mission(id);
    const OracleRun &s = oracle_mission(M_FIXSTEP), &g = oracle_mission(M_GAP);
    EXPECT(s.recoveries > oracle_mission(M_NORMAL).recoveries && s.gaps == 0,
           "fix step mission: %zu recoveries (normal %zu), %zu gaps", s.recoveries, oracle_mission(M_NORMAL).recoveries,
           s.gaps);
    EXPECT(g.gaps == 1, "gap mission: %zu gaps (1 expected)", g.gaps);
    std::size_t gap_epochs = 0;
    for (const Solution &x : g.smooth) gap_epochs += (x.flags & AIDNAV_F_GAP) != 0;
    EXPECT(gap_epochs == 1, "gap mission: %zu smoothed epochs flagged GAP", gap_epochs);
    for (const Solution &x : g.smooth)
        if (x.utime >= 560000000 && x.utime < 860000000) {
            fail("gap mission: an epoch at %.3f s inside the outage", x.utime * 1e-6);
            break;
        }
}

/*
 * Per-quantity tolerances, C core vs oracle.  The core is compared with the
 * oracle in the core's own float32-increment form (oracle_mission_f32: the
 * increments rounded to float32, the residue carried into the next step,
 * MODEL §5; issue 14).  Against the exact paper form the carry moves the
 * residue of the 300-s gap's step (|dp| ~ 630 m, up to 3e-5 m) into the
 * 0.1-s step after it, and the gap-widened heading update amplifies it to
 * 7.8e-6 m (test_float_increments_effect_is_below_tolerances prints it per
 * mission): above these tolerances, and the core of main before issue 14
 * (GCC 12.2 dropped the carry on x86-64) fails against the float32 form by
 * exactly that much.  Besides, the C core differs by construction in:
 *  (a) (none left from the float32 increments: the oracle has them too);
 *  (b) the estimate form y = J x + offset (p ~ 2.5 km kept in the state:
 *      rounding ~ 2.5e3 * 2^-52 = 5e-13 m per operation);
 *  (c) sequential scalar vs joint 2-row Joseph updates, and a different
 *      summation order (covariances agree to ~1e-13 relative);
 *  (d) the no-lock time of a step is stored as a share in 1/65535 (the
 *      smoother rebuilds Q from it): <= 0.5/65535 * dt * q_nolock =
 *      1.9e-7 m^2 in the two partial steps of each lock change.
 * The same tolerances for the three missions (normal, fix step, gap),
 * filtered and smoothed, per epoch.  Measured against the float32 form
 * (issue 14; largest of the three missions and of filtered/smoothed):
 *   north/east 3.3e-7 m, heading 2.5e-10 rad, sigma_north/east 5.5e-8 rel,
 *   cov_ne 7.0e-9, sigma_heading 1.2e-8 rel, sigma_compass 7.6e-9 rel,
 *   compass error 2.6e-10 rad, gyro error 7.9e-13 rad/s, fix errors
 *   4.3e-8 m; gate: NIS 2.5e-7 rel, innovation 1.8e-7 of max(1 m, |nu|).
 * (Against the exact form the first fix after the gap, |nu| = 32 m,
 * differed by 7.8e-6 m: that was the carried residue above, not the
 * heading update under the gap-widened covariance as first thought.)
 */
struct Tol {
    double pos = 1e-6;          /* m */
    double heading = 1e-8;      /* rad */
    double sigma_rel = 1e-7;    /* relative, sigmas and cov_ne / (sN sE) */
    double compass = 1e-8;      /* rad */
    double gyro = 1e-11;        /* rad/s */
    double fixerr = 1e-6;       /* m */
    double nis_rel = 1e-6;
    double innov_rel = 1e-6;    /* per axis, of max(1 m, |innovation vector|) */
};

struct Worst {
    const char *name;
    double tol, val = 0;
    std::size_t k = 0, first = SIZE_MAX;
    void see(double d, std::size_t step) {
        if (!(d <= val)) { val = d; k = step; }   /* NaN wins */
        if (!(d <= tol) && first == SIZE_MAX) first = step;
    }
};

static void compare(const char *what, const std::vector<aidnav_solution_t> &c,
                    const std::vector<Solution> &o, const Tol &t, uint32_t mask,
                    const OracleRun *last = nullptr) {
    Worst w[] = {{"north (m)", t.pos}, {"east (m)", t.pos}, {"heading (rad)", t.heading},
                 {"sigma_north (rel)", t.sigma_rel}, {"sigma_east (rel)", t.sigma_rel},
                 {"cov_ne/(sN sE)", t.sigma_rel}, {"sigma_heading (rel)", t.sigma_rel},
                 {"sigma_compass (rel)", t.sigma_rel}, {"compass_error (rad)", t.compass},
                 {"gyro_error (rad/s)", t.gyro}, {"fix_error_north (m)", t.fixerr},
                 {"fix_error_east (m)", t.fixerr}};
    std::size_t flag_mismatch = 0, first_flag = 0, n_last = 0, n_union = 0;
    const std::size_t n = std::min(c.size(), o.size());
    for (std::size_t k = 0; k < n; ++k) {
        const aidnav_solution_t &a = c[k];
        const Solution &b = o[k];
        w[0].see(std::fabs(a.north - b.north), k);
        w[1].see(std::fabs(a.east - b.east), k);
        w[2].see(std::fabs(wrap_pi(a.heading - b.heading)), k);
        w[3].see(std::fabs(a.sigma_north - b.sigma_north) / b.sigma_north, k);
        w[4].see(std::fabs(a.sigma_east - b.sigma_east) / b.sigma_east, k);
        w[5].see(std::fabs(a.cov_north_east - b.cov_north_east) / (b.sigma_north * b.sigma_east), k);
        w[6].see(std::fabs(a.sigma_heading - b.sigma_heading) / b.sigma_heading, k);
        w[7].see(std::fabs(a.sigma_compass_error - b.sigma_compass_error) / b.sigma_compass_error, k);
        w[8].see(std::fabs(a.compass_error - b.compass_error), k);
        w[9].see(std::fabs(a.gyro_error - b.gyro_error), k);
        w[10].see(std::fabs(a.fix_error_north - b.fix_error_north), k);
        w[11].see(std::fabs(a.fix_error_east - b.fix_error_east), k);
        if (last && last->infl_epoch[k]) {
            /* see test_core_filtered_solution_agrees_with_oracle */
            n_union += (a.flags & mask) == (b.flags & mask);
            if ((a.flags & mask) == (last->last_flags[k] & mask)) {
                if ((a.flags & mask) != (b.flags & mask)) {
                    std::printf("    %s epoch %zu (t %.3f s, inflation): C filtered flags 0x%x = the last record's; "
                                "the union of MODEL.md §5a 0x%x\n", what, k, b.utime * 1e-6, a.flags & mask,
                                b.flags & mask);
                    ++n_last;
                }
                continue;
            }
        }
        if (k > 0 && (a.flags & mask) != (b.flags & mask)) {
            if (!flag_mismatch) first_flag = k;
            ++flag_mismatch;
        }
    }
    for (const Worst &x : w) {
        std::printf("    %-14s %-20s max |C - oracle| %.2e at epoch %5zu (t %9.3f s)  tol %.0e\n", what,
                    x.name, x.val, x.k, x.k < n ? o[x.k].utime * 1e-6 : 0.0, x.tol);
        EXPECT(x.val <= x.tol, "%s %s: %.3e at step %zu exceeds %.0e (first exceeded at step %zu, t %.3f s)",
               what, x.name, x.val, x.k, x.tol, x.first, x.first < n ? o[x.first].utime * 1e-6 : 0.0);
    }
    if (last)
        std::printf("    %s: %zu inflation epochs: C flags the union in %zu, the last record's (not the union) in %zu\n",
                    what, n_union + n_last, n_union, n_last);
    EXPECT(flag_mismatch == 0, "%s flags differ in %zu epochs, first at epoch %zu: C 0x%x, oracle 0x%x", what,
           flag_mismatch, first_flag, flag_mismatch ? c[first_flag].flags & mask : 0,
           flag_mismatch ? o[first_flag].flags & mask : 0);
}

/* ORACLE_DUMP=a:b prints steps a..b of both sides (a diagnostic aid). */
static void dump(const char *what, const std::vector<aidnav_solution_t> &c, const std::vector<Solution> &o) {
    const char *env = std::getenv("ORACLE_DUMP");
    std::size_t a = 0, b = 0;
    if (!env || std::sscanf(env, "%zu:%zu", &a, &b) != 2) return;
    for (std::size_t k = a; k <= b && k < c.size() && k < o.size(); ++k) {
        std::printf("    %s %zu C      t %.6f N %.12f E %.12f psi %.12f sN %.12g sE %.12g sPsi %.12g cpsi %.12g bg %.12g cN %.12g cE %.12g fl %x\n",
                    what, k, c[k].utime * 1e-6, c[k].north, c[k].east, c[k].heading, c[k].sigma_north, c[k].sigma_east,
                    c[k].sigma_heading, c[k].compass_error, c[k].gyro_error, c[k].fix_error_north, c[k].fix_error_east, c[k].flags);
        std::printf("    %s %zu oracle t %.6f N %.12f E %.12f psi %.12f sN %.12g sE %.12g sPsi %.12g cpsi %.12g bg %.12g cN %.12g cE %.12g fl %x\n",
                    what, k, o[k].utime * 1e-6, o[k].north, o[k].east, o[k].heading, o[k].sigma_north, o[k].sigma_east,
                    o[k].sigma_heading, o[k].compass_error, o[k].gyro_error, o[k].fix_error_north, o[k].fix_error_east, o[k].flags);
    }
}

static const uint32_t kFlagMask = AIDNAV_F_FIX_USED | AIDNAV_F_FIX_REJECTED | AIDNAV_F_RECOVERY |
                                  AIDNAV_F_HEADING_USED | AIDNAV_F_PROPAGATE_ONLY | AIDNAV_F_NO_BOTTOM_LOCK |
                                  AIDNAV_F_SMOOTHED;

/*
 * Filtered flags at an epoch with an inflation record: MODEL.md §5a makes
 * the epoch's flags the union of its records' (the oracle's epoch()); the
 * C core's aidnav_solution (the filtered solution, lib/aidnav.h) reports
 * the pending record's own flags, e.g. FIX_USED|RECOVERY without the
 * HEADING_USED of the record it superseded, or a gap epoch without
 * NO_BOTTOM_LOCK.  aidnav.h promises the merge for aidnav_smooth only.
 * Accepted here, and printed, when the C flags are exactly the oracle's
 * last record's; any other difference fails.  The smoothed flags must be
 * the union everywhere.
 */
static void test_core_filtered_solution_agrees_with_oracle() {
    for (int id = 0; id < M_COUNT; ++id) {
        const CoreRun &c = core_mission(id);
        if (c.status != AIDNAV_OK) { fail("%s: no C core run (%s)", kMissionName[id], aidnav_status_str(c.status)); continue; }
        char what[40];
        std::snprintf(what, sizeof what, "%s filt", kMissionName[id]);
        dump(what, c.filt, oracle_mission_f32(id).filt);
        compare(what, c.filt, oracle_mission_f32(id).filt, Tol(), kFlagMask, &oracle_mission_f32(id));
    }
}

static void test_core_smoothed_solution_agrees_with_oracle() {
    for (int id = 0; id < M_COUNT; ++id) {
        const CoreRun &c = core_mission(id);
        if (c.status != AIDNAV_OK) { fail("%s: no C core run (%s)", kMissionName[id], aidnav_status_str(c.status)); continue; }
        char what[40];
        std::snprintf(what, sizeof what, "%s smooth", kMissionName[id]);
        dump(what, c.smooth, oracle_mission_f32(id).smooth);
        compare(what, c.smooth, oracle_mission_f32(id).smooth, Tol(), kFlagMask | AIDNAV_F_GAP);
    }
}

static void gate_decisions_agree(int id) {
    const CoreRun &c = core_mission(id);
    const OracleRun &o = oracle_mission_f32(id);
    const char *name = kMissionName[id];
    EXPECT(c.fixes.size() == o.fixes.size(), "%s: %zu fix results vs %zu", name, c.fixes.size(), o.fixes.size());
    const Tol t = Tol();
    std::size_t decided = 0, accepted = 0, recov = 0, init = 0;
    double wnis = 0, winn = 0, wsig = 0;
    std::size_t knis = 0, kinn = 0;
    for (std::size_t i = 0; i < std::min(c.fixes.size(), o.fixes.size()); ++i) {
        const aidnav_fix_result_t &a = c.fixes[i];
        const FixResult &b = o.fixes[i];
        const double tt = o.fix_utime[i] * 1e-6;
        if (a.used_for_init != b.used_for_init || a.accepted != b.accepted || a.recovery != b.recovery) {
            if (g_ok)   /* first mismatch: the decisions that led to it */
                for (std::size_t j = i >= 6 ? i - 6 : 0; j < i; ++j)
                    std::printf("    fix %zu at %.3f s: C accepted/recovery %d/%d NIS %.6g; oracle %d/%d NIS %.6g\n", j,
                                o.fix_utime[j] * 1e-6, c.fixes[j].accepted, c.fixes[j].recovery, c.fixes[j].nis,
                                o.fixes[j].accepted, o.fixes[j].recovery, o.fixes[j].nis);
            fail("%s: fix %zu at %.3f s: C init/accepted/recovery %d/%d/%d (NIS %.6g), oracle %d/%d/%d (NIS %.6g)",
                 name, i, tt, a.used_for_init, a.accepted, a.recovery, a.nis, b.used_for_init, b.accepted,
                 b.recovery, b.nis);
            continue;
        }
        init += b.used_for_init;
        if (b.used_for_init) continue;
        ++decided;
        accepted += b.accepted;
        recov += b.recovery;
        const double dn = std::fabs(a.nis - b.nis) / std::max(1.0, b.nis);
        if (dn > wnis) { wnis = dn; knis = i; }
        for (int j = 0; j < 2; ++j) {
            const double di = std::fabs(a.innovation[j] - b.innovation[j]) /
                              std::max(1.0, std::hypot(b.innovation[0], b.innovation[1]));
            if (di > winn) {
                winn = di;
                kinn = i;
            }
        }
        wsig = std::max(wsig, std::max(std::fabs(a.sigma[0] - b.sigma[0]) / b.sigma[0],
                                       std::fabs(a.sigma[1] - b.sigma[1]) / b.sigma[1]));
        EXPECT(std::fabs(a.threshold - b.threshold) <= 1e-12 * b.threshold, "threshold %.17g vs %.17g",
               a.threshold, b.threshold);
    }
    std::printf("    %-8s %zu fixes gated (%zu accepted, %zu recoveries, %zu init): max NIS diff %.2e (rel, fix %zu), "
                "innovation %.2e rel (fix %zu at %.3f s, innovation %.3f, %.3f m), sigma %.2e rel\n", name, decided,
                accepted, recov, init, wnis, knis, winn, kinn, o.fix_utime[kinn] * 1e-6, o.fixes[kinn].innovation[0],
                o.fixes[kinn].innovation[1], wsig);
    EXPECT(init == 1, "%s: %zu fixes used for initialisation", name, init);
    EXPECT(wnis <= t.nis_rel, "%s: NIS differs by %.2e (relative) at fix %zu", name, wnis, knis);
    EXPECT(winn <= t.innov_rel, "%s: innovation differs by %.2e of max(1 m, |innovation|)", name, winn);
    EXPECT(wsig <= 1e-14, "%s: fix white sigma differs by %.2e relative", name, wsig);
}
static void test_core_gate_decisions_agree_with_oracle() {
    for (int id = 0; id < M_COUNT; ++id) gate_decisions_agree(id);
}

static void float_increments_effect(int id) {
    /* the oracle with the C core's float32 DR increments vs the exact form */
    const OracleRun &f = oracle_mission_f32(id);
    const OracleRun &o = oracle_mission(id);
    EXPECT(f.status == OR_OK && f.filt.size() == o.filt.size(), "float-increment run failed");
    double dp = 0, dh = 0, dps = 0, dhs = 0;
    for (std::size_t k = 0; k < std::min(f.filt.size(), o.filt.size()); ++k) {
        dp = std::max(dp, std::max(std::fabs(f.filt[k].north - o.filt[k].north), std::fabs(f.filt[k].east - o.filt[k].east)));
        dh = std::max(dh, std::fabs(wrap_pi(f.filt[k].heading - o.filt[k].heading)));
        dps = std::max(dps, std::max(std::fabs(f.smooth[k].north - o.smooth[k].north), std::fabs(f.smooth[k].east - o.smooth[k].east)));
        dhs = std::max(dhs, std::fabs(wrap_pi(f.smooth[k].heading - o.smooth[k].heading)));
    }
    std::printf("    %-8s float32 increments change: filtered position %.2e m, heading %.2e rad; "
                "smoothed %.2e m, %.2e rad\n", kMissionName[id], dp, dh, dps, dhs);
    if (id == M_GAP) return;   /* the carried residue of the gap's step: see Tol */
    /* without a gap the increments' effect stays well inside the tolerances */
    const Tol t;
    EXPECT(2 * dp <= t.pos && 2 * dps <= t.pos, "the float32 effect (%.2e m) is not well inside the position tolerance", dp);
    EXPECT(2 * dh <= t.heading && 2 * dhs <= t.heading, "the float32 effect (%.2e rad) is not well inside the heading tolerance", dh);
}

static void test_float_increments_effect_is_below_tolerances() {
    for (int id = 0; id < M_COUNT; ++id) float_increments_effect(id);
}

int main() {
    run("malloc_guard_is_live", test_malloc_guard_is_live);
    run("g_series_and_closed_form_agree_with_quadrature", test_g_series_and_closed_form_agree_with_quadrature);
    run("transition_closed_form_matches_van_loan", test_transition_closed_form_matches_van_loan);
    run("initialisation_matches_model_section_4", test_initialisation_matches_model_section_4);
    run("time_going_backwards_is_refused_and_changes_nothing", test_time_going_backwards_is_refused_and_changes_nothing);
    run("oracle_runs_the_mission_with_more_than_10000_steps", test_oracle_runs_the_mission_with_more_than_10000_steps);
    run("gate_rejects_the_outlier_and_recovers_from_the_burst", test_gate_rejects_the_outlier_and_recovers_from_the_burst);
    run("smoothed_variance_never_exceeds_filtered_and_last_steps_agree", test_smoothed_variance_never_exceeds_filtered_and_last_steps_agree);
    run("smoother_beats_filter_against_truth", test_smoother_beats_filter_against_truth);
    run("float_increments_effect_is_below_tolerances", test_float_increments_effect_is_below_tolerances);
    run("oracle_defaults_equal_aidnav_config_default", test_oracle_defaults_equal_aidnav_config_default);
    run("core_dead_reckoning_agrees_with_oracle_at_every_sample", test_core_dead_reckoning_agrees_with_oracle_at_every_sample);
    run("core_nav7_transition_equals_oracle_closed_form", test_core_nav7_transition_equals_oracle_closed_form);
    run("core_propagate_only_step_from_zero_error_is_dead_reckoning", test_core_propagate_only_step_from_zero_error_is_dead_reckoning);
    run("gap_is_an_inflation_record_and_counts_as_no_lock_whole", test_gap_is_an_inflation_record_and_counts_as_no_lock_whole);
    run("max_gap_and_the_utime_limit_are_refused_without_change", test_max_gap_and_the_utime_limit_are_refused_without_change);
    run("fix_step_leaves_the_smoothed_track_before_it", test_fix_step_leaves_the_smoothed_track_before_it);
    run("core_runs_the_missions", test_core_runs_the_missions);
    run("core_filtered_solution_agrees_with_oracle", test_core_filtered_solution_agrees_with_oracle);
    run("core_smoothed_solution_agrees_with_oracle", test_core_smoothed_solution_agrees_with_oracle);
    run("core_gate_decisions_agree_with_oracle", test_core_gate_decisions_agree_with_oracle);
    std::printf("passed %d failed %d\n", g_passed, g_failed);
    return g_failed ? 1 : 0;
}
