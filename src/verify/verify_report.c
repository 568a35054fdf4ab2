/*
 * verify_report.c — Table 3 statistics and the reports.
 *
 * Per paired object and solution: offset d = x_b - x_a (north, east), its
 * theoretical covariance S = C_a + C_b - X - X' with X = Cov(x_a, x_b) =
 * J_a Cov(e_a, e_b) J_b' from the solution errors' cross-covariance
 * (verify_pair_cov): raw, the colored fix and compass errors of the [raw]
 * model (exp(-dt/T)); smoothed, aidnav-smooth --cross-cov's rows (the RTS
 * cross-covariance G_a...G_{b-1} P_s(b)); filtered, independent (the
 * paper's assumption throughout: X = 0), 1 sigma per axis sqrt(S_nn),
 * sqrt(S_ee).  As the paper:
 * an offset below the resolution r is written "< r" and averaged as r/2;
 * an axis offset is "inside" when |d| <= its sigma (68.27 % expected for a
 * normal error); the binomial 95 % band of that count for 2 x pairs axes.
 * Magnitudes: |d| against R = sqrt(trace S), whose exact probability for
 * the actual 2-D S is verify_p_within_radius (63.2 % for a circular S,
 * 68.3 % for a degenerate one).
 */
#include "verify_report.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define DEG (M_PI / 180.0)
#define P_AXIS 0.682689492137086

static double binom_cdf(int k, int n, double p)
{
    /* P(X <= k), summed in logs */
    double s = 0;
    for (int i = 0; i <= k && i <= n; i++)
        s += exp(lgamma(n + 1.0) - lgamma(i + 1.0) - lgamma(n - i + 1.0) + i * log(p) + (n - i) * log1p(-p));
    return s;
}

static void binom_band(int n, double p, int *lo, int *hi)
{
    /* smallest lo with P(X < lo) <= 2.5 % < P(X <= lo); hi likewise above */
    int k;
    for (k = 0; k <= n && binom_cdf(k, n, p) <= 0.025; k++) {}
    *lo = k;
    for (k = n; k >= 0 && 1.0 - binom_cdf(k - 1, n, p) <= 0.025; k--) {}
    *hi = k;
}

static const verify_truth_t *truth_of(const verify_report_t *R, const verify_object_t *b)
{
    if (!R->truth || R->ntruth <= 0) return NULL;
    for (long t = 0; t < R->ntruth; t++)
        if (!strcmp(R->truth[t].id, b->id)) return &R->truth[t];
    if (!b->auto_id || !isfinite(b->n)) return NULL;
    /* an automatically named object: the nearest truth within 20 m */
    const verify_truth_t *best = NULL;
    double bd = 20.0;
    for (long t = 0; t < R->ntruth; t++) {
        double d = hypot(R->truth[t].n - b->n, R->truth[t].e - b->e);
        if (d < bd) { bd = d; best = &R->truth[t]; }
    }
    return best;
}

int verify_pair_cov(const verify_report_t *R, int s, const verify_object_t *b, double C[3], int *src)
{
    const verify_pickobs_t *pa = &R->po[b->pair_a], *pb = &R->po[b->pair_b];
    const verify_obs_t *A = &pa->obs[s], *B = &pb->obs[s];
    int dummy;
    if (!src) src = &dummy;
    *src = 0;
    if (!A->ok || !B->ok) return -1;
    C[0] = A->C[0] + B->C[0];
    C[1] = A->C[1] + B->C[1];
    C[2] = A->C[2] + B->C[2];
    double X9[9];
    const double *X = NULL;
    if (s == SOL_RAW && R->cfg->raw_cross_cov > 0) {
        verify_raw_xcov(R->cfg, (double)(pb->pick.utime - pa->pick.utime) * 1e-6, X9);
        X = X9;
    } else if (s == SOL_SMOOTHED && R->xcov) {
        const verify_xcov_t *x = verify_xcov_find(R->xcov, pa->pick.utime, pb->pick.utime);
        if (!x) { *src = -2; return 0; }
        X = x->X;
    }
    if (!X) return 0;
    double J[4];
    verify_obs_crosscov(A, B, X, J);
    double D[3] = {C[0] - 2 * J[0], C[1] - J[1] - J[2], C[2] - 2 * J[3]};
    if (!(D[0] > 0 && D[2] > 0 && D[0] * D[2] - D[1] * D[1] > 0)) { *src = -1; return 0; }
    C[0] = D[0];
    C[1] = D[1];
    C[2] = D[2];
    *src = 1;
    return 0;
}

