/*
 * lkf.c — generic fixed-size linear Kalman filter and RTS smoother.
 * Contract in lkf.h.  References: Gelb, Applied Optimal Estimation (1974),
 * Table 4.2-1 (discrete Kalman filter) and Table 5.2-2 (RTS smoother);
 * Bierman, Factorization Methods (1977) for the Joseph form of a scalar
 * update.
 */
#include "lkf.h"

#include <math.h>
#include <string.h>

const char *lkf_status_str(lkf_status_t s)
{
    switch (s) {
    case LKF_OK: return "ok";
    case LKF_E_ARG: return "bad argument";
    case LKF_E_NONFINITE: return "non-finite input";
    case LKF_E_NOT_PD: return "matrix not positive definite";
    case LKF_E_STORAGE: return "storage failure";
    case LKF_E_CALLBACK: return "transition callback failure";
    }
    return "unknown status";
}

static int finite(double v) { return v - v == 0.0; }

/*
 * All matrices are LKF_NMAX x LKF_NMAX with the states beyond n ("padding")
 * kept exactly zero (lkf_init and unpack zero them, and every operation
 * below maps zero padding to zero padding).  The kernels therefore loop
 * over the full width W = LKF_NMAX with constant bounds: the compiler
 * unrolls and vectorises them (two 4-wide vectors per row at W = 8), and
 * the padding costs W/n more flops but no control flow.
 */
#define W LKF_NMAX
typedef double lkf_mat_t[W][W];

/* all finite?  (a sum of the values is finite unless one is NaN/Inf; a
 * false alarm needs values near 1e308, which are rejected as well) */
static int all_finite(const double *v, int n)
{
    double s = 0.0;
    int i;
    for (i = 0; i < n; i++) s += v[i] * 0.0;
    return s == 0.0;
}

/* y += a x over a full row.  With GCC/Clang the row is handled as
 * LKF_NMAX/4 vectors of 4 doubles (GNU vector extension: AVX2 on x86-64-v3,
 * plain scalar code where the target has no such vectors); the portable
 * loop otherwise. */
#if defined(__GNUC__) && (LKF_NMAX % 4 == 0) && !defined(LKF_NO_VECTOR)
typedef double lkf_v4_t __attribute__((vector_size(32), aligned(8), may_alias));
static inline void row_axpy(double *restrict y, double a, const double *restrict x)
{
    lkf_v4_t *yv = (lkf_v4_t *)(void *)y;
    const lkf_v4_t *xv = (const lkf_v4_t *)(const void *)x;
    int v;
    for (v = 0; v < LKF_NMAX / 4; v++) yv[v] += a * xv[v];
}
static inline void row_scale(double *y, double a)
{
    lkf_v4_t *yv = (lkf_v4_t *)(void *)y;
    int v;
    for (v = 0; v < LKF_NMAX / 4; v++) yv[v] *= a;
}
static inline void row_set(double *restrict y, double a, const double *restrict x)
{
    lkf_v4_t *yv = (lkf_v4_t *)(void *)y;
    const lkf_v4_t *xv = (const lkf_v4_t *)(const void *)x;
    int v;
    for (v = 0; v < LKF_NMAX / 4; v++) yv[v] = a * xv[v];
}
static inline void row_mul(double *restrict y, const double *a, const double *x)
{
    lkf_v4_t *yv = (lkf_v4_t *)(void *)y;
    const lkf_v4_t *av = (const lkf_v4_t *)(const void *)a, *xv = (const lkf_v4_t *)(const void *)x;
    int v;
    for (v = 0; v < LKF_NMAX / 4; v++) yv[v] = av[v] * xv[v];
}
static inline void row_sub(double *restrict d, const double *a, const double *b)
{
    lkf_v4_t *dv = (lkf_v4_t *)(void *)d;
    const lkf_v4_t *av = (const lkf_v4_t *)(const void *)a, *bv = (const lkf_v4_t *)(const void *)b;
    int v;
    for (v = 0; v < LKF_NMAX / 4; v++) dv[v] = av[v] - bv[v];
}
#else
static void row_axpy(double *restrict y, double a, const double *restrict x)
{
    int j;
    for (j = 0; j < W; j++) y[j] += a * x[j];
}
static void row_scale(double *y, double a)
{
    int j;
    for (j = 0; j < W; j++) y[j] *= a;
}
static void row_sub(double *restrict d, const double *a, const double *b)
{
    int j;
    for (j = 0; j < W; j++) d[j] = a[j] - b[j];
}
static void row_set(double *restrict y, double a, const double *restrict x)
{
    int j;
    for (j = 0; j < W; j++) y[j] = a * x[j];
}
static void row_mul(double *restrict y, const double *a, const double *x)
{
    int j;
    for (j = 0; j < W; j++) y[j] = a[j] * x[j];
}
#endif
#define AXPY(y, a, x) row_axpy((y), (a), (x))

