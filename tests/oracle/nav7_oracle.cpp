/*
 * nav7_oracle.cpp — the Eigen oracle of aidnav's filter and RTS smoother,
 * written from docs/MODEL.md (section numbers below) and DESIGN.md.  See
 * nav7_oracle.hpp for the form (pure error state, dense Joseph updates) and
 * for the interpretations of the cases MODEL.md leaves open.
 */
#include "nav7_oracle.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace nav7o {

namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;
constexpr double kOmegaE = 7.292115e-5;           /* rad/s, MODEL §3 */
constexpr double kA = 6378137.0;                  /* WGS-84 */
constexpr double kF = 1.0 / 298.257223563;

bool finite(double v) { return std::isfinite(v); }

/* Symmetric part, so that rounding never lets P drift from symmetry. */
void symmetrize(Mat7 &P) { P = (0.5 * (P + P.transpose())).eval(); }
}  // namespace

void default_config(aidnav_config_t *cfg) {
    /* MODEL.md §9, typed from the table (independently of aidnav_config_default). */
    *cfg = aidnav_config_t{};
    nav7_params_t &m = cfg->model;
    m.fix_colored_sigma = 1.5;
    m.fix_colored_tau = 600.0;
    m.compass_white_sigma = 1.0 * kDeg;
    m.compass_interval = 0.1;
    m.compass_colored_sigma = 2.0 * kDeg;
    m.compass_colored_tau = 1200.0;
    m.rp_white_sigma = 0.07 * kDeg;
    m.mru_interval = 0.02;
    m.gyro_colored_sigma = 10.0 * kDeg / 3600.0;      /* 10 deg/h */
    m.gyro_colored_tau = 3600.0;
    m.gyro_arw = 0.05 * kDeg / 60.0;                  /* 0.05 deg/sqrt(h); sqrt(3600 s) = 60 */
    m.dvl_white_sigma = 0.015;
    m.dvl_interval = 0.2;
    m.nolock_q = 0.25;
    cfg->declination = 0.0;
    cfg->fix_white_a = 1.0;
    cfg->fix_white_k = 0.006;
    cfg->gate_probability = 0.999;
    cfg->gate_reset = 5;
    cfg->max_step = 1.0;
    cfg->dvl_timeout = 2.0;
    /* fix_timeout / attitude_timeout only set flags that MODEL.md does not
     * define; the oracle does not use them. */
    cfg->fix_timeout = 0.0;
    cfg->attitude_timeout = 0.0;
    cfg->use_origin = 0;
    cfg->second_order = 1;   /* §5 second-order compass term, §9 default */
    /* §5a data gaps and segments */
    cfg->gap_min = 10.0;
    cfg->gap_speed = 1.0;
    cfg->gap_rate = 0.5 * kDeg;
    cfg->max_gap = 3600.0;
}

double g_fn(double x) {
    if (x < 0.1) {
        /* sum_{n>=3} (-1)^n (2 - 2^(n-1)) x^n / n!; terms fall by >= 5x each
         * for x < 0.1 (ratio ~ 2x/(n+1)), 20 terms are far beyond double. */
        double term = x * x * x / 6.0; /* x^n / n! for n = 3 */
        double pow2 = 4.0;             /* 2^(n-1) */
        double sum = 0.0;
        for (int n = 3; n < 24; ++n) {
            const double c = (n % 2 == 0 ? 1.0 : -1.0) * (2.0 - pow2);
            sum += c * term;
            term *= x / (n + 1);
            pow2 *= 2.0;
        }
        return sum;
    }
    return x - 1.5 + 2.0 * std::exp(-x) - 0.5 * std::exp(-2.0 * x);
}

void wgs84_radii(double lat, double *RM, double *RN) {
    const double e2 = kF * (2.0 - kF);
    const double s = std::sin(lat);
    const double w = 1.0 - e2 * s * s;
    *RN = kA / std::sqrt(w);
    *RM = kA * (1.0 - e2) / (w * std::sqrt(w));
}

Mat3 R_nb(double phi, double theta, double psi) {
    const double cf = std::cos(phi), sf = std::sin(phi);
    const double ct = std::cos(theta), st = std::sin(theta);
    const double cp = std::cos(psi), sp = std::sin(psi);
    Mat3 Rz, Ry, Rx;
    Rz << cp, -sp, 0, sp, cp, 0, 0, 0, 1;
    Ry << ct, 0, st, 0, 1, 0, -st, 0, ct;
    Rx << 1, 0, 0, 0, cf, -sf, 0, sf, cf;
    return Rz * Ry * Rx;
}

