/*
 * smooth_crosscov.c — aidnav-smooth --picks/--cross-cov: the cross-
 * covariance of the smoothed errors at two picks' epochs (contract and
 * method in smooth_crosscov.h).
 */
#include "smooth_crosscov.h"

#include <errno.h>
#include <inttypes.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "navd_records.h"
#include "verify.h"

#define NX NAV7_N
static const int XCOL[3] = {NAV7_PN, NAV7_PE, NAV7_PSI};

static int pick_cmp(const void *a, const void *b)
{
    const verify_pick_t *p = a, *q = b;
    if (p->utime != q->utime) return p->utime < q->utime ? -1 : 1;
    return (p->line > q->line) - (p->line < q->line);
}

int smooth_xcov_open(smooth_xcov_t *xc, const char *picks, const char *out, double min_sep_s,
                     double retire, FILE *bad)
{
    verify_pick_t *pk = NULL;
    long nbad = 0, np;
    memset(xc, 0, sizeof *xc);
    xc->picks_path = picks;
    xc->out_path = out;
    xc->min_sep_s = min_sep_s;
    xc->min_sep_us = (int64_t)llround(min_sep_s * 1e6);
    xc->retire = retire;
    if (strlen(out) + 9 >= sizeof xc->tmp) {
        snprintf(xc->err, sizeof xc->err, "--cross-cov: path too long");
        return -1;
    }
    snprintf(xc->tmp, sizeof xc->tmp, "%s.partial", out);
    np = verify_read_picks(picks, &pk, bad, &nbad, xc->err, sizeof xc->err);
    if (np < 0) return -1;
    xc->nbad = nbad;
    if (np == 0) {
        snprintf(xc->err, sizeof xc->err, "%s: no pick (%ld bad line%s)", picks, nbad,
                 nbad == 1 ? "" : "s");
        free(pk);
        return -1;
    }
    qsort(pk, (size_t)np, sizeof *pk, pick_cmp);
    xc->pk = pk;
    xc->np = np;
    xc->cap = np;
    xc->st = calloc((size_t)np, sizeof *xc->st);
    xc->M = calloc((size_t)(NX * 3 * np), sizeof(double));
    xc->T = calloc((size_t)(NX * 3 * np), sizeof(double));
    xc->cpick = calloc((size_t)np, sizeof(long));
    xc->cvar = calloc((size_t)(3 * np), sizeof(double));
    xc->rows = tmpfile();
    if (!xc->st || !xc->M || !xc->T || !xc->cpick || !xc->cvar || !xc->rows) {
        snprintf(xc->err, sizeof xc->err, "--cross-cov: %s", xc->rows ? "out of memory"
                 : "cannot create a temporary file");
        return -1;
    }
    for (long i = 0; i < np; i++) xc->st[i].seg = -1;
    xc->active = 1;
    return 0;
}

/* Give the picks from the cursor on their nearest epoch among the
 * segment's epochs with a depth (the side records' times); the picks
 * before the segment's first such epoch are outside (left at seg -1). */
static int assign_epochs(smooth_xcov_t *xc, FILE *side, uint64_t nside)
{
    const verify_pick_t *pk = xc->pk;
    navd_side_t sd;
    int64_t prev = 0;
    int have_prev = 0;
    long j = xc->cursor;
    xc->seg_first = j;
    for (uint64_t k = 0; k < nside; k++) {
        if (fread(&sd, sizeof sd, 1, side) != 1) break;
        if (sd.dr.flags & NAVD_SIDE_NO_DEPTH) continue;   /* not written: not in the span */
        const int64_t t = sd.utime;
        for (; j < xc->np && pk[j].utime <= t; j++) {
            if (!have_prev && pk[j].utime < t) {
                xc->seg_first = j + 1;                 /* before the span: outside */
                continue;
            }
            xc->st[j].seg = xc->seg;
            /* nearest; halfway: the earlier epoch */
            xc->st[j].epoch = have_prev && pk[j].utime - prev <= t - pk[j].utime ? prev : t;
        }
        prev = t;
        have_prev = 1;
    }
    if (ferror(side)) return -1;
    clearerr(side);
    if (fseek(side, 0, SEEK_SET) != 0) return -1;
    xc->cursor = j;
    xc->seg_last = j - 1;
    return 0;
}