/*
 * P = F A F' + Q for a sparse F and a symmetric A, with F split into its
 * diagonal d and its off-diagonal entries N (F = diag(d) + N):
 *   G = F A      = d .* A (rows scaled) + sum_N v A[c] into G[r]
 *   P = G F'     = G .* d' (columns scaled) + sum_N v G[., c] into P[., r]
 * so the common case (a diagonal plus a few couplings, the 7-state model
 * has 7 + 3) costs a few row operations and no transpose.  Q is packed
 * (n) and added to the upper triangle, which is then mirrored: P is exactly
 * symmetric.
 */
static void sandwich(const lkf_sparse_t *F, const double *A /* W x W */,
                     const double *Q, int n, lkf_mat_t G, lkf_mat_t P)
{
    double d[W] = {0};
    int e, i, j, q;
    for (e = 0; e < F->nnz; e++)
        if (F->row[e] == F->col[e]) d[F->row[e]] += F->val[e];
    for (i = 0; i < W; i++) row_set(G[i], d[i], A + W * i);
    for (e = 0; e < F->nnz; e++)
        if (F->row[e] != F->col[e]) AXPY(G[F->row[e]], F->val[e], A + W * F->col[e]);
    for (i = 0; i < W; i++) row_mul(P[i], G[i], d);
    for (e = 0; e < F->nnz; e++)
        if (F->row[e] != F->col[e]) {
            const int r = F->row[e], c = F->col[e];
            const double v = F->val[e];
            for (i = 0; i < W; i++) P[i][r] += v * G[i][c];
        }
    q = 0;
    for (i = 0; i < n; i++)
        for (j = i; j < n; j++) {
            const double v = P[i][j] + Q[q++];
            P[i][j] = v;
            P[j][i] = v;
        }
}

lkf_status_t lkf_sparse_add(lkf_sparse_t *F, int row, int col, double v)
{
    if (!F || row < 0 || col < 0 || row >= LKF_NMAX || col >= LKF_NMAX ||
        F->nnz >= LKF_NNZ_MAX)
        return LKF_E_ARG;
    F->row[F->nnz] = (uint8_t)row;
    F->col[F->nnz] = (uint8_t)col;
    F->val[F->nnz] = v;
    F->nnz++;
    return LKF_OK;
}

lkf_status_t lkf_row_add(lkf_row_t *h, int idx, double v)
{
    if (!h || idx < 0 || idx >= LKF_NMAX || h->nnz >= LKF_NMAX)
        return LKF_E_ARG;
    h->idx[h->nnz] = (uint8_t)idx;
    h->val[h->nnz] = v;
    h->nnz++;
    return LKF_OK;
}

size_t lkf_record_size(int n, size_t user_bytes)
{
    return 8u * (size_t)(n + LKF_NPACK(n)) + user_bytes;
}

static int sparse_ok(const lkf_sparse_t *F, int n)
{
    int e;
    if (F->nnz < 0 || F->nnz > LKF_NNZ_MAX) return 0;
    for (e = 0; e < F->nnz; e++)
        if (F->row[e] >= n || F->col[e] >= n) return 0;
    return 1;
}

static int row_ok(const lkf_row_t *h, int n)
{
    int e;
    if (h->nnz < 1 || h->nnz > n) return 0;
    for (e = 0; e < h->nnz; e++)
        if (h->idx[e] >= n || !finite(h->val[e])) return 0;
    return 1;
}

