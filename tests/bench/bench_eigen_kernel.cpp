/*
 * bench_eigen_kernel.cpp — benchmark peer of bench_kernel.c: the same
 * problem (the 7-state model at constant velocity, 0.1 s epochs, a heading
 * update every epoch, a gated 2-row position fix every 10th epoch, forward
 * filter + RTS with smoothed covariances, smoothed estimates read in time
 * order) written the textbook way with fixed-size Eigen 3.4 matrices:
 * dense F P F' + Q, dense Joseph updates, LLT solves, and the history kept
 * in a std::vector reserved before the run (as every peer library does).
 * F and Q are formed once (constant velocity) with nav7_transition, so the
 * peer does strictly less model work than aidnav's kernel.
 * usage: bench_eigen_kernel EPOCHS   -> one JSON line on stdout
 */
#include <Eigen/Dense>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <cstdio>
#include <vector>
#include <sys/resource.h>

extern "C" {
#include "nav7.h"
}
#include "bench_util.h"

using M7 = Eigen::Matrix<double, 7, 7>;
using V7 = Eigen::Matrix<double, 7, 1>;


struct Step { V7 x; M7 P; };


int main(int argc, char **argv) {
    if (argc != 2) { std::fprintf(stderr, "usage: bench_eigen_kernel EPOCHS\n"); return 2; }
    const long n = std::atol(argv[1]);
    const double dt = 0.1, v = 2.0, psi = 0.7854;
    nav7_params_t par; nav7_const_t mc; lkf_sparse_t Fs; double Qp[28], u0[7], x0[7], P0[49];
    const double p0[2] = {0, 0}, sw[2] = {1.3, 1.3};
    nav7_params_default(&par); nav7_const_init(&mc, &par);
    const double du[3] = {(double)(float)(v * std::cos(psi) * dt), (double)(float)(v * std::sin(psi) * dt), 0.0};
    nav7_transition(&mc, nullptr, (double)(float)dt, du, 0.0, &Fs, Qp, u0);
    nav7_initial(&mc, p0, sw, psi, x0, P0);
    M7 F = M7::Zero(), Q;
    for (int e = 0; e < Fs.nnz; e++) F(Fs.row[e], Fs.col[e]) = Fs.val[e];
    for (int i = 0, q = 0; i < 7; i++) for (int j = i; j < 7; j++, q++) Q(i, j) = Q(j, i) = Qp[q];
    V7 u = Eigen::Map<V7>(u0), x = Eigen::Map<V7>(x0);
    M7 P = Eigen::Map<Eigen::Matrix<double, 7, 7, Eigen::RowMajor>>(P0);
    Eigen::Matrix<double, 1, 7> hh = Eigen::Matrix<double, 1, 7>::Zero();
    hh(NAV7_PSI) = 1; hh(NAV7_CPSI) = 1;
    Eigen::Matrix<double, 2, 7> Hf = Eigen::Matrix<double, 2, 7>::Zero();
    Hf(0, NAV7_PN) = 1; Hf(0, NAV7_CN) = 1; Hf(1, NAV7_PE) = 1; Hf(1, NAV7_CE) = 1;
    const double rh = par.compass_white_sigma * par.compass_white_sigma;
    const Eigen::Matrix2d Rf = Eigen::Matrix2d::Identity() * 1.69;
    const M7 I = M7::Identity();
    std::vector<Step> hist(n);
    long accepted = 0;
    auto t0 = std::chrono::steady_clock::now();
    for (long k = 0; k < n; k++) {
        const double tt = (double)k * dt;
        if (k > 0) { x = F * x + u; P = F * P * F.transpose() + Q; }
        {   /* heading, Joseph form */
            const double z = psi + 0.0175 * bench_nrand();
            const V7 PHt = P * hh.transpose();
            const double S = (hh * PHt)(0, 0) + rh;
            const V7 K = PHt / S;
            x += K * (z - (hh * x)(0, 0));
            const M7 A = I - K * hh;
            P = A * P * A.transpose() + K * rh * K.transpose();
        }
        if (k % 10 == 0) {
            const Eigen::Vector2d z(v * tt * std::cos(psi) + 1.5 * bench_nrand(), v * tt * std::sin(psi) + 1.5 * bench_nrand());
            const Eigen::Vector2d nu = z - Hf * x;
            const Eigen::Matrix2d S = Hf * P * Hf.transpose() + Rf;
            Eigen::LLT<Eigen::Matrix2d> llt(S);
            if (nu.dot(llt.solve(nu)) < 13.8155) {
                const Eigen::Matrix<double, 7, 2> K = llt.solve(Hf * P).transpose();
                x += K * nu;
                const M7 A = I - K * Hf;
                P = A * P * A.transpose() + K * Rf * K.transpose();
                accepted++;
            }
        }
        hist[k].x = x; hist[k].P = P;
    }
    auto t1 = std::chrono::steady_clock::now();
    /* RTS */
    V7 xs = hist[n - 1].x; M7 Ps = hist[n - 1].P;
    for (long k = n - 2; k >= 0; k--) {
        const V7 &xf = hist[k].x; const M7 &Pf = hist[k].P;
        const V7 xp = F * xf + u;
        const M7 Pp = F * Pf * F.transpose() + Q;
        const M7 C = Eigen::LLT<M7>(Pp).solve(F * Pf).transpose();
        xs = xf + C * (xs - xp);
        Ps = Pf + C * (Ps - Pp) * C.transpose();
        hist[k].x = xs; hist[k].P = Ps;
    }
    auto t2 = std::chrono::steady_clock::now();
    double sink = 0;
    for (long k = 0; k < n; k++) sink += hist[k].x(0) + hist[k].P(0, 0);
    auto t3 = std::chrono::steady_clock::now();
    
    const double s = std::chrono::duration<double>(t3 - t0).count();
    std::printf("{\"epochs\": %ld, \"forward_s\": %.4f, \"smooth_s\": %.4f, \"epochs_per_s\": %.1f, "
                "\"history_bytes_per_epoch\": %zu, \"peak_rss_kb\": %ld, \"fixes_accepted\": %ld, \"sink\": %.6g}\n",
                n, std::chrono::duration<double>(t1 - t0).count(), std::chrono::duration<double>(t2 - t1).count(),
                (double)n / s, sizeof(Step), bench_peak_rss_kb(), accepted, sink);
    return 0;
}