static void write_row(smooth_xcov_t *xc, long a, long b, long c)
{
    const verify_pick_t *pk = xc->pk;
    const double *M = xc->M;
    const long w = 3 * xc->cap;
    fprintf(xc->rows, "%" PRId64 ",%" PRId64 ",%" PRId64 ",%" PRId64, pk[a].utime, pk[b].utime,
            xc->st[a].epoch, xc->st[b].epoch);
    for (int x = 0; x < 3; x++)
        for (int y = 0; y < 3; y++) fprintf(xc->rows, ",%.17g", M[XCOL[x] * w + 3 * c + y]);
    fputc('\n', xc->rows);
}

/* Remove carry c (the last one takes its place). */
static void drop_carry(smooth_xcov_t *xc, long c)
{
    const long last = xc->nc - 1, w = 3 * xc->cap;
    if (c != last) {
        for (int i = 0; i < NX; i++)
            memcpy(&xc->M[i * w + 3 * c], &xc->M[i * w + 3 * last], 3 * sizeof(double));
        xc->cpick[c] = xc->cpick[last];
        memcpy(&xc->cvar[3 * c], &xc->cvar[3 * last], 3 * sizeof(double));
    }
    xc->nc--;
}

static int hook(void *ctx, const aidnav_rts_step_t *s)
{
    smooth_xcov_t *xc = ctx;
    const verify_pick_t *pk = xc->pk;
    const long w = 3 * xc->cap, nc3 = 3 * xc->nc;
    const double *P = s->P;
    if (s->G && xc->nc > 0) {
        /* Phi <- G_k Phi (the carries wait for the next pick epoch) */
        const double *G = s->G;
        if (!xc->phi_set) {
            for (int i = 0; i < NX; i++)
                for (int j = 0; j < NX; j++) xc->Phi[i * NX + j] = G[i * LKF_NMAX + j];
            xc->phi_set = 1;
        } else {
            double T[NX * NX];
            for (int i = 0; i < NX; i++)
                for (int j = 0; j < NX; j++) {
                    double v = 0.0;
                    for (int l = 0; l < NX; l++) v += G[i * LKF_NMAX + l] * xc->Phi[l * NX + j];
                    T[i * NX + j] = v;
                }
            memcpy(xc->Phi, T, sizeof T);
        }
    }
    if (!s->delivered || xc->hi < xc->seg_first || xc->st[xc->hi].epoch < s->utime) return 0;
    /* a pick epoch: the carries to it, M <- Phi M (7 x 7 times 7 x 3nc) */
    if (xc->phi_set && xc->nc > 0) {
        double *T = xc->T;
        for (int i = 0; i < NX; i++) {
            double *Ti = T + i * w;
            for (long c = 0; c < nc3; c++) Ti[c] = 0.0;
            for (int l = 0; l < NX; l++) {
                const double g = xc->Phi[i * NX + l];
                const double *Ml = xc->M + l * w;
                for (long c = 0; c < nc3; c++) Ti[c] += g * Ml[c];
            }
        }
        xc->T = xc->M;
        xc->M = T;
    }
    xc->phi_set = 0;
    /* the picks of this epoch, latest first */
    while (xc->hi >= xc->seg_first && xc->st[xc->hi].epoch >= s->utime) {
        const long a = xc->hi;
        if (xc->st[a].epoch > s->utime) {
            snprintf(xc->err, sizeof xc->err, "--cross-cov: pick %s:%d (utime %" PRId64
                     "): its epoch %" PRId64 " was not met in the backward pass (internal error)",
                     xc->picks_path, pk[a].line, pk[a].utime, xc->st[a].epoch);
            return 1;
        }
        /* as the earlier pick of every carry far enough after it */
        for (long c = 0; c < xc->nc; c++) {
            const long b = xc->cpick[c];
            if (pk[b].utime - pk[a].utime >= xc->min_sep_us) {
                write_row(xc, a, b, c);
                xc->pairs++;
            }
        }
        /* as the later pick: a carry of its P_s columns, when an earlier
         * pick of the segment can be far enough before it */
        const int need = a > xc->seg_first &&
                         pk[a].utime - pk[xc->seg_first].utime >= xc->min_sep_us;
        if (need || xc->min_sep_us <= 0) {
            const long c = xc->nc++;
            for (int i = 0; i < NX; i++)
                for (int y = 0; y < 3; y++) xc->M[i * w + 3 * c + y] = P[i * LKF_NMAX + XCOL[y]];
            for (int y = 0; y < 3; y++) xc->cvar[3 * c + y] = P[XCOL[y] * LKF_NMAX + XCOL[y]];
            xc->cpick[c] = a;
            if (xc->min_sep_us <= 0) {     /* the pair with itself: P_s (the invariant) */
                write_row(xc, a, a, c);
                xc->pairs++;
                xc->self_pairs++;
            }
            if (!need) xc->nc--;
            if ((uint64_t)xc->nc > xc->carries_max) xc->carries_max = (uint64_t)xc->nc;
        }
        xc->st[a].done = 1;
        xc->hi--;
    }
    /* retirement: every correlation of the carry with this epoch's state small */
    if (xc->retire > 0.0) {
        const double r2 = xc->retire * xc->retire;
        for (long c = xc->nc - 1; c >= 0; c--) {
            int small = 1;
            for (int i = 0; i < NX && small; i++) {
                const double pii = P[i * LKF_NMAX + i];
                for (int y = 0; y < 3 && small; y++) {
                    const double m = xc->M[i * w + 3 * c + y];
                    if (m * m >= r2 * pii * xc->cvar[3 * c + y]) small = 0;
                }
            }
            if (small) {
                /* the pairs it would still have had: earlier picks far enough before */
                const long b = xc->cpick[c];
                for (long a = xc->hi; a >= xc->seg_first; a--)
                    if (pk[b].utime - pk[a].utime >= xc->min_sep_us) xc->pairs_retired++;
                xc->retired++;
                drop_carry(xc, c);
            }
        }
    }
    return 0;
}