double wrap_pi(double a) {
    double w = std::remainder(a, 2.0 * kPi);   /* [-pi, pi] */
    if (w <= -kPi) w += 2.0 * kPi;
    return w;
}

double wrap_2pi(double a) {
    double w = std::fmod(a, 2.0 * kPi);
    if (w < 0) w += 2.0 * kPi;
    if (w >= 2.0 * kPi) w -= 2.0 * kPi;
    return w;
}

/*
 * MODEL.md §5.  A Markov state (s, T) over dt: a = exp(-dt/T), e = 1 - a
 * (expm1 for accuracy at dt << T), variance gain s^2 (1 - a^2) = s^2 e (2 - e).
 * dpsi integrates b_g: F[dpsi,b_g] = T e.  dp integrates k c_psi with
 * k = (-vE, vN): F[dp_i,c_psi] = k_i T_c e_c.  Q is the exact integral
 * int_0^dt Phi(s) G Qc G' Phi(s)' ds of each of these blocks plus the white
 * random walks of DVL, roll/pitch, compass (through k k') and no-lock.
 */
void transition_closed_form(const aidnav_config_t &cfg, double dt, double vN, double vE,
                            double t_nolock, Transition *tr) {
    const nav7_params_t &m = cfg.model;
    const double Tg = m.gyro_colored_tau, Tc = m.compass_colored_tau, Tf = m.fix_colored_tau;
    const double sg2 = m.gyro_colored_sigma * m.gyro_colored_sigma;
    const double sc2 = m.compass_colored_sigma * m.compass_colored_sigma;
    const double sf2 = m.fix_colored_sigma * m.fix_colored_sigma;
    const double eg = -std::expm1(-dt / Tg), ec = -std::expm1(-dt / Tc), ef = -std::expm1(-dt / Tf);
    const Vec2 k(-vE, vN);

    Mat7 &F = tr->F;
    F.setIdentity();
    F(BG, BG) = 1.0 - eg;
    F(CPSI, CPSI) = 1.0 - ec;
    F(CN, CN) = F(CE, CE) = 1.0 - ef;
    F(DPSI, BG) = Tg * eg;
    F(DPN, CPSI) = k(0) * Tc * ec;
    F(DPE, CPSI) = k(1) * Tc * ec;

    Mat7 &Q = tr->Q;
    Q.setZero();
    const double q_psi = m.gyro_arw * m.gyro_arw;
    Q(BG, BG) = sg2 * eg * (2.0 - eg);
    Q(DPSI, BG) = Q(BG, DPSI) = sg2 * Tg * eg * eg;
    Q(DPSI, DPSI) = q_psi * dt + 2.0 * sg2 * Tg * Tg * g_fn(dt / Tg);
    Q(CPSI, CPSI) = sc2 * ec * (2.0 - ec);
    const double cw2 = m.compass_white_sigma * m.compass_white_sigma;
    const double rp2 = m.rp_white_sigma * m.rp_white_sigma;
    const double kk_coef = 2.0 * sc2 * Tc * Tc * g_fn(dt / Tc) + cw2 * m.compass_interval * dt;
    const double white = (m.dvl_white_sigma * m.dvl_white_sigma * m.dvl_interval +
                          rp2 * m.mru_interval * (vN * vN + vE * vE)) * dt +
                         m.nolock_q * t_nolock;
    for (int i = 0; i < 2; ++i) {
        Q(i, CPSI) = Q(CPSI, i) = k(i) * sc2 * Tc * ec * ec;
        for (int j = 0; j < 2; ++j) Q(i, j) = kk_coef * (k(i) * k(j)) + (i == j ? white : 0.0);
    }
    Q(CN, CN) = Q(CE, CE) = sf2 * ef * (2.0 - ef);
}