void verify_report_compute(verify_report_t *R)
{
    double r = R->cfg->resolution;
    for (int s = 0; s < SOL_N; s++) {
        verify_solstats_t *S = &R->st[s];
        memset(S, 0, sizeof *S);
        double sq_n = 0, sq_e = 0, sg_n = 0, sg_e = 0, nz = 0;
        for (size_t o = 0; o < R->nobj; o++) {
            const verify_object_t *b = &R->obj[o];
            if (b->pair_a < 0) continue;
            const verify_obs_t *A = &R->po[b->pair_a].obs[s], *B = &R->po[b->pair_b].obs[s];
            double C[3];
            int src;
            if (verify_pair_cov(R, s, b, C, &src)) continue;
            double dn = B->n - A->n, de = B->e - A->e;
            double sn = sqrt(C[0]), se = sqrt(C[2]);
            S->npairs++;
            S->xcov_used += src == 1;
            S->xcov_not_pd += src == -1;
            S->xcov_missing += src == -2;
            S->avg_n += fabs(dn) < r ? r / 2 : fabs(dn);
            S->avg_e += fabs(de) < r ? r / 2 : fabs(de);
            S->avg_sig_n += sn;
            S->avg_sig_e += se;
            S->within += (fabs(dn) <= sn) + (fabs(de) <= se);
            double R2 = sqrt(C[0] + C[2]);
            S->mag_within += hypot(dn, de) <= R2;
            S->mag_expected += verify_p_within_radius(C, R2);
            sq_n += dn * dn; sq_e += de * de;
            sg_n += C[0]; sg_e += C[2];
            nz += dn * dn / C[0] + de * de / C[2];
        }
        S->axes = 2 * S->npairs;
        S->p_axis = P_AXIS;
        if (S->npairs) {
            S->avg_n /= S->npairs; S->avg_e /= S->npairs;
            S->avg_sig_n /= S->npairs; S->avg_sig_e /= S->npairs;
            S->rms_n = sqrt(sq_n / S->npairs); S->rms_e = sqrt(sq_e / S->npairs);
            S->rms_sig_n = sqrt(sg_n / S->npairs); S->rms_sig_e = sqrt(sg_e / S->npairs);
            S->nrms = sqrt(nz / S->axes);
            binom_band(S->axes, P_AXIS, &S->band_lo, &S->band_hi);
        }
        /* truth: every observation of an object with a true position */
        double en = 0, ee = 0, pn = 0, pe = 0;
        for (size_t o = 0; o < R->nobj; o++) {
            const verify_truth_t *t = truth_of(R, &R->obj[o]);
            if (!t) continue;
            for (int k = 0; k < R->obj[o].nobs; k++) {
                const verify_obs_t *ob = &R->po[R->obj[o].obs[k]].obs[s];
                if (!ob->ok) continue;
                en += (ob->n - t->n) * (ob->n - t->n);
                ee += (ob->e - t->e) * (ob->e - t->e);
                pn += ob->C[0];
                pe += ob->C[2];
                S->ntruth++;
            }
        }
        if (S->ntruth) {
            S->truth_rms_n = sqrt(en / S->ntruth); S->truth_rms_e = sqrt(ee / S->ntruth);
            S->truth_pred_n = sqrt(pn / S->ntruth); S->truth_pred_e = sqrt(pe / S->ntruth);
        }
    }
    double a_raw = (R->st[SOL_RAW].avg_n + R->st[SOL_RAW].avg_e) / 2;
    double a_sm = (R->st[R->best_sol].avg_n + R->st[R->best_sol].avg_e) / 2;
    R->improvement = a_sm > 0 ? a_raw / a_sm : NAN;
}

static void cell(char *buf, size_t n, double d, double sig, double r, int md)
{
    if (fabs(d) < r) snprintf(buf, n, "< %.1f", r);
    else if (fabs(d) > sig) snprintf(buf, n, md ? "**%.1f**" : "%.1f*", fabs(d));
    else snprintf(buf, n, "%.1f", fabs(d));
}