lkf_status_t lkf_cholesky(double A[LKF_NMAX][LKF_NMAX], int n)
{
    int i, j, k;
    /* A = L L' (Cholesky–Banachiewicz, row by row), L in the lower triangle;
     * the strict upper triangle is left as it was (nothing here reads it). */
    for (i = 0; i < n; i++) {
        double *restrict Li = A[i];
        for (j = 0; j < i; j++) {
            const double *restrict Lj = A[j];
            double s = Li[j];
            for (k = 0; k < j; k++) s -= Li[k] * Lj[k];
            Li[j] = s / Lj[j];
        }
        {
            double d = Li[i];
            for (k = 0; k < i; k++) d -= Li[k] * Li[k];
            if (!(d > 0.0) || !finite(d)) return LKF_E_NOT_PD;
            Li[i] = sqrt(d);
        }
    }
    return LKF_OK;
}

lkf_status_t lkf_init(lkf_t *kf, int n, const double *x0, const double *P0)
{
    double L[LKF_NMAX][LKF_NMAX];
    int i, j;
    if (!kf || !x0 || !P0 || n < 1 || n > LKF_NMAX) return LKF_E_ARG;
    for (i = 0; i < n; i++) {
        if (!finite(x0[i])) return LKF_E_NONFINITE;
        for (j = 0; j < n; j++) {
            if (!finite(P0[i * n + j])) return LKF_E_NONFINITE;
            if (P0[i * n + j] != P0[j * n + i]) return LKF_E_ARG;
            L[i][j] = P0[i * n + j];
        }
    }
    if (lkf_cholesky(L, n) != LKF_OK) return LKF_E_NOT_PD;
    memset(kf, 0, sizeof *kf);
    kf->n = n;
    for (i = 0; i < n; i++) {
        kf->x[i] = x0[i];
        for (j = 0; j < n; j++) kf->P[i][j] = P0[i * n + j];
    }
    return LKF_OK;
}

/*
 * x = F x + u,  P = F P F' + Q  (Gelb Table 4.2-1).
 * With F given by its nnz entries, FP = F P costs nnz*n and (FP) F' for the
 * upper triangle about nnz*n/2: for the 7-state model (10 non-zeros) about
 * 100 multiply-adds instead of 2 n^3 = 686 for the dense products.
 */
lkf_status_t lkf_predict(lkf_t *kf, const lkf_sparse_t *F, const double *Q,
                         const double *u)
{
    lkf_mat_t G, Pn;
    double xn[LKF_NMAX];
    int n, i, e;
    if (!kf || !F || !Q) return LKF_E_ARG;
    n = kf->n;
    if (!sparse_ok(F, n)) return LKF_E_ARG;
    if (!all_finite(F->val, F->nnz) || !all_finite(Q, LKF_NPACK(n)) ||
        (u && !all_finite(u, n)))
        return LKF_E_NONFINITE;
    /* xn = F x + u */
    for (i = 0; i < W; i++) xn[i] = (u && i < n) ? u[i] : 0.0;
    for (e = 0; e < F->nnz; e++) xn[F->row[e]] += F->val[e] * kf->x[F->col[e]];
    sandwich(F, &kf->P[0][0], Q, n, G, Pn);
    memcpy(kf->P, Pn, sizeof Pn);
    memcpy(kf->x, xn, sizeof xn);
    return LKF_OK;
}

/*
 * Scalar update, Joseph form (Bierman 1977, ch. II; Gelb eq. 4.2-19 with
 * the gain K = P h' / S):
 *     s  = P h'            S = h s + r            K = s / S
 *     M  = (I - K h) P  = P - K s'
 *     P+ = M (I - K h)' + K r K' = M - (M h') K' + r K K'
 *     x+ = x + K (z - h x - d)
 * h has few non-zeros, so s and M h' cost O(nnz n); M costs n^2 and the
 * upper triangle of P+ another 1.5 n^2.  P+ is mirrored: exactly symmetric.
 */