void continuous_model(const aidnav_config_t &cfg, double dt, double vN, double vE,
                      double t_nolock, Mat7 *A, Mat7 *Qc) {
    const nav7_params_t &m = cfg.model;
    const Vec2 k(-vE, vN);
    A->setZero();
    (*A)(DPN, CPSI) = k(0);
    (*A)(DPE, CPSI) = k(1);
    (*A)(DPSI, BG) = 1.0;
    (*A)(BG, BG) = -1.0 / m.gyro_colored_tau;
    (*A)(CPSI, CPSI) = -1.0 / m.compass_colored_tau;
    (*A)(CN, CN) = (*A)(CE, CE) = -1.0 / m.fix_colored_tau;
    Qc->setZero();
    const double cw2 = m.compass_white_sigma * m.compass_white_sigma;
    const double rp2 = m.rp_white_sigma * m.rp_white_sigma;
    const double white = m.dvl_white_sigma * m.dvl_white_sigma * m.dvl_interval +
                         rp2 * m.mru_interval * (vN * vN + vE * vE) + m.nolock_q * t_nolock / dt;
    for (int i = 0; i < 2; ++i)
        for (int j = 0; j < 2; ++j)
            (*Qc)(i, j) = cw2 * m.compass_interval * k(i) * k(j) + (i == j ? white : 0.0);
    (*Qc)(DPSI, DPSI) = m.gyro_arw * m.gyro_arw;
    (*Qc)(BG, BG) = 2.0 * m.gyro_colored_sigma * m.gyro_colored_sigma / m.gyro_colored_tau;
    (*Qc)(CPSI, CPSI) =
        2.0 * m.compass_colored_sigma * m.compass_colored_sigma / m.compass_colored_tau;
    (*Qc)(CN, CN) = (*Qc)(CE, CE) =
        2.0 * m.fix_colored_sigma * m.fix_colored_sigma / m.fix_colored_tau;
}

Oracle::Oracle(const aidnav_config_t &cfg, std::size_t max_steps)
    : Oracle(cfg, max_steps, Options()) {}

Oracle::Oracle(const aidnav_config_t &cfg, std::size_t max_steps, Options opt)
    : cfg_(cfg), opt_(opt), max_steps_(max_steps) {
    /* §6: chi-square 2-dof quantile, -2 ln(1 - p). */
    gate_threshold_ = -2.0 * std::log1p(-cfg.gate_probability);
    hist_.reserve(max_steps);
    epoch_last_.reserve(max_steps);
}

void Oracle::push_step(const Step &s) {
    const bool same_time = !hist_.empty() && hist_.back().utime == s.utime;
    hist_.push_back(s);
    if (same_time) epoch_last_.back() = hist_.size() - 1;
    else epoch_last_.push_back(hist_.size() - 1);
}

/* §1 steps 1-2: integrate with the held values, then a propagate-only step
 * when the latest step is older than max_step; §5a: after a data gap (more
 * than gap_min since the previous sample of any sensor) the step across it
 * is widened by an inflation record; a sample more than max_gap after the
 * previous one, or at |utime| >= 2^62 us, is refused. */
Status Oracle::pre_sample(int64_t t) {
    if (t <= -kUtimeLimit || t >= kUtimeLimit) return OR_E_RANGE;
    if (have_prev_ && t < t_prev_) return OR_E_TIME;
    if (init_) {
        /* both times within +-2^62 us: the differences cannot overflow */
        const double gap = static_cast<double>(t - t_prev_) * 1e-6;
        if (gap > cfg_.max_gap) return OR_E_GAP;
        const bool step = static_cast<double>(t - hist_.back().utime) * 1e-6 > cfg_.max_step;
        /* a gap widens the step across it; gap_min >= max_step makes every
         * gap open a step (a configuration without that gets no widening
         * where no step opens) */
        const bool widen = step && gap > cfg_.gap_min;
        if (hist_.size() + (step ? 1u : 0u) + (widen ? 1u : 0u) > max_steps_)
            return OR_E_FULL;   /* checked before anything changes */
        integrate(t);
        if (step) open_step(t, AIDNAV_F_PROPAGATE_ONLY);
        if (widen) {
            /* §5a: a_N = a_E = (gap_speed gap)^2, a_psi = min(gap_rate gap, pi)^2 */
            const double sp = cfg_.gap_speed * gap, sr = std::min(cfg_.gap_rate * gap, kPi);
            const double a[3] = {sp * sp, sp * sp, sr * sr};
            inflate(a, INFL_GAP);
            ++gaps_;
        }
    }
    t_prev_ = t;
    have_prev_ = true;
    return OR_OK;
}