aidnav_status_t smooth_xcov_smooth(smooth_xcov_t *xc, aidnav_t *nav, FILE *side,
                                   aidnav_solution_fn cb, void *ctx)
{
    aidnav_status_t st;
    if (!xc->active) return aidnav_smooth(nav, cb, ctx);
    if (assign_epochs(xc, side, aidnav_record_count(nav)) != 0) {
        snprintf(xc->err, sizeof xc->err, "--cross-cov: cannot read the side file: %s",
                 strerror(errno));
        return AIDNAV_E_CALLBACK;
    }
    xc->nc = 0;
    xc->phi_set = 0;
    xc->hi = xc->seg_last;
    if (xc->seg_last < xc->seg_first) {
        st = aidnav_smooth(nav, cb, ctx);  /* no pick in this segment */
    } else {
        st = aidnav_smooth_hook(nav, cb, ctx, hook, xc);
        if (st == AIDNAV_OK && xc->hi >= xc->seg_first) {
            snprintf(xc->err, sizeof xc->err, "--cross-cov: %ld picks of segment %d not met in the "
                     "backward pass (internal error)", xc->hi - xc->seg_first + 1, xc->seg);
            st = AIDNAV_E_CALLBACK;
        }
    }
    xc->nc = 0;
    xc->seg++;
    return st;
}