static void joseph_scalar(lkf_t *kf, const lkf_row_t *h, double nu, double r,
                          double S)
{
    double s[W] = {0}, K[W], t[W];
    lkf_mat_t M;
    const double iS = 1.0 / S;
    int i, j, e;
    /* s = P h' = sum_e h_e P[idx_e][.] (P symmetric: rows, not columns) */
    for (e = 0; e < h->nnz; e++) AXPY(s, h->val[e], kf->P[h->idx[e]]);
    for (j = 0; j < W; j++) K[j] = s[j] * iS;
    /* M = P - K s' */
    for (i = 0; i < W; i++) {
        memcpy(M[i], kf->P[i], sizeof M[i]);
        AXPY(M[i], -K[i], s);
    }
    /* t = M h' */
    for (i = 0; i < W; i++) t[i] = 0.0;
    for (e = 0; e < h->nnz; e++) {
        const double v = h->val[e];
        const int c = h->idx[e];
        for (i = 0; i < W; i++) t[i] += M[i][c] * v;
    }
    /* P = M - t K' + r K K' */
    for (i = 0; i < W; i++) {
        memcpy(kf->P[i], M[i], sizeof M[i]);
        AXPY(kf->P[i], r * K[i] - t[i], K);
        kf->x[i] += K[i] * nu;
    }
    /* exact symmetry: mirror the lower triangle */
    for (i = 0; i < W; i++)
        for (j = 0; j < i; j++) kf->P[j][i] = kf->P[i][j];
}

static double row_dot(const lkf_row_t *h, const double *x)
{
    double a = 0.0;
    int e;
    for (e = 0; e < h->nnz; e++) a += h->val[e] * x[h->idx[e]];
    return a;
}

/* S = h P h' for a sparse row. */
static double row_quad(const lkf_t *kf, const lkf_row_t *a, const lkf_row_t *b)
{
    double s = 0.0;
    int e, f;
    for (e = 0; e < a->nnz; e++)
        for (f = 0; f < b->nnz; f++)
            s += a->val[e] * kf->P[a->idx[e]][b->idx[f]] * b->val[f];
    return s;
}

lkf_status_t lkf_update_scalar(lkf_t *kf, const lkf_row_t *h, double z,
                               double d, double r, lkf_update_info_t *info)
{
    double nu, S;
    if (!kf || !h) return LKF_E_ARG;
    if (!row_ok(h, kf->n)) return LKF_E_ARG;
    if (!finite(z) || !finite(d) || !finite(r)) return LKF_E_NONFINITE;
    if (!(r > 0.0)) return LKF_E_ARG;
    nu = z - (row_dot(h, kf->x) + d);
    S = row_quad(kf, h, h) + r;
    if (!(S > 0.0) || !finite(S) || !finite(nu)) return LKF_E_NOT_PD;
    if (info) {
        info->innovation = nu;
        info->innovation_var = S;
        info->test_ratio = nu * nu / S;
    }
    joseph_scalar(kf, h, nu, r, S);
    return LKF_OK;
}

lkf_status_t lkf_innovation(const lkf_t *kf, int m, const lkf_row_t *H,
                            const double *z, const double *d, const double *R,
                            double *nu, double *S, double *nis)
{
    double Sm[LKF_NMAX][LKF_NMAX], v[LKF_MMAX], w[LKF_MMAX];
    int i, j, k;
    if (!kf || !H || !z || !R || m < 1 || m > LKF_MMAX) return LKF_E_ARG;
    for (i = 0; i < m; i++) {
        if (!row_ok(&H[i], kf->n)) return LKF_E_ARG;
        if (!finite(z[i]) || (d && !finite(d[i]))) return LKF_E_NONFINITE;
        for (j = 0; j < m; j++)
            if (!finite(R[i * m + j])) return LKF_E_NONFINITE;
    }
    for (i = 0; i < m; i++) {
        v[i] = z[i] - (row_dot(&H[i], kf->x) + (d ? d[i] : 0.0));
        for (j = 0; j < m; j++) {
            Sm[i][j] = row_quad(kf, &H[i], &H[j]) + R[i * m + j];
            if (S) S[i * m + j] = Sm[i][j];
        }
    }
    if (nu)
        for (i = 0; i < m; i++) nu[i] = v[i];
    /* nis = v' S^-1 v = |L^-1 v|^2 with S = L L' */
    if (lkf_cholesky(Sm, m) != LKF_OK) return LKF_E_NOT_PD;
    for (i = 0; i < m; i++) {
        double a = v[i];
        for (k = 0; k < i; k++) a -= Sm[i][k] * w[k];
        w[i] = a / Sm[i][i];
    }
    if (nis) {
        double a = 0.0;
        for (i = 0; i < m; i++) a += w[i] * w[i];
        *nis = a;
    }
    return LKF_OK;
}