/* §2: the interval (t_prev, t] is without bottom lock when, at its end t,
 * the latest DVL sample (the held one: the sample at t, if a DVL one, is
 * not taken yet) had none, or there is none, or it is older than
 * dvl_timeout. */
bool Oracle::nolock_at(int64_t tp) const {
    return !have_dvl_ || !dvl_lock_ ||
           static_cast<double>(tp - t_dvl_) * 1e-6 > cfg_.dvl_timeout;
}

/* §1 step 1: rectangle rule with the left (held) values. */
void Oracle::integrate(int64_t t) {
    const double d = static_cast<double>(t - t_prev_) * 1e-6;
    if (nolock_at(t)) nolock_acc_ += d;
    p_dr_ += v_n_ * d;
    psi_g_ += psi_dot_ * d;
}

/* §5: a new step at t (exact transition from the latest step), or, when the
 * latest step is at t already, that step (see the header). */
Status Oracle::open_step(int64_t t, uint32_t flag) {
    Step &last = hist_.back();
    if (t == last.utime) {
        last.flags |= flag;
        return OR_OK;
    }
    if (hist_.size() == max_steps_) return OR_E_FULL;
    const double dt = static_cast<double>(t - last.utime) * 1e-6;
    /* §5 second-order compass term: the DR increment of the step is scaled
     * by 1 - E[c^2]/2, E[c^2] = c_hat^2 + P_cc + sigma_cw^2 at the start of
     * the step; the scaled increment is the one the model uses (in the
     * computed position and in the step's mean velocity). */
    double scale = 1.0;
    if (cfg_.second_order) {
        const double c = last.x(4), sw = cfg_.model.compass_white_sigma;
        scale = 1.0 - 0.5 * (c * c + last.P(4, 4) + sw * sw);
    }
    Vec2 dp = (p_dr_ - p_dr_step_) * scale;
    double dpsi = psi_g_ - psi_g_step_;
    if (opt_.float_increments) {
        /* float32 with the rounding residue carried to the next step.  The
         * floats pass through a volatile, as in lib/aidnav.c step_commit:
         * GCC 12.2's SLP vectorizer folds the paired round trip
         * (double)(float)t back to t, and the carry was 0 (issue 14). */
        const Vec2 t2 = dp + carry_p_;
        const double t3 = dpsi + carry_psi_;
        volatile float r[3] = {static_cast<float>(t2(0)), static_cast<float>(t2(1)),
                               static_cast<float>(t3)};
        dp(0) = static_cast<double>(r[0]);
        dp(1) = static_cast<double>(r[1]);
        dpsi = static_cast<double>(r[2]);
        carry_p_ = t2 - dp;
        carry_psi_ = t3 - dpsi;
    }
    p_use_ += dp;
    psi_use_ += dpsi;
    p_dr_step_ = p_dr_;
    psi_g_step_ = psi_g_;
    const Vec2 v = dp / dt;   /* the step's mean DR velocity */

    Transition tr;
    transition_closed_form(cfg_, dt, v(0), v(1), nolock_acc_, &tr);
    Step s;
    s.utime = t;
    /* x_p = F x_f;  P_p = F P_f F' + Q */
    s.x = tr.F * last.x;
    s.P = tr.F * last.P * tr.F.transpose() + tr.Q;
    symmetrize(s.P);
    s.dt = dt;
    s.vN = v(0);
    s.vE = v(1);
    s.t_nolock = nolock_acc_;
    s.pN = p_use_(0);
    s.pE = p_use_(1);
    s.psi = psi_use_;
    s.flags = flag | (nolock_acc_ > 0.0 ? static_cast<uint32_t>(AIDNAV_F_NO_BOTTOM_LOCK) : 0u);
    s.infl = 0;
    s.add[0] = s.add[1] = s.add[2] = 0.0;
    nolock_acc_ = 0.0;
    push_step(s);
    return OR_OK;
}

/*
 * §5a: the latest record, as it stands, is closed; a zero-length step at its
 * time follows with F = I, u = 0 (the computed quantities stay) and Q =
 * diag(a) on dp_N, dp_E, dpsi (float32 first: the same Q the RTS pass
 * rebuilds in transition_into).  It carries no measurement yet.
 */