int smooth_xcov_close(smooth_xcov_t *xc)
{
    FILE *f;
    char buf[1 << 16], when[40];
    size_t n;
    int ok;
    if (!xc->active) return 0;
    xc->outside = 0;
    for (long i = 0; i < xc->np; i++)
        if (xc->st[i].seg < 0) xc->outside++;
    f = fopen(xc->tmp, "w");
    if (!f) {
        snprintf(xc->err, sizeof xc->err, "%s: cannot create: %s", xc->tmp, strerror(errno));
        return -1;
    }
    {
        time_t now = time(NULL);
        struct tm tm;
        gmtime_r(&now, &tm);
        strftime(when, sizeof when, "%Y-%m-%dT%H:%M:%SZ", &tm);
    }
    fprintf(f, "# aidnav-smooth cross-covariance of smoothed errors (picks %s, written %s; "
            "c_xy = Cov(error of x at epoch a, error of y at epoch b), x, y: n north m, e east m, "
            "psi heading rad; min separation %.17g s; retire threshold %g%s; %ld picks read, "
            "%ld bad lines, %" PRIu64 " outside the smoothed span, %d segment%s; %" PRIu64
            " pairs written%s, %" PRIu64 " carries retired with %" PRIu64
            " later pairs left out as negligible)\n",
            xc->picks_path, when, xc->min_sep_s, xc->retire, xc->retire > 0 ? "" : " (never)",
            xc->np + xc->nbad, xc->nbad, xc->outside, xc->seg, xc->seg == 1 ? "" : "s",
            xc->pairs, xc->self_pairs ? " (each pick with itself included: separation 0)" : "",
            xc->retired, xc->pairs_retired);
    fputs("utime_a,utime_b,epoch_utime_a,epoch_utime_b,c_nn,c_ne,c_npsi,c_en,c_ee,c_epsi,"
          "c_psin,c_psie,c_psipsi\n", f);
    ok = fflush(xc->rows) == 0 && !ferror(xc->rows) && fseek(xc->rows, 0, SEEK_SET) == 0;
    while (ok && (n = fread(buf, 1, sizeof buf, xc->rows)) > 0) ok = fwrite(buf, 1, n, f) == n;
    if (ferror(xc->rows)) ok = 0;
    if (fclose(f) != 0) ok = 0;
    if (!ok) {
        snprintf(xc->err, sizeof xc->err, "%s: write error: %s", xc->tmp, strerror(errno));
        return -1;
    }
    return 0;
}

int smooth_xcov_commit(smooth_xcov_t *xc)
{
    if (!xc->active || !xc->tmp[0]) return 0;
    if (rename(xc->tmp, xc->out_path) != 0) {
        snprintf(xc->err, sizeof xc->err, "%s: cannot rename into place: %s", xc->out_path,
                 strerror(errno));
        return -1;
    }
    xc->tmp[0] = 0;
    return 0;
}

void smooth_xcov_abort(smooth_xcov_t *xc)
{
    if (xc->active && xc->tmp[0]) unlink(xc->tmp);
}

int smooth_xcov_faults(const smooth_xcov_t *xc, char lines[][200], int max)
{
    int n = 0;
    if (!xc->active) return 0;
    if (xc->nbad && n < max)
        snprintf(lines[n++], 200, "%ld bad line%s of the picks %s skipped", xc->nbad,
                 xc->nbad == 1 ? "" : "s", xc->picks_path);
    if (xc->outside && n < max)
        snprintf(lines[n++], 200, "%" PRIu64 " pick%s outside the smoothed span (no cross-covariance)",
                 xc->outside, xc->outside == 1 ? "" : "s");
    return n;
}

void smooth_xcov_summary(const smooth_xcov_t *xc, FILE *f)
{
    if (!xc->active) return;
    fprintf(f, "  cross-covariance: %ld picks (%ld bad lines skipped, %" PRIu64 " outside the "
            "smoothed span), %" PRIu64 " pairs at least %.0f s apart written to %s; %" PRIu64
            " carries (at most %" PRIu64 " at once) retired below correlation %g, %" PRIu64
            " later pairs left out as negligible\n",
            xc->np, xc->nbad, xc->outside, xc->pairs, xc->min_sep_s, xc->out_path, xc->retired,
            xc->carries_max, xc->retire, xc->pairs_retired);
}