/*
 * m-row update.  With R = L L' (Cholesky), the whitened measurement
 * L^-1 z = (L^-1 H) x + L^-1 d + e, e ~ N(0, I), has independent rows, so
 * sequential scalar updates with r = 1 give exactly the joint update
 * (Bierman ch. II).  A diagonal R needs no whitening.
 */
lkf_status_t lkf_update(lkf_t *kf, int m, const lkf_row_t *H, const double *z,
                        const double *d, const double *R)
{
    double L[LKF_NMAX][LKF_NMAX];
    double zw[LKF_MMAX], dw[LKF_MMAX], rw[LKF_MMAX];
    lkf_row_t Hw[LKF_MMAX];
    lkf_t trial;
    int i, j, k, diag = 1;
    if (!kf || !H || !z || !R || m < 1 || m > LKF_MMAX) return LKF_E_ARG;
    for (i = 0; i < m; i++) {
        if (!row_ok(&H[i], kf->n)) return LKF_E_ARG;
        if (!finite(z[i]) || (d && !finite(d[i]))) return LKF_E_NONFINITE;
        for (j = 0; j < m; j++) {
            if (!finite(R[i * m + j])) return LKF_E_NONFINITE;
            if (i != j && R[i * m + j] != 0.0) diag = 0;
        }
    }
    if (diag) {
        for (i = 0; i < m; i++) {
            if (!(R[i * m + i] > 0.0)) return LKF_E_NOT_PD;
            Hw[i] = H[i];
            zw[i] = z[i];
            dw[i] = d ? d[i] : 0.0;
            rw[i] = R[i * m + i];
        }
    } else {
        for (i = 0; i < m; i++)
            for (j = 0; j < m; j++) L[i][j] = R[i * m + j];
        if (lkf_cholesky(L, m) != LKF_OK) return LKF_E_NOT_PD;
        /* Rows of L^-1 H as combinations of the rows of H: forward
         * substitution on dense rows, then back to sparse form. */
        for (i = 0; i < m; i++) {
            double dense[LKF_NMAX] = {0};
            double zi = z[i], di = d ? d[i] : 0.0;
            for (k = 0; k < H[i].nnz; k++) dense[H[i].idx[k]] += H[i].val[k];
            for (k = 0; k < i; k++) {
                int e;
                zi -= L[i][k] * zw[k];
                di -= L[i][k] * dw[k];
                for (e = 0; e < Hw[k].nnz; e++)
                    dense[Hw[k].idx[e]] -= L[i][k] * Hw[k].val[e];
            }
            Hw[i].nnz = 0;
            for (j = 0; j < kf->n; j++)
                if (dense[j] != 0.0) {
                    Hw[i].idx[Hw[i].nnz] = (uint8_t)j;
                    Hw[i].val[Hw[i].nnz] = dense[j] / L[i][i];
                    Hw[i].nnz++;
                }
            zw[i] = zi / L[i][i];
            dw[i] = di / L[i][i];
            rw[i] = 1.0;
            if (Hw[i].nnz == 0) return LKF_E_ARG;
        }
    }
    /* All-or-nothing: run the sequence on a copy, commit on success. */
    trial = *kf;
    for (i = 0; i < m; i++) {
        lkf_status_t st = lkf_update_scalar(&trial, &Hw[i], zw[i], dw[i], rw[i], NULL);
        if (st != LKF_OK) return st;
    }
    *kf = trial;
    return LKF_OK;
}

lkf_status_t lkf_add_cov(lkf_t *kf, const double *Qp)
{
    int i, j, q = 0;
    if (!kf || !Qp) return LKF_E_ARG;
    for (i = 0; i < LKF_NPACK(kf->n); i++)
        if (!finite(Qp[i])) return LKF_E_NONFINITE;
    for (i = 0; i < kf->n; i++)
        for (j = i; j < kf->n; j++) {
            kf->P[i][j] += Qp[q++];
            kf->P[j][i] = kf->P[i][j];
        }
    return LKF_OK;
}