Status Oracle::inflate(const double a[3], uint32_t why) {
    if (hist_.size() == max_steps_) return OR_E_FULL;
    Step s = hist_.back();
    s.dt = s.vN = s.vE = s.t_nolock = 0.0;
    s.infl = why;
    for (int i = 0; i < 3; ++i) s.add[i] = static_cast<double>(static_cast<float>(a[i]));
    s.flags = AIDNAV_F_PROPAGATE_ONLY;
    push_step(s);
    Step &cur = hist_.back();
    Transition tr;
    transition_into(hist_.size() - 1, &tr);
    cur.x = tr.F * cur.x;
    cur.P = tr.F * cur.P * tr.F.transpose() + tr.Q;
    symmetrize(cur.P);
    return OR_OK;
}

void Oracle::transition_into(std::size_t k, Transition *tr) const {
    const Step &s = hist_[k];
    if (s.infl) {
        /* §5a inflation record */
        tr->F.setIdentity();
        tr->Q.setZero();
        tr->Q(DPN, DPN) = s.add[0];
        tr->Q(DPE, DPE) = s.add[1];
        tr->Q(DPSI, DPSI) = s.add[2];
        return;
    }
    transition_closed_form(cfg_, s.dt, s.vN, s.vE, s.t_nolock, tr);
}

/* §2: v_n = [R_nb(phi, theta, psi_c) v_b]_{N,E}. */
void Oracle::update_vn() {
    const Vec3 v = R_nb(phi_, theta_, psi_c_) * v_b_;
    v_n_ = v.head<2>();
}

/* §3: the heading rate from the MRU rates, earth and transport rate removed. */
void Oracle::update_psi_dot() {
    const double L = lat0_ + p_dr_(0) / RM0_;
    double RM, RN;
    wgs84_radii(L, &RM, &RN);
    const double h = -depth_;
    const Vec3 w_ie(kOmegaE * std::cos(L), 0.0, -kOmegaE * std::sin(L));
    const Vec3 w_en(v_n_(1) / (RN + h), -v_n_(0) / (RM + h), -v_n_(1) * std::tan(L) / (RN + h));
    const Vec3 w_nb = rate_ - R_nb(phi_, theta_, psi_g_).transpose() * (w_ie + w_en);
    psi_dot_ = (w_nb(1) * std::sin(phi_) + w_nb(2) * std::cos(phi_)) / std::cos(theta_);
}

/* Dense Joseph form (Bucy & Joseph 1968), valid for any gain: with
 * S = H P H' + R, K = P H' S^-1 (K' = S^-1 H P by an LLT solve),
 * P+ = (I - K H) P (I - K H)' + K R K',  x+ = x + K nu. */
void Oracle::joseph(Step &st, const Eigen::Matrix<double, 2, 7> &H, const Vec2 &nu,
                    const Eigen::Matrix2d &R) {
    const Eigen::Matrix2d S = H * st.P * H.transpose() + R;
    const Eigen::LLT<Eigen::Matrix2d> llt(S);
    const Eigen::Matrix<double, 2, 7> Kt = llt.solve(H * st.P);
    const Eigen::Matrix<double, 7, 2> K = Kt.transpose();
    const Mat7 IKH = Mat7::Identity() - K * H;
    st.P = IKH * st.P * IKH.transpose() + K * R * K.transpose();
    symmetrize(st.P);
    st.x += K * nu;
}

void Oracle::joseph1(Step &st, const Eigen::Matrix<double, 1, 7> &h, double nu, double r) {
    const double S = (h * st.P * h.transpose())(0, 0) + r;
    const Vec7 K = st.P * h.transpose() / S;
    const Mat7 IKH = Mat7::Identity() - K * h;
    st.P = IKH * st.P * IKH.transpose() + (K * r) * K.transpose();
    symmetrize(st.P);
    st.x += K * nu;
}

/* §6/§8: the fix's transponder position in local metres minus the
 * transponder lever arm rotated with the held attitude and compass heading. */
Vec2 Oracle::fix_local(const aidnav_fix_in_t &s) const {
    Vec2 p(( s.latitude - lat0_) * RM0_, wrap_pi(s.longitude - lon0_) * RN0_ * std::cos(lat0_));
    const Vec3 r(cfg_.lever_transponder[0], cfg_.lever_transponder[1], cfg_.lever_transponder[2]);
    const Vec3 lev = R_nb(phi_, theta_, psi_c_) * r;
    return p - lev.head<2>();
}

