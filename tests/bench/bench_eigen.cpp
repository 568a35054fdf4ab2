/*
 * bench_eigen.cpp — the Eigen oracle (tests/oracle/nav7_oracle.hpp) as the
 * benchmark peer of the C core: forward filter + RTS with smoothed
 * covariances on the benchmark problem of issue 2:
 *   0.1 s epochs, constant velocity (2 m/s, heading 45 deg), every epoch an
 *   MRU, a DVL and a compass sample (a heading update), a position fix every
 *   10th epoch; N epochs (argument, default 1e6).
 * The oracle keeps its per-step history (x, P, transition data; ~550 bytes
 * a step) in a std::vector reserved before the run — an in-memory
 * history, where the C core streams fixed-size records to its storage.
 * Prints one JSON line: {"eigen_epochs_per_s": ..., "epochs": ..., ...}.
 * Built -O2 -DNDEBUG without the malloc guard (mk/oracle.mk).
 */
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "../oracle/nav7_oracle.hpp"

int main(int argc, char **argv) {
    long long N = 1000000;
    if (argc > 2 || (argc == 2 && (!std::strcmp(argv[1], "-h") || !std::strcmp(argv[1], "--help")))) {
        std::fprintf(stderr, "usage: bench_eigen [EPOCHS]   (default 1000000; prints one JSON line)\n");
        return argc == 2 ? 0 : 2;
    }
    if (argc == 2) {
        char *end = nullptr;
        N = std::strtoll(argv[1], &end, 10);
        if (!end || *end || N < 2 || N > 100000000LL) {
            std::fprintf(stderr, "bench_eigen: EPOCHS must be an integer in [2, 1e8], got '%s'\n", argv[1]);
            return 2;
        }
    }
    aidnav_config_t cfg;
    nav7o::default_config(&cfg);
    const double kPi = 3.14159265358979323846, lat0 = 60.0 * kPi / 180.0, lon0 = 5.0 * kPi / 180.0;
    const double psi = 45.0 * kPi / 180.0, v = 2.0;
    double RM, RN;
    nav7o::wgs84_radii(lat0, &RM, &RN);
    const double Om = 7.292115e-5;
    /* deterministic small measurement noise (an LCG), so updates do work */
    uint64_t lcg = 12345;
    auto noise = [&lcg]() {
        lcg = lcg * 6364136223846793005ULL + 1442695040888963407ULL;
        return static_cast<double>(lcg >> 11) * (1.0 / 9007199254740992.0) - 0.5;
    };

    nav7o::Oracle o(cfg, static_cast<std::size_t>(N));
    const auto t0 = std::chrono::steady_clock::now();
    for (long long n = 0; n < N; ++n) {
        const int64_t t = 1000000 + n * 100000;
        const double tn = static_cast<double>(n) * 0.1;
        aidnav_attitude_in_t a = {t, 0.0, 0.0, {Om * std::cos(lat0), 0.0, -Om * std::sin(lat0)}};
        aidnav_dvl_in_t d = {t, {v, 0.0, 0.0}, 1};
        aidnav_heading_in_t h = {t, psi + 0.01 * noise()};
        o.attitude(a);
        o.dvl(d);
        o.heading(h);
        if (n % 10 == 0) {
            const double north = v * std::cos(psi) * tn + 2.0 * noise();
            const double east = v * std::sin(psi) * tn + 2.0 * noise();
            aidnav_fix_in_t f = {t, lat0 + north / RM, lon0 + east / (RN * std::cos(lat0)), 0.0, 100.0, 0.0, 0.0};
            o.fix(f, nullptr);
        }
    }
    const auto t1 = std::chrono::steady_clock::now();
    if (o.smooth() != nav7o::OR_OK) {
        std::fprintf(stderr, "bench_eigen: smoothing failed\n");
        return 1;
    }
    const auto t2 = std::chrono::steady_clock::now();
    /* use the smoothed result (and keep the work from being optimised away) */
    double check = 0.0;
    for (std::size_t k = 0; k < o.steps(); ++k) check += o.P(k)(0, 0) + o.x(k)(0);
    const double fwd = std::chrono::duration<double>(t1 - t0).count();
    const double rts = std::chrono::duration<double>(t2 - t1).count();
    std::printf("{\"eigen_epochs_per_s\": %.1f, \"epochs\": %lld, \"steps\": %zu, \"forward_s\": %.4f, "
                "\"smooth_s\": %.4f, \"history_bytes\": %zu, \"checksum\": %.9g}\n",
                static_cast<double>(N) / (fwd + rts), N, o.steps(), fwd, rts, o.history_bytes(), check);
    return std::isfinite(check) ? 0 : 1;
}