/* Record packing: x, packed upper P, user bytes (lkf.h). */
static void pack(uint8_t *rec, int n, const double *x,
                 const double *P /* LKF_NMAX x LKF_NMAX */, const void *user, size_t ub)
{
    double buf[LKF_NMAX + LKF_NPACK(LKF_NMAX)];
    int i, j, q = n;
    for (i = 0; i < n; i++) buf[i] = x[i];
    for (i = 0; i < n; i++)
        for (j = i; j < n; j++) buf[q++] = P[i * LKF_NMAX + j];
    memcpy(rec, buf, 8u * (size_t)q);
    if (ub) {
        if (user) memcpy(rec + 8u * (size_t)q, user, ub);
        else memset(rec + 8u * (size_t)q, 0, ub);
    }
}

/* x (LKF_NMAX, zero-padded) and P (full, zero-padded) from a record */
static void unpack(const uint8_t *rec, int n, double *x,
                   double P[LKF_NMAX][LKF_NMAX], int clear)
{
    double buf[LKF_NMAX + LKF_NPACK(LKF_NMAX)];
    int i, j, q = n;
    memcpy(buf, rec, 8u * (size_t)(n + LKF_NPACK(n)));
    if (clear) memset(P, 0, sizeof(lkf_mat_t));
    for (i = 0; i < LKF_NMAX; i++) x[i] = i < n ? buf[i] : 0.0;
    for (i = 0; i < n; i++)
        for (j = i; j < n; j++) {
            P[i][j] = buf[q];
            P[j][i] = buf[q++];
        }
}

lkf_status_t lkf_store(const lkf_t *kf, const lkf_storage_t *st, uint64_t k,
                       const void *user, size_t user_bytes)
{
    uint8_t rec[LKF_RECORD_MAX];
    size_t size;
    if (!kf || !st || !st->write || user_bytes > LKF_USER_MAX) return LKF_E_ARG;
    size = lkf_record_size(kf->n, user_bytes);
    pack(rec, kf->n, kf->x, &kf->P[0][0], user, user_bytes);
    if (st->write(st->ctx, k, rec, size) != 0) return LKF_E_STORAGE;
    return LKF_OK;
}

lkf_status_t lkf_load(const lkf_storage_t *st, int n, size_t user_bytes,
                      uint64_t k, double *x, double *P, void *user)
{
    uint8_t rec[LKF_RECORD_MAX];
    double Pm[LKF_NMAX][LKF_NMAX];
    double xm[LKF_NMAX];
    size_t size;
    int i, j;
    if (!st || !st->read || n < 1 || n > LKF_NMAX || user_bytes > LKF_USER_MAX)
        return LKF_E_ARG;
    size = lkf_record_size(n, user_bytes);
    if (st->read(st->ctx, k, rec, size) != 0) return LKF_E_STORAGE;
    unpack(rec, n, xm, Pm, 1);
    if (x)
        for (i = 0; i < n; i++) x[i] = xm[i];
    if (P)
        for (i = 0; i < n; i++)
            for (j = 0; j < n; j++) P[i * n + j] = Pm[i][j];
    if (user && user_bytes) memcpy(user, rec + size - user_bytes, user_bytes);
    return LKF_OK;
}

/*
 * One backward step (Gelb Table 5.2-2), everything for step k:
 *     x_p = F x_f + u                P_p = F P_f F' + Q       (F, Q, u: into k+1)
 *     C'  = P_p^-1 (F P_f)           (Cholesky solve; C = P_f F' P_p^-1)
 *     x_s = x_f + C (x_s1 - x_p)
 *     P_s = P_f + C (P_s1 - P_p) C'
 * The sparse F makes F P_f cheap; the solve and the two products with C are
 * dense: all full-width row operations (see the padding note above).
 */