void Oracle::fix_sigma(const aidnav_fix_in_t &s, double sw[2]) const {
    double slant = s.slant_range > 0 ? s.slant_range : (s.depth > 0 ? s.depth : depth_);
    const double model = std::sqrt(cfg_.fix_white_a * cfg_.fix_white_a +
                                   (cfg_.fix_white_k * slant) * (cfg_.fix_white_k * slant));
    sw[0] = s.sigma_north > 0 ? s.sigma_north : model;
    sw[1] = s.sigma_east > 0 ? s.sigma_east : model;
}

/* §4. */
void Oracle::initialise(int64_t t, const Vec2 &pfix, const double sw[2]) {
    const nav7_params_t &m = cfg_.model;
    p_dr_ = pfix;
    psi_g_ = psi_c_;
    p_dr_step_ = p_use_ = p_dr_;
    psi_g_step_ = psi_use_ = psi_g_;
    nolock_acc_ = 0.0;
    const double sfc2 = m.fix_colored_sigma * m.fix_colored_sigma;
    const double scc2 = m.compass_colored_sigma * m.compass_colored_sigma;
    const double scw2 = m.compass_white_sigma * m.compass_white_sigma;
    Step s;
    s.utime = t;
    s.x.setZero();
    s.P.setZero();
    s.P(DPN, DPN) = sfc2 + sw[0] * sw[0];
    s.P(DPE, DPE) = sfc2 + sw[1] * sw[1];
    s.P(DPN, CN) = s.P(CN, DPN) = sfc2;
    s.P(DPE, CE) = s.P(CE, DPE) = sfc2;
    s.P(CN, CN) = s.P(CE, CE) = sfc2;
    s.P(DPSI, DPSI) = scc2 + scw2;
    s.P(DPSI, CPSI) = s.P(CPSI, DPSI) = scc2;
    s.P(CPSI, CPSI) = scc2;
    s.P(BG, BG) = m.gyro_colored_sigma * m.gyro_colored_sigma;
    s.dt = s.vN = s.vE = s.t_nolock = 0.0;
    s.pN = p_use_(0);
    s.pE = p_use_(1);
    s.psi = psi_use_;
    s.flags = 0;
    s.infl = 0;
    s.add[0] = s.add[1] = s.add[2] = 0.0;
    push_step(s);
    init_ = true;
    consecutive_rej_ = 0;
    update_psi_dot();   /* see the header: psi_dot needs psi_g and the latitude */
}

Status Oracle::attitude(const aidnav_attitude_in_t &s) {
    if (!finite(s.roll) || !finite(s.pitch) || !finite(s.rate[0]) || !finite(s.rate[1]) ||
        !finite(s.rate[2]))
        return OR_E_NONFINITE;
    const Status st = pre_sample(s.utime);
    if (st != OR_OK) return st;
    phi_ = s.roll;
    theta_ = s.pitch;
    rate_ = Vec3(s.rate[0], s.rate[1], s.rate[2]);
    have_att_ = true;
    update_vn();
    if (init_) update_psi_dot();
    return OR_OK;
}

Status Oracle::heading(const aidnav_heading_in_t &s) {
    if (!finite(s.heading)) return OR_E_NONFINITE;
    Status st = pre_sample(s.utime);
    if (st != OR_OK) return st;
    psi_c_ = s.heading + cfg_.declination;
    have_head_ = true;
    update_vn();
    if (!init_) return OR_OK;
    st = open_step(s.utime, AIDNAV_F_HEADING_USED);
    if (st != OR_OK) return st;
    /* §6: z = wrap(psi_c - psi_g) = c_psi - dpsi + w,  r = sigma_cw^2 */
    Step &cur = hist_.back();
    Eigen::Matrix<double, 1, 7> h = Eigen::Matrix<double, 1, 7>::Zero();
    h(DPSI) = -1.0;
    h(CPSI) = 1.0;
    const double z = wrap_pi(psi_c_ - cur.psi);
    const double nu = wrap_pi(z - (h * cur.x)(0, 0));
    const double sw = cfg_.model.compass_white_sigma;
    joseph1(cur, h, nu, sw * sw);
    cur.flags = (cur.flags | AIDNAV_F_HEADING_USED) & ~static_cast<uint32_t>(AIDNAV_F_PROPAGATE_ONLY);
    return OR_OK;
}