/* One row per paired object: |offset| N, E raw; N, E smoothed; sigma N, E raw; smoothed. */
static void table(const verify_report_t *R, FILE *f, int md, int sol_b)
{
    double r = R->cfg->resolution;
    const char *nb = verify_sol_name[sol_b];
    if (md) {
        fprintf(f, "| Object | raw N | raw E | %s N | %s E | sigma raw N | sigma raw E | sigma %s N | sigma %s E |\n",
                nb, nb, nb, nb);
        fprintf(f, "|---|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    } else {
        fprintf(f, "%-14s %-23s %-23s %-21s %-21s\n", "", "offset prior to", "offset after",
                "theoretical 1 sigma", "theoretical 1 sigma");
        fprintf(f, "%-14s %-23s %-23s %-21s %-21s\n", "", "filtering (m)", nb, "prior to filtering", nb);
        fprintf(f, "%-14s %11s %11s %11s %11s %10s %10s %10s %10s\n", "object", "north", "east", "north",
                "east", "north", "east", "north", "east");
    }
    for (size_t o = 0; o < R->nobj; o++) {
        const verify_object_t *b = &R->obj[o];
        if (b->pair_a < 0) continue;
        char c[4][32];
        double sg[4];
        for (int k = 0; k < 2; k++) {
            int s = k == 0 ? SOL_RAW : sol_b;
            const verify_obs_t *A = &R->po[b->pair_a].obs[s], *B = &R->po[b->pair_b].obs[s];
            double C[3];
            if (verify_pair_cov(R, s, b, C, NULL)) {
                snprintf(c[2 * k], sizeof c[0], "-");
                snprintf(c[2 * k + 1], sizeof c[0], "-");
                sg[2 * k] = sg[2 * k + 1] = NAN;
                continue;
            }
            double sn = sqrt(C[0]), se = sqrt(C[2]);
            cell(c[2 * k], sizeof c[0], B->n - A->n, sn, r, md);
            cell(c[2 * k + 1], sizeof c[0], B->e - A->e, se, r, md);
            sg[2 * k] = sn;
            sg[2 * k + 1] = se;
        }
        if (md)
            fprintf(f, "| %s | %s | %s | %s | %s | %.2f | %.2f | %.2f | %.2f |\n", b->id, c[0], c[1], c[2], c[3],
                    sg[0], sg[1], sg[2], sg[3]);
        else
            fprintf(f, "%-14.14s %11s %11s %11s %11s %10.2f %10.2f %10.2f %10.2f\n", b->id, c[0], c[1], c[2],
                    c[3], sg[0], sg[1], sg[2], sg[3]);
    }
    const verify_solstats_t *A = &R->st[SOL_RAW], *B = &R->st[sol_b];
    if (md)
        fprintf(f, "| Average | %.2f | %.2f | %.2f | %.2f | %.2f | %.2f | %.2f | %.2f |\n", A->avg_n, A->avg_e,
                B->avg_n, B->avg_e, A->avg_sig_n, A->avg_sig_e, B->avg_sig_n, B->avg_sig_e);
    else
        fprintf(f, "%-14s %11.2f %11.2f %11.2f %11.2f %10.2f %10.2f %10.2f %10.2f\n", "average", A->avg_n,
                A->avg_e, B->avg_n, B->avg_e, A->avg_sig_n, A->avg_sig_e, B->avg_sig_n, B->avg_sig_e);
}

static void stat_lines(const verify_report_t *R, FILE *f, const char *pre)
{
    for (int s = 0; s < SOL_N; s++) {
        const verify_solstats_t *S = &R->st[s];
        if (!S->npairs) continue;
        fprintf(f, "%s%-8s inside 1 sigma: %d of %d axis offsets (%.0f %%; expected %.1f %%, binomial 95 %% "
                "band %d..%d: %s); magnitudes inside sqrt(trace): %d of %d (expected %.1f for these "
                "covariances); RMS offset / RMS sigma: north %.2f, east %.2f (normalised RMS %.2f)\n",
                pre, verify_sol_name[s], S->within, S->axes, 100.0 * S->within / S->axes, 100 * S->p_axis,
                S->band_lo, S->band_hi, S->within >= S->band_lo && S->within <= S->band_hi ? "inside" : "OUTSIDE",
                S->mag_within, S->npairs, S->mag_expected, S->rms_n / S->rms_sig_n, S->rms_e / S->rms_sig_e,
                S->nrms);
    }
    for (int s = 0; s < SOL_N; s++) {
        const verify_solstats_t *S = &R->st[s];
        if (!S->npairs) continue;
        if (S->xcov_used || S->xcov_missing || S->xcov_not_pd)
            fprintf(f, "%s%-8s offset sigma with the two observations' cross-covariance (%s): %d of %d pairs"
                    "%s%s\n", pre, verify_sol_name[s], s == SOL_RAW ? "[raw] Markov model" : "--cross-cov",
                    S->xcov_used, S->npairs, S->xcov_missing ? " (the rest: no row, independent)" : "",
                    S->xcov_not_pd ? "; some cross terms not positive definite: taken as independent" : "");
        else
            fprintf(f, "%s%-8s offset sigma: the two observations taken as independent\n", pre,
                    verify_sol_name[s]);
    }
    for (int s = 0; s < SOL_N; s++) {
        const verify_solstats_t *S = &R->st[s];
        if (!S->ntruth) continue;
        fprintf(f, "%s%-8s against the true object positions (%d observations): RMS north %.2f m, east %.2f m; "
                "predicted by the covariances %.2f, %.2f (ratio %.2f, %.2f)\n",
                pre, verify_sol_name[s], S->ntruth, S->truth_rms_n, S->truth_rms_e, S->truth_pred_n,
                S->truth_pred_e, S->truth_rms_n / S->truth_pred_n, S->truth_rms_e / S->truth_pred_e);
    }
}

void verify_report_print(const verify_report_t *R, FILE *f)
{
    int paired = R->st[SOL_RAW].npairs;
    fprintf(f, "Table 3: object observation offsets, %d objects mapped twice >= %.0f s apart "
            "(raw = fixes + compass; %s = %s)\n\n", paired, R->cfg->min_separation, verify_sol_name[R->best_sol],
            R->best_sol == SOL_SMOOTHED ? "NAV_SMOOTHED" : "NAV_FILTERED");
    table(R, f, 0, R->best_sol);
    fprintf(f, "\n(* offset exceeds its 1 sigma; < r: below the resolution r = %.1f m, averaged as r/2)\n",
            R->cfg->resolution);
    fprintf(f, "average offset raw / %s: %.2f (north and east averaged)\n", verify_sol_name[R->best_sol],
            R->improvement);
    stat_lines(R, f, "");
    if (R->best_sol == SOL_SMOOTHED && R->st[SOL_FILTERED].npairs)
        fprintf(f, "filtered averages: north %.2f m, east %.2f m (sigma %.2f, %.2f)\n", R->st[SOL_FILTERED].avg_n,
                R->st[SOL_FILTERED].avg_e, R->st[SOL_FILTERED].avg_sig_n, R->st[SOL_FILTERED].avg_sig_e);
}

void verify_report_summary(const verify_report_t *R, FILE *f)
{
    long unpaired = 0;
    for (size_t o = 0; o < R->nobj; o++) unpaired += R->obj[o].pair_a < 0;
    fprintf(f, "aidnav-verify: %zu picks georeferenced, %ld bad lines skipped, %ld outside the navigation, "
            "%ld without raw solution, %ld in turns; %zu objects (%ld unpaired); association: %ld unlabelled, "
            "%ld links, %ld conflicts\n", R->npo, R->bad_lines, R->outside_nav, R->raw_missing, R->picks_in_turns,
            R->nobj, unpaired, R->assoc.unlabelled, R->assoc.assoc_links, R->assoc.assoc_conflicts);
    if (R->navstats.bad_spans || R->rawstats.bad_spans || R->navstats.undecodable || R->rawstats.undecodable)
        fprintf(f, "aidnav-verify: damaged input: NAV log %llu bad spans, %llu undecodable; mission logs %llu bad "
                "spans, %llu undecodable\n", (unsigned long long)R->navstats.bad_spans,
                (unsigned long long)R->navstats.undecodable, (unsigned long long)R->rawstats.bad_spans,
                (unsigned long long)R->rawstats.undecodable);
    if (R->coverage_done)
        fprintf(f, "aidnav-verify: coverage: %zu segments, %zu passes, %zu footprints, %ld overlapping segment "
                "pairs in %zu pass pairs (%ld narrow-phase tests); covered %.0f m2, %.1f %% seen twice or more, "
                "holidays %.0f m2 (%.1f s)\n", R->cv->nseg, R->cv->npass, R->cv->nfp, R->cv->seg_pairs,
                R->cv->npp, R->cv->narrow_tests, R->cv->covered_m2,
                R->cv->covered_m2 > 0 ? 100 * R->cv->twice_m2 / R->cv->covered_m2 : 0.0, R->cv->holiday_m2,
                R->coverage_s);
}

/* JSON string contents of s (quotes, backslashes and control characters
 * escaped); one of four rotating buffers, enough for one fprintf. */
static const char *js(const char *s)
{
    static char buf[4][4200];
    static int k;
    char *o = buf[k = (k + 1) % 4], *end = o + sizeof buf[0] - 8;
    char *q = o;
    for (; *s && q < end; s++) {
        unsigned char ch = (unsigned char)*s;
        if (ch == '"' || ch == '\\') { *q++ = '\\'; *q++ = (char)ch; }
        else if (ch < 0x20) q += sprintf(q, "\\u%04x", ch);
        else *q++ = (char)ch;
    }
    *q = '\0';
    return o;
}

static void json_obs(FILE *f, const verify_obs_t *o, double lat0, double lon0)
{
    double la, lo;
    verify_local_to_latlon(lat0, lon0, o->n, o->e, &la, &lo);
    fprintf(f, "{\"north_m\":%.4f,\"east_m\":%.4f,\"latitude_deg\":%.9f,\"longitude_deg\":%.9f,"
            "\"cov_m2\":[%.6g,%.6g,%.6g],\"heading_deg\":%.3f}", o->n, o->e, la, lo, o->C[0], o->C[1], o->C[2],
            fmod(o->psi / DEG + 360, 360));
}

static int write_json(const verify_report_t *R, FILE *f)
{
    double r = R->cfg->resolution;
    fprintf(f, "{\n \"tool\": \"aidnav-verify\",\n \"nav\": \"%s\",\n \"picks\": \"%s\",\n", js(R->nav_path),
            js(R->picks_path));
    fprintf(f, " \"origin\": {\"latitude_deg\": %.9f, \"longitude_deg\": %.9f},\n", R->lat0, R->lon0);
    fprintf(f, " \"min_separation_s\": %g,\n \"resolution_m\": %g,\n \"heading_sigma_override_deg\": %g,\n",
            R->cfg->min_separation, r, R->cfg->heading_sigma / DEG);
    fprintf(f, " \"best_solution\": \"%s\",\n", verify_sol_name[R->best_sol]);
    fprintf(f, " \"cross_covariance\": {\"raw\": \"%s\", \"filtered\": \"independent\", \"smoothed\": ",
            R->cfg->raw_cross_cov > 0 ? "markov" : "independent");
    if (R->xcov) fprintf(f, "{\"file\": \"%s\", \"rows\": %zu, \"bad_lines\": %ld}},\n", js(R->xcov_path), R->xcov->n,
                         R->xcov_bad);
    else fprintf(f, "\"independent\"},\n");
    fprintf(f, " \"input\": {\"picks_georeferenced\": %zu, \"bad_lines\": %ld, \"outside_navigation\": %ld, "
            "\"without_raw\": %ld, \"in_turns\": %ld, \"fixes\": %zu, \"headings\": %zu, \"filtered\": %zu, "
            "\"smoothed\": %zu, \"nav_bad_spans\": %llu, \"nav_undecodable\": %llu, \"mission_bad_spans\": %llu, "
            "\"mission_undecodable\": %llu, \"truth_bad_lines\": %ld},\n",
            R->npo, R->bad_lines, R->outside_nav, R->raw_missing, R->picks_in_turns, R->nfix, R->nhdg, R->nfilt,
            R->nsmooth, (unsigned long long)R->navstats.bad_spans, (unsigned long long)R->navstats.undecodable,
            (unsigned long long)R->rawstats.bad_spans, (unsigned long long)R->rawstats.undecodable, R->truth_bad);
    fprintf(f, " \"association\": {\"unlabelled\": %ld, \"links\": %ld, \"conflicts\": %ld},\n",
            R->assoc.unlabelled, R->assoc.assoc_links, R->assoc.assoc_conflicts);
    fprintf(f, " \"objects\": [\n");
    for (size_t o = 0; o < R->nobj; o++) {
        const verify_object_t *b = &R->obj[o];
        double la = NAN, lo = NAN;
        if (isfinite(b->n)) verify_local_to_latlon(R->lat0, R->lon0, b->n, b->e, &la, &lo);
        if (isfinite(b->n))
            fprintf(f, "  {\"id\": \"%s\", \"automatic_id\": %s, \"north_m\": %.4f, \"east_m\": %.4f, "
                    "\"latitude_deg\": %.9f, \"longitude_deg\": %.9f,\n   \"observations\": [", js(b->id),
                    b->auto_id ? "true" : "false", b->n, b->e, la, lo);
        else
            fprintf(f, "  {\"id\": \"%s\", \"automatic_id\": %s, \"north_m\": null, \"east_m\": null, "
                    "\"latitude_deg\": null, \"longitude_deg\": null,\n   \"observations\": [", js(b->id),
                    b->auto_id ? "true" : "false");
        for (int k = 0; k < b->nobs; k++) {
            const verify_pickobs_t *p = &R->po[b->obs[k]];
            fprintf(f, "%s\n    {\"line\": %d, \"utime\": %lld, \"pass\": %d, \"side\": \"%s\", \"label\": \"%s\"",
                    k ? "," : "", p->pick.line, (long long)p->pick.utime, p->pass,
                    p->pick.side < 0 ? "port" : "starboard", js(p->pick.id));
            for (int s = 0; s < SOL_N; s++) {
                fprintf(f, ", \"%s\": ", verify_sol_name[s]);
                if (p->obs[s].ok) json_obs(f, &p->obs[s], R->lat0, R->lon0);
                else fprintf(f, "null");
            }
            fprintf(f, "}");
        }
        fprintf(f, "],\n   \"passes_over\": [");
        int first = 1;
        for (int k = 0; k < b->npass; k++) {
            int picked = 0;
            for (int q = 0; q < b->nobs; q++) picked |= R->po[b->obs[q]].pass == b->passes[k];
            fprintf(f, "%s{\"pass\": %d, \"utime\": %lld, \"picked\": %s}", first ? "" : ", ", b->passes[k],
                    (long long)b->pass_times[k], picked ? "true" : "false");
            first = 0;
        }
        fprintf(f, "],\n   \"pair\": ");
        if (b->pair_a < 0) {
            fprintf(f, "null, \"unpaired\": \"%s\"}%s\n", b->unpaired ? b->unpaired : "", o + 1 < R->nobj ? "," : "");
            continue;
        }
        const verify_pickobs_t *A = &R->po[b->pair_a], *B = &R->po[b->pair_b];
        fprintf(f, "{\"utime_a\": %lld, \"utime_b\": %lld, \"separation_s\": %.1f, \"pass_a\": %d, \"pass_b\": %d, "
                "\"opposite\": %s", (long long)A->pick.utime, (long long)B->pick.utime,
                (double)(B->pick.utime - A->pick.utime) * 1e-6, A->pass, B->pass,
                cos(A->obs[R->best_sol].psi - B->obs[R->best_sol].psi) < 0 ? "true" : "false");
        for (int s = 0; s < SOL_N; s++) {
            const verify_obs_t *a = &A->obs[s], *bb = &B->obs[s];
            double C[3];
            int src;
            if (verify_pair_cov(R, s, b, C, &src)) {
                fprintf(f, ",\n    \"%s\": null", verify_sol_name[s]);
                continue;
            }
            double dn = bb->n - a->n, de = bb->e - a->e;
            double sn = sqrt(C[0]), se = sqrt(C[2]), R2 = sqrt(C[0] + C[2]);
            fprintf(f, ",\n    \"%s\": {\"offset_north_m\": %.4f, \"offset_east_m\": %.4f, \"sigma_north_m\": %.4f, "
                    "\"sigma_east_m\": %.4f, \"cov_m2\": [%.6g, %.6g, %.6g], \"below_resolution_north\": %s, "
                    "\"below_resolution_east\": %s, \"exceeds_north\": %s, \"exceeds_east\": %s, "
                    "\"magnitude_m\": %.4f, \"radius_m\": %.4f, \"p_within_radius\": %.12f, "
                    "\"cross_cov\": \"%s\"}",
                    verify_sol_name[s], dn, de, sn, se, C[0], C[1], C[2], fabs(dn) < r ? "true" : "false",
                    fabs(de) < r ? "true" : "false", fabs(dn) > sn ? "true" : "false",
                    fabs(de) > se ? "true" : "false", hypot(dn, de), R2, verify_p_within_radius(C, R2),
                    src == 1 ? "applied" : src == -1 ? "not positive definite: independent"
                    : src == -2 ? "no row: independent" : "independent");
        }
        fprintf(f, "}}%s\n", o + 1 < R->nobj ? "," : "");
    }
    fprintf(f, " ],\n \"summary\": {\n");
    for (int s = 0; s < SOL_N; s++) {
        const verify_solstats_t *S = &R->st[s];
        fprintf(f, "  \"%s\": {\"pairs\": %d, \"average_offset_north_m\": %.4f, \"average_offset_east_m\": %.4f, "
                "\"average_sigma_north_m\": %.4f, \"average_sigma_east_m\": %.4f, \"within_1sigma\": %d, "
                "\"axis_offsets\": %d, \"expected_fraction\": %.6f, \"binomial95\": [%d, %d], "
                "\"within_band\": %s, \"magnitude_within\": %d, \"magnitude_expected\": %.4f, "
                "\"rms_offset_north_m\": %.4f, \"rms_offset_east_m\": %.4f, \"rms_sigma_north_m\": %.4f, "
                "\"rms_sigma_east_m\": %.4f, \"normalized_rms\": %.4f, \"cross_cov_pairs\": %d, "
                "\"cross_cov_missing\": %d, \"cross_cov_not_pd\": %d",
                verify_sol_name[s], S->npairs, S->avg_n, S->avg_e, S->avg_sig_n, S->avg_sig_e, S->within, S->axes,
                S->p_axis, S->band_lo, S->band_hi,
                S->npairs && S->within >= S->band_lo && S->within <= S->band_hi ? "true" : "false", S->mag_within,
                S->mag_expected, S->rms_n, S->rms_e, S->rms_sig_n, S->rms_sig_e, S->nrms, S->xcov_used,
                S->xcov_missing, S->xcov_not_pd);
        if (S->ntruth)
            fprintf(f, ", \"truth\": {\"observations\": %d, \"rms_north_m\": %.4f, \"rms_east_m\": %.4f, "
                    "\"predicted_north_m\": %.4f, \"predicted_east_m\": %.4f}", S->ntruth, S->truth_rms_n,
                    S->truth_rms_e, S->truth_pred_n, S->truth_pred_e);
        fprintf(f, "}%s\n", s + 1 < SOL_N ? "," : "");
    }
    fprintf(f, " },\n \"improvement_raw_over_%s\": ", verify_sol_name[R->best_sol]);
    if (isfinite(R->improvement)) fprintf(f, "%.4f\n}\n", R->improvement);
    else fprintf(f, "null\n}\n");
    return ferror(f) ? -1 : 0;
}

static int write_coverage(const verify_report_t *R, FILE *f)
{
    const verify_cover_t *cv = R->cv;
    fprintf(f, "{\n \"segment_s\": %g,\n \"segments\": %zu,\n \"footprints\": %zu,\n \"passes\": [\n",
            R->cfg->segment_s, cv->nseg, cv->nfp);
    for (size_t p = 0; p < cv->npass; p++)
        fprintf(f, "  {\"pass\": %zu, \"utime_start\": %lld, \"utime_end\": %lld, \"heading_deg\": %.2f, "
                "\"length_m\": %.1f}%s\n", p, (long long)cv->pass[p].t0, (long long)cv->pass[p].t1,
                fmod(cv->pass[p].psi / DEG + 360, 360), cv->pass[p].length, p + 1 < cv->npass ? "," : "");
    fprintf(f, " ],\n \"pass_pairs\": [\n");
    for (size_t i = 0; i < cv->npp; i++) {
        const verify_passpair_t *q = &cv->pp[i];
        double dpsi = fabs(fmod(cv->pass[q->a].psi - cv->pass[q->b].psi + 3 * M_PI, 2 * M_PI) - M_PI) / DEG;
        fprintf(f, "  {\"pass_a\": %d, \"pass_b\": %d, \"segment_pairs\": %ld, \"utime_a\": [%lld, %lld], "
                "\"utime_b\": [%lld, %lld], \"heading_difference_deg\": %.1f, \"crossing\": %s, "
                "\"penetration_max_m\": %.3f, \"penetration_mean_m\": %.3f}%s\n", q->a, q->b, q->pairs,
                (long long)q->ta0, (long long)q->ta1, (long long)q->tb0, (long long)q->tb1, dpsi,
                dpsi > 20 && dpsi < 160 ? "true" : "false", q->depth_max, q->depth_sum / (double)q->pairs,
                i + 1 < cv->npp ? "," : "");
    }
    fprintf(f, " ],\n \"overlapping_segment_pairs\": %ld,\n \"broad_phase_candidates\": %ld,\n"
            " \"narrow_phase_tests\": %ld,\n \"mpr_yes_refused_by_gjk\": %ld,\n \"raster_cell_m\": %g,\n \"covered_m2\": %.1f,\n"
            " \"twice_or_more_m2\": %.1f,\n \"overlap_fraction\": %.6f,\n \"holiday_m2\": %.1f,\n"
            " \"holiday_polygons\": %ld,\n \"seconds\": %.3f,\n \"cpu_seconds\": {\"total\": %.3f, \"segments_footprints_grid\": %.3f, "
            "\"overlap_pairs\": %.3f, \"raster_geojson\": %.3f}\n}\n",
            cv->seg_pairs, cv->broad_candidates, cv->narrow_tests, verify_ccd_mpr_rejected, cv->cell, cv->covered_m2, cv->twice_m2,
            cv->covered_m2 > 0 ? cv->twice_m2 / cv->covered_m2 : 0.0, cv->holiday_m2, cv->holiday_polys,
            R->coverage_s, R->cpu_coverage_s, R->cpu_build_s, R->cpu_overlap_s, R->cpu_raster_s);
    return ferror(f) ? -1 : 0;
}

static FILE *create(const char *dir, const char *name, char *path, size_t n)
{
    snprintf(path, n, "%s/%s", dir, name);
    FILE *f = fopen(path, "w");
    if (!f) fprintf(stderr, "aidnav-verify: %s: cannot write\n", path);
    return f;
}

int verify_report_write(const verify_report_t *R, const char *dir)
{
    char path[4200];
    FILE *f = create(dir, "table3.json", path, sizeof path);
    if (!f) return -1;
    int bad = write_json(R, f);
    if (fclose(f) || bad) return -1;
    f = create(dir, "table3.md", path, sizeof path);
    if (!f) return -1;
    fprintf(f, "# Table 3: object observation offsets\n\n%d objects mapped twice, at least %.0f s apart. "
            "Raw: the position fixes and the compass; %s: %s. Bold: the offset exceeds its theoretical 1 sigma; "
            "< r: below the resolution %.1f m (averaged as r/2).\n\n", R->st[SOL_RAW].npairs,
            R->cfg->min_separation, verify_sol_name[R->best_sol],
            R->best_sol == SOL_SMOOTHED ? "NAV_SMOOTHED (aidnav-smooth)" : "NAV_FILTERED", R->cfg->resolution);
    table(R, f, 1, R->best_sol);
    fprintf(f, "\nAverage offset raw / %s: %.2f (north and east averaged).\n\n", verify_sol_name[R->best_sol],
            R->improvement);
    stat_lines(R, f, "- ");
    if (fclose(f)) return -1;
    f = create(dir, "observations.csv", path, sizeof path);
    if (!f) return -1;
    fprintf(f, "object_id,label,line,utime,pass,side,solution,north_m,east_m,cov_nn_m2,cov_ne_m2,cov_ee_m2\n");
    for (size_t i = 0; i < R->npo; i++) {
        const verify_pickobs_t *p = &R->po[i];
        for (int s = 0; s < SOL_N; s++)
            if (p->obs[s].ok)
                fprintf(f, "%s,%s,%d,%lld,%d,%s,%s,%.4f,%.4f,%.6g,%.6g,%.6g\n", p->assoc_id, p->pick.id, p->pick.line,
                        (long long)p->pick.utime, p->pass, p->pick.side < 0 ? "port" : "starboard",
                        verify_sol_name[s], p->obs[s].n, p->obs[s].e, p->obs[s].C[0], p->obs[s].C[1], p->obs[s].C[2]);
    }
    if (fclose(f)) return -1;
    if (R->coverage_done) {
        f = create(dir, "coverage.json", path, sizeof path);
        if (!f) return -1;
        bad = write_coverage(R, f);
        if (fclose(f) || bad) return -1;
    }
    return 0;
}