lkf_status_t lkf_smooth(lkf_rts_t *ws, const lkf_storage_t *st, int n,
                        size_t user_bytes, uint64_t nrec,
                        lkf_transition_fn transition, void *ctx)
{
    lkf_sparse_t F;
    double Q[LKF_NPACK(LKF_NMAX)], u[LKF_NMAX];
    double xf[W], xp[W], dx[W], inv[W];
    size_t size;
    uint64_t k;
    int i, j, m, e;
    if (!ws || !st || !st->read || !st->write || !transition || n < 1 ||
        n > LKF_NMAX || user_bytes > LKF_USER_MAX)
        return LKF_E_ARG;
    if (nrec == 0) return LKF_OK;
    size = lkf_record_size(n, user_bytes);
    memset(ws, 0, sizeof *ws);

    if (st->read(st->ctx, nrec - 1, ws->rec, size) != 0) return LKF_E_STORAGE;
    unpack(ws->rec, n, ws->xs, ws->Ps, 0);
    memcpy(ws->user_next, ws->rec + size - user_bytes, user_bytes);

    for (k = nrec - 1; k-- > 0;) {
        double (*FP)[W] = ws->FP, (*L)[W] = ws->Pp, (*D)[W] = ws->D, (*E)[W] = ws->E;
        double (*Pf)[W] = ws->Pf;
        if (st->read(st->ctx, k, ws->rec, size) != 0) return LKF_E_STORAGE;
        unpack(ws->rec, n, xf, Pf, 0);   /* padding of Pf stays 0 */

        F.nnz = 0;
        memset(Q, 0, sizeof Q);
        memset(u, 0, sizeof u);
        if (transition(ctx, ws->user_next, &F, Q, u) != 0) return LKF_E_CALLBACK;
        if (!sparse_ok(&F, n) || !all_finite(F.val, F.nnz) ||
            !all_finite(Q, LKF_NPACK(n)) || !all_finite(u, n))
            return LKF_E_CALLBACK;

        /* x_p = F x_f + u;  FP = F P_f;  P_p = FP F' + Q (in L) */
        for (i = 0; i < W; i++) xp[i] = i < n ? u[i] : 0.0;
        for (e = 0; e < F.nnz; e++) xp[F.row[e]] += F.val[e] * xf[F.col[e]];
        sandwich(&F, &Pf[0][0], Q, n, FP, L);
        /* D = P_s1 - P_p */
        for (i = 0; i < W; i++) row_sub(D[i], ws->Ps[i], L[i]);
        /* P_p = L L' (padding: identity, so the padded solution stays 0) */
        for (i = n; i < W; i++) L[i][i] = 1.0;
        if (lkf_cholesky(L, W) != LKF_OK) return LKF_E_NOT_PD;
        for (i = 0; i < W; i++) inv[i] = 1.0 / L[i][i];
        /* C' = P_p^-1 FP: L Y = FP, then L' C' = Y, row by row */
        for (i = 0; i < W; i++) {
            double acc[W];
            memcpy(acc, FP[i], sizeof acc);
            for (m = 0; m < i; m++) AXPY(acc, -L[i][m], FP[m]);
            row_scale(acc, inv[i]);
            memcpy(FP[i], acc, sizeof acc);
        }
        for (i = W; i-- > 0;) {
            double acc[W];
            memcpy(acc, FP[i], sizeof acc);
            for (m = i + 1; m < W; m++) AXPY(acc, -L[m][i], FP[m]);
            row_scale(acc, inv[i]);
            memcpy(FP[i], acc, sizeof acc);
        }
        /* FP holds C' (FP[m][i] = C[i][m]).
         * x_s = x_f + C (x_s1 - x_p) = x_f + sum_m dx_m C'[m][.] */
        for (i = 0; i < W; i++) dx[i] = ws->xs[i] - xp[i];
        memcpy(ws->xs, xf, sizeof xf);
        for (m = 0; m < W; m++) AXPY(ws->xs, dx[m], FP[m]);
        /* E = D C';  P_s = P_f + C E (rows), then mirrored: exact symmetry */
        for (i = 0; i < W; i++) {
            double acc[W] = {0};
            for (m = 0; m < W; m++) AXPY(acc, D[i][m], FP[m]);
            memcpy(E[i], acc, sizeof acc);
        }
        for (i = 0; i < W; i++) {
            double acc[W];
            memcpy(acc, Pf[i], sizeof acc);
            for (m = 0; m < W; m++) AXPY(acc, FP[m][i], E[m]);
            memcpy(ws->Ps[i], acc, sizeof acc);
        }
        for (i = 0; i < W; i++)
            for (j = 0; j < i; j++) ws->Ps[j][i] = ws->Ps[i][j];
        /* Rewrite record k with the smoothed estimate, keeping its user bytes. */
        memcpy(ws->user_next, ws->rec + size - user_bytes, user_bytes);
        pack(ws->rec, n, ws->xs, &ws->Ps[0][0], ws->user_next, user_bytes);
        if (st->write(st->ctx, k, ws->rec, size) != 0) return LKF_E_STORAGE;
    }
    return LKF_OK;
}