Status Oracle::dvl(const aidnav_dvl_in_t &s) {
    if (!finite(s.velocity[0]) || !finite(s.velocity[1]) || !finite(s.velocity[2]))
        return OR_E_NONFINITE;
    const Status st = pre_sample(s.utime);
    if (st != OR_OK) return st;
    have_dvl_ = true;
    t_dvl_ = s.utime;
    dvl_lock_ = s.bottom_lock != 0;
    if (dvl_lock_) {
        /* §2: v_b = v_d - w_ib x r_dvl (held MRU rate) */
        const Vec3 r(cfg_.lever_dvl[0], cfg_.lever_dvl[1], cfg_.lever_dvl[2]);
        v_b_ = Vec3(s.velocity[0], s.velocity[1], s.velocity[2]) - rate_.cross(r);
    }
    update_vn();
    return OR_OK;
}

Status Oracle::depth(const aidnav_depth_in_t &s) {
    if (!finite(s.depth)) return OR_E_NONFINITE;
    const Status st = pre_sample(s.utime);
    if (st != OR_OK) return st;
    depth_ = s.depth;
    return OR_OK;
}

Status Oracle::fix(const aidnav_fix_in_t &s, FixResult *res) {
    FixResult dummy;
    if (!res) res = &dummy;
    *res = FixResult();
    res->threshold = gate_threshold_;
    if (!finite(s.latitude) || !finite(s.longitude) || !finite(s.depth) ||
        !finite(s.slant_range) || !finite(s.sigma_north) || !finite(s.sigma_east))
        return OR_E_NONFINITE;
    Status st = pre_sample(s.utime);
    if (st != OR_OK) return st;
    double sw[2];
    fix_sigma(s, sw);
    res->sigma[0] = sw[0];
    res->sigma[1] = sw[1];
    if (!init_) {
        if (!(have_head_ && have_att_)) return OR_OK;   /* not usable yet */
        /* §4/§8: origin and its radii, then p_fix with the lever arm */
        lat0_ = cfg_.use_origin ? cfg_.origin_latitude : s.latitude;
        lon0_ = cfg_.use_origin ? cfg_.origin_longitude : s.longitude;
        wgs84_radii(lat0_, &RM0_, &RN0_);
        initialise(s.utime, fix_local(s), sw);
        res->used_for_init = 1;
        return OR_OK;
    }
    const Vec2 pfix = fix_local(s);
    st = open_step(s.utime, 0);
    if (st != OR_OK) return st;
    /* §6: z = p_fix - p_DR = c - dp + w */
    const Step &pre = hist_.back();
    Eigen::Matrix<double, 2, 7> H = Eigen::Matrix<double, 2, 7>::Zero();
    H(0, DPN) = -1.0;
    H(0, CN) = 1.0;
    H(1, DPE) = -1.0;
    H(1, CE) = 1.0;
    const Vec2 z = pfix - Vec2(pre.pN, pre.pE);
    const Vec2 nu = z - H * pre.x;
    Eigen::Matrix2d R = Eigen::Matrix2d::Zero();
    R(0, 0) = sw[0] * sw[0];
    R(1, 1) = sw[1] * sw[1];
    /* gate: NIS = nu' S^-1 nu with S = H P- H' + R (LLT solve) */
    const Eigen::Matrix2d S = H * pre.P * H.transpose() + R;
    const Eigen::LLT<Eigen::Matrix2d> llt(S);
    if (llt.info() != Eigen::Success) return OR_E_NUMERIC;
    const double nis = nu.dot(llt.solve(nu));
    res->nis = nis;
    res->innovation[0] = nu(0);
    res->innovation[1] = nu(1);
    uint32_t flags = 0;
    if (nis > gate_threshold_) {
        if (consecutive_rej_ >= cfg_.gate_reset) {
            /* recovery: inflate the dp covariance by the innovation as an
             * inflation record (§5a, a_psi = 0), then apply the fix in it
             * (x is not changed by F = I, u = 0: nu stands) */
            const double a[3] = {nu(0) * nu(0), nu(1) * nu(1), 0.0};
            st = inflate(a, INFL_RECOVERY);
            if (st != OR_OK) return st;
            ++recoveries_;
            joseph(hist_.back(), H, nu, R);
            consecutive_rej_ = 0;
            res->accepted = 1;
            res->recovery = 1;
            flags = AIDNAV_F_FIX_USED | AIDNAV_F_RECOVERY;
        } else {
            ++consecutive_rej_;
            flags = AIDNAV_F_FIX_REJECTED;
        }
    } else {
        joseph(hist_.back(), H, nu, R);
        consecutive_rej_ = 0;
        res->accepted = 1;
        flags = AIDNAV_F_FIX_USED;
    }
    Step &cur = hist_.back();
    cur.flags |= flags;
    if (res->accepted) cur.flags &= ~static_cast<uint32_t>(AIDNAV_F_PROPAGATE_ONLY);
    return OR_OK;
}

Solution Oracle::solution(std::size_t k) const {
    const Step &s = hist_[k];
    Solution o;
    o.utime = s.utime;
    /* §7: estimate = computed - estimated error */
    o.north = s.pN - s.x(DPN);
    o.east = s.pE - s.x(DPE);
    o.heading = wrap_2pi(s.psi - s.x(DPSI));
    o.sigma_north = std::sqrt(s.P(DPN, DPN));
    o.sigma_east = std::sqrt(s.P(DPE, DPE));
    o.cov_north_east = s.P(DPN, DPE);
    o.sigma_heading = std::sqrt(s.P(DPSI, DPSI));
    o.compass_error = s.x(CPSI);
    o.gyro_error = s.x(BG);
    o.fix_error_north = s.x(CN);
    o.fix_error_east = s.x(CE);
    o.sigma_compass_error = std::sqrt(s.P(CPSI, CPSI));
    o.flags = s.flags | (smoothed_ ? static_cast<uint32_t>(AIDNAV_F_SMOOTHED) : 0u);
    return o;
}

/* §5a: the epoch's solution is its last record's; flags the union of its
 * records' (PROPAGATE_ONLY: none of them had a measurement). */
Solution Oracle::epoch(std::size_t i) const {
    const std::size_t last = epoch_last_[i], first = i ? epoch_last_[i - 1] + 1 : 0;
    Solution o = solution(last);
    const uint32_t prop = AIDNAV_F_PROPAGATE_ONLY;
    uint32_t any = 0, all = prop;
    bool gap = false;
    for (std::size_t k = first; k <= last; ++k) {
        any |= hist_[k].flags;
        all &= hist_[k].flags;
        gap = gap || (hist_[k].infl & INFL_GAP);
    }
    o.flags = (any & ~prop) | (all & prop);
    if (smoothed_) o.flags |= AIDNAV_F_SMOOTHED | (gap ? static_cast<uint32_t>(AIDNAV_F_GAP) : 0u);
    return o;
}

/*
 * §7 RTS (Gelb 1974, Table 5.2-2), backwards from x_s(N-1) = x_f(N-1):
 *   x_p = F x_f(k),  P_p = F P_f(k) F' + Q           (F, Q into step k+1)
 *   C   = P_f F' P_p^-1   computed as C' = P_p^-1 (F P_f) by an LLT solve
 *   x_s(k) = x_f(k) + C (x_s(k+1) - x_p),  P_s(k) = P_f(k) + C (P_s(k+1) - P_p) C'
 * in place: step k still holds x_f(k), P_f(k); step k+1 already x_s, P_s.
 */
Status Oracle::smooth() {
    if (!init_ || smoothed_) return OR_E_STATE;
    const std::size_t N = hist_.size();
    for (std::size_t k = N - 1; k-- > 0;) {
        Transition tr;
        transition_into(k + 1, &tr);
        Step &f = hist_[k];
        const Step &s1 = hist_[k + 1];
        const Vec7 xp = tr.F * f.x;
        Mat7 Pp = tr.F * f.P * tr.F.transpose() + tr.Q;
        symmetrize(Pp);
        const Eigen::LLT<Mat7> llt(Pp);
        if (llt.info() != Eigen::Success) return OR_E_NUMERIC;
        const Mat7 Ct = llt.solve(tr.F * f.P);
        const Mat7 C = Ct.transpose();
        f.x = f.x + C * (s1.x - xp);
        f.P = f.P + C * (s1.P - Pp) * C.transpose();
        symmetrize(f.P);
    }
    smoothed_ = true;
    return OR_OK;
}

}  // namespace nav7o
