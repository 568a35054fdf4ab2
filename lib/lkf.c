/*
 * lkf.c — generic fixed-size linear Kalman filter and RTS smoother.
 * Contract in lkf.h.  References: Gelb, Applied Optimal Estimation (1974),
 * Table 4.2-1 (discrete Kalman filter) and Table 5.2-2 (RTS smoother);
 * Bierman, Factorization Methods (1977) for the Joseph form of a scalar
 * update; Golub & Van Loan, Matrix Computations (4th ed.), §4.1 for the
 * LDL' factorisation of the RTS solve.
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
    case LKF_E_ASYMMETRIC: return "matrix not symmetric (beyond rounding, LKF_SYM_TOL)";
    }
    return "unknown status";
}

static int finite(double v) { return v - v == 0.0; }

/*
 * All matrices are LKF_NMAX x LKF_NMAX with the states beyond n ("padding")
 * kept exactly zero (lkf_init and the record unpacking zero them, and every
 * operation below maps zero padding to zero padding).  A row is handled as
 * a whole: W / VL vectors of VL doubles (GNU vector extension, VL = 4: two
 * AVX2 registers per row at W = 8; VL = 1, plain doubles, elsewhere), with
 * constant bounds, so the kernels unroll completely and keep their
 * accumulators in registers.  Padding columns cost flops but no control
 * flow; padding ROWS contribute exact zeros, so the row loops may stop at
 * n: they run to `nr`, which is n when n == LKF_FAST_N (a compile-time
 * constant, everything unrolled) and W otherwise (the generic path).  The
 * two give bit-identical results.
 */
#define W LKF_NMAX
/* Targets with SIMD for doubles only: elsewhere (e.g. Cortex-M7) GCC would
 * emulate the vectors through the stack. */
#if defined(__GNUC__) && (LKF_NMAX % 4 == 0) && !defined(LKF_NO_VECTOR) && \
    (defined(__x86_64__) || defined(__aarch64__))
typedef double vec_t __attribute__((vector_size(32)));
/* unaligned loads and stores (records mapped in place lie at any address) */
typedef double vecu_t __attribute__((vector_size(32), aligned(1), may_alias));
#define VL 4
#define VLOAD(p) (*(const vecu_t *)(const void *)(p))
#define VSTORE(p, v) (*(vecu_t *)(void *)(p) = (v))
#else
typedef double vec_t;
#define VL 1
#define VLOAD(p) (*(p))
#define VSTORE(p, v) (*(p) = (v))
#endif
#define NV (W / VL)
typedef struct { vec_t v[NV]; } vrow;

/* Full unrolling and forced inlining of the specialised kernels, except
 * when optimising for size (the embedded build keeps one generic copy). */
#if defined(__GNUC__) && !defined(__OPTIMIZE_SIZE__)
#define LKF_INLINE static inline __attribute__((always_inline))
#define LKF_SPECIALISE 1
#elif defined(__GNUC__)
#define LKF_INLINE static __attribute__((noinline))   /* one frame each */
#define LKF_SPECIALISE 0
#else
#define LKF_INLINE static
#define LKF_SPECIALISE 0
#endif
#if defined(__GNUC__) && !defined(__clang__) && __GNUC__ >= 8 && !defined(__OPTIMIZE_SIZE__)
#define UNROLL _Pragma("GCC unroll 16")
#else
#define UNROLL
#endif
/* CALL_N(f, n, args...) calls f(args..., N, NR) with N = n and the row
 * count NR: constants for n == LKF_FAST_N, (n, W) otherwise. */
#if LKF_SPECIALISE && LKF_FAST_N >= 1 && LKF_FAST_N <= LKF_NMAX
#define CALL_N(res, f, n, ...) \
    do { if ((n) == LKF_FAST_N) res f(__VA_ARGS__, LKF_FAST_N, LKF_FAST_N); \
         else res f(__VA_ARGS__, (n), W); } while (0)
#else
#define CALL_N(res, f, n, ...) do { res f(__VA_ARGS__, (n), W); } while (0)
#endif

/* Compiler barrier: the scalars of a row just stored are then broadcast
 * from memory (one instruction) instead of being extracted lane by lane
 * from registers the compiler keeps alive for it. */
#if defined(__GNUC__) && !defined(__OPTIMIZE_SIZE__)
#define FENCE() __asm__ __volatile__("" ::: "memory")
#else
#define FENCE() ((void)0)
#endif

static inline vrow vld(const double *p)
{
    vrow r;
    int k;
    for (k = 0; k < NV; k++) r.v[k] = VLOAD(p + VL * k);
    return r;
}
static inline void vst(double *p, vrow r)
{
    int k;
    for (k = 0; k < NV; k++) VSTORE(p + VL * k, r.v[k]);
}
static inline vrow vzero(void)
{
    vrow r;
    memset(&r, 0, sizeof r);
    return r;
}
/* a + s x, on the vectors from the one holding column c0 on (the others
 * of a are returned unchanged) */
static inline vrow vfma_from(vrow a, double s, vrow x, int c0)
{
    int k;
    for (k = c0 / VL; k < NV; k++) a.v[k] += s * x.v[k];
    return a;
}
static inline vrow vfma(vrow a, double s, vrow x) { return vfma_from(a, s, x, 0); }
static inline vrow vfms_from(vrow a, double s, vrow x, int c0)
{
    int k;
    for (k = c0 / VL; k < NV; k++) a.v[k] -= s * x.v[k];
    return a;
}
/* a + b .* c */
static inline vrow vfma_vv(vrow a, vrow b, vrow c)
{
    int k;
    for (k = 0; k < NV; k++) a.v[k] += b.v[k] * c.v[k];
    return a;
}
static inline vrow vscale(vrow a, double s)
{
    int k;
    for (k = 0; k < NV; k++) a.v[k] *= s;
    return a;
}
static inline vrow vmul(vrow a, vrow b)
{
    int k;
    for (k = 0; k < NV; k++) a.v[k] *= b.v[k];
    return a;
}
static inline vrow vsub(vrow a, vrow b)
{
    int k;
    for (k = 0; k < NV; k++) a.v[k] -= b.v[k];
    return a;
}

/* p[0..W) = 0 and d[0..W) = s[0..W) (plain loops on scalar targets, where
 * a vrow temporary is a stack copy). */
#if VL == 1
#define ROW_ZERO(p) do { int z_; for (z_ = 0; z_ < W; z_++) (p)[z_] = 0.0; } while (0)
#define ROW_COPY(d, s) do { int z_; for (z_ = 0; z_ < W; z_++) (d)[z_] = (s)[z_]; } while (0)
#else
#define ROW_ZERO(p) vst((p), vzero())
#define ROW_COPY(d, s) vst((d), vld(s))
#endif

/* all finite?  v * 0 is 0 for a finite v and NaN otherwise; summed in
 * independent vector lanes, off the critical path. */
LKF_INLINE int all_finite(const double *v, int n)
{
    vec_t a = {0};
    double s = 0.0;
    int i;
    for (i = 0; i + VL <= n; i += VL) a += VLOAD(v + i) * 0.0;
    for (; i < n; i++) s += v[i] * 0.0;
    {
        double t[VL];
        int k;
        memcpy(t, &a, sizeof t);
        for (k = 0; k < VL; k++) s += t[k];
    }
    return s == 0.0;
}

/* Start of row i in a packed upper triangle of an n x n matrix. */
#define PK0(i, n) ((i) * (n) - (i) * ((i) - 1) / 2)

#if VL == 4 && W == 8 && defined(__GNUC__) && !defined(__clang__) && !defined(LKF_NO_SHUFFLE)
/*
 * The symmetric 8 x 8 helpers on whole vectors (GCC's __builtin_shuffle):
 * no scalar stores into rows that are then loaded as vectors (which would
 * defeat store forwarding), fewer instructions than element by element.
 * Pure data movement: the same results as the scalar versions below.
 */
#define LKF_VSYM 1
typedef long long vmask_t __attribute__((vector_size(32)));
#define SHUF(a, b, i0, i1, i2, i3) __builtin_shuffle((a), (b), (vmask_t){i0, i1, i2, i3})

/* 4 x 4 transpose of rows a..d */
static inline void transpose4(vec_t a, vec_t b, vec_t c, vec_t d, vec_t *o0, vec_t *o1,
                              vec_t *o2, vec_t *o3)
{
    const vec_t t0 = SHUF(a, b, 0, 4, 2, 6), t1 = SHUF(a, b, 1, 5, 3, 7);
    const vec_t t2 = SHUF(c, d, 0, 4, 2, 6), t3 = SHUF(c, d, 1, 5, 3, 7);
    *o0 = SHUF(t0, t2, 0, 1, 4, 5);
    *o1 = SHUF(t1, t3, 0, 1, 4, 5);
    *o2 = SHUF(t0, t2, 2, 3, 6, 7);
    *o3 = SHUF(t1, t3, 2, 3, 6, 7);
}

/* lower triangle := upper triangle of the 8 rows r */
static inline void mirror8(vrow r[8])
{
    vec_t t0, t1, t2, t3;
    int b;
    transpose4(r[0].v[1], r[1].v[1], r[2].v[1], r[3].v[1],
               &r[4].v[0], &r[5].v[0], &r[6].v[0], &r[7].v[0]);
    for (b = 0; b < 2; b++) {
        transpose4(r[4 * b].v[b], r[4 * b + 1].v[b], r[4 * b + 2].v[b], r[4 * b + 3].v[b],
                   &t0, &t1, &t2, &t3);
        (void)t0;
        r[4 * b + 1].v[b] = SHUF(r[4 * b + 1].v[b], t1, 4, 1, 2, 3);
        r[4 * b + 2].v[b] = SHUF(r[4 * b + 2].v[b], t2, 4, 5, 2, 3);
        r[4 * b + 3].v[b] = SHUF(r[4 * b + 3].v[b], t3, 4, 5, 6, 3);
    }
}

/* v with its lanes of column index c0 + l >= n set to 0 (a macro: a
 * function returning a 32-byte vector would change the ABI without AVX) */
#define MASK_COLS(v, c0, n) \
    ((vec_t)((vmask_t)(v) & ((vmask_t){(c0), (c0) + 1, (c0) + 2, (c0) + 3} < (long long)(n))))

LKF_INLINE void mirror_upper(double P[W][W], int n)
{
    vrow r[W];
    int i;
    (void)n;                             /* the padding is 0 on both sides */
    for (i = 0; i < W; i++) r[i] = vld(P[i]);
    mirror8(r);
    for (i = 0; i < W; i++) vst(P[i], r[i]);
}

/* The rows r of P += Q (packed upper, n) on the upper triangle, then
 * mirrored when `mirror` (else the lower triangle is left undefined).  Row
 * i of Q as vectors: loaded from the packed array at offset PK0(i) - i, so
 * that lane j holds Q_ij for i <= j < n; lanes j >= n are masked to 0
 * (padding) and lanes j < i (the lower triangle) are overwritten by the
 * mirror.  A vector that would reach past the NPACK(n) doubles of Q (the
 * last row's, n < W) is gathered element by element.  Q is read where it
 * lies: a copy stored just before would be loaded across its stores, which
 * defeats store forwarding (the caller's Q has had time to drain). */
LKF_INLINE void add_packed_rows(vrow r[W], const double *Q, int n, int mirror)
{
    int i, k, l;
    UNROLL for (i = 0; i < n; i++)
        for (k = 0; k < NV; k++) {
            const int o = PK0(i, n) - i + VL * k;    /* Q index of lane 0 */
            if (o + VL <= LKF_NPACK(n)) {
                r[i].v[k] += MASK_COLS(VLOAD(Q + o), VL * k, n);
            } else {                     /* would read past Q: element-wise */
                vec_t q;
                for (l = 0; l < VL; l++) q[l] = VL * k + l >= i && VL * k + l < n ? Q[o + l] : 0.0;
                r[i].v[k] += q;
            }
        }
    if (mirror) mirror8(r);
}

/* x (n) and the full symmetric P (rows < n; the padding is not touched, the
 * caller keeps it 0) from a record.  The vector loads reach at most 8 W
 * bytes past the packed P, inside LKF_RECORD_MAX. */
LKF_INLINE void unpack_rows(const uint8_t *rec, vrow r[W], int n)
{
    const double *pk = (const double *)(const void *)(rec + 8u * (size_t)n);
    int i, k;
    for (i = 0; i < W; i++) r[i] = vzero();
    UNROLL for (i = 0; i < n; i++)
        for (k = 0; k < NV; k++)
            r[i].v[k] = MASK_COLS(VLOAD(pk + PK0(i, n) - i + VL * k), VL * k, n);
    mirror8(r);
}
LKF_INLINE void unpack_xp(const uint8_t *rec, double *x, double P[W][W], int n)
{
    vrow r[W];
    int i;
    memcpy(x, rec, 8u * (size_t)n);
    unpack_rows(rec, r, n);
    UNROLL for (i = 0; i < n; i++) vst(P[i], r[i]);
}
/* P (n x n row-major, caller's) from a record: rows written whole (W
 * doubles, the tail overwritten by the next row) while that stays inside
 * the n x n array, the last ones exactly. */
LKF_INLINE void unpack_dense(const uint8_t *rec, double *P, int n)
{
    vrow r[W];
    int i;
    unpack_rows(rec, r, n);
    UNROLL for (i = 0; i < n; i++) {
        if (i * n + W <= n * n) {
            vst(P + i * n, r[i]);
        } else {
            double t[W];
            vst(t, r[i]);
            memcpy(P + i * n, t, 8u * (size_t)n);
        }
    }
}
#else
/* P[j][i] = P[i][j] for i < j < n: exact symmetry from the upper triangle. */
LKF_INLINE void mirror_upper(double P[W][W], int n)
{
    int i, j;
    UNROLL for (i = 0; i < n; i++)
        UNROLL for (j = i + 1; j < n; j++) P[j][i] = P[i][j];
}

/* P += Q (packed upper) on the upper triangle, then mirrored when
 * `mirror` (else the lower triangle is left undefined). */
LKF_INLINE void add_packed(double P[W][W], const double *Q, int n, int mirror)
{
    int i, j, q = 0;
    /* Q[q] with q = PK0(i, n) + j - i, counted */
    UNROLL for (i = 0; i < n; i++)
        UNROLL for (j = i; j < n; j++) {
            const double v = P[i][j] + Q[q++];
            P[i][j] = v;
            if (mirror) P[j][i] = v;
        }
}

/* The padding of x and P is not touched (the caller keeps it zero). */
LKF_INLINE void unpack_xp(const uint8_t *rec, double *x, double P[W][W], int n)
{
    int i;
    memcpy(x, rec, 8u * (size_t)n);
    UNROLL for (i = 0; i < n; i++)
        memcpy(&P[i][i], rec + 8u * (size_t)(n + PK0(i, n)), 8u * (size_t)(n - i));
    mirror_upper(P, n);
}
#endif

/* Bytes unpack_xp / unpack_dense may read past a record's packed P (the
 * vector loads of its last rows: W - n doubles); a record read in place
 * (lkf_storage_t.map) is unpacked where it lies only when its user bytes
 * cover them, else from a copy. */
#ifdef LKF_VSYM
#define UNPACK_IN_PLACE(user_bytes, n) ((user_bytes) >= 8u * (size_t)(W - (n)))
#else
#define UNPACK_IN_PLACE(user_bytes, n) ((void)(user_bytes), (void)(n), 1)
#endif

/* Record payload <-> x (W, zero-padded) and full symmetric P. */
LKF_INLINE void pack_xp(uint8_t *rec, const double *x, const double *P /* W x W */, int n)
{
    int i;
    memcpy(rec, x, 8u * (size_t)n);
    UNROLL for (i = 0; i < n; i++)
        memcpy(rec + 8u * (size_t)(n + PK0(i, n)), P + (W + 1) * i, 8u * (size_t)(n - i));
}

/*
 * F = diag(d) + N, split once per call: the diagonal d (summed duplicates,
 * zero-padded) and the indices of the off-diagonal entries N.  Checks every
 * index < n (LKF_E_ARG) and every value finite (LKF_E_NONFINITE), in one
 * pass.
 */
typedef lkf_fsplit_t fsplit_t;          /* lkf.h */

LKF_INLINE lkf_status_t split_F(const lkf_sparse_t *F, int n, fsplit_t *s)
{
    double fin = 0.0;
    int e, nc = 0;
    if (F->nnz < 0 || F->nnz > LKF_NNZ_MAX) return LKF_E_ARG;
    ROW_ZERO(s->d);
    for (e = 0; e < F->nnz; e++) {
        const int r = F->row[e], c = F->col[e];
        const double v = F->val[e];
        if (r >= n || c >= n) return LKF_E_ARG;
        fin += v * 0.0;
        if (r == c) s->d[r] += v;
        else s->off[nc++] = (uint8_t)e;
    }
    s->nc = nc;
    return fin == 0.0 ? LKF_OK : LKF_E_NONFINITE;
}

/* y = F x + u (x, y: W, zero-padded; u: W, zero-padded) */
LKF_INLINE void apply_F(const lkf_sparse_t *F, const fsplit_t *s,
                        const double *x, const double *u, double *y)
{
    int e;
#if VL == 1
    /* Scalar targets (VL = 1, the Cortex-M7): the kernels below work on
     * the rows where they lie instead of on vrow values, which GCC keeps
     * as 64-byte copies on the stack there (-Os: frames of 500-1000 bytes
     * per kernel).  Each element gets the same operations in the same order
     * as in the vrow code: the results are bit-identical (test-m7). */
    for (e = 0; e < W; e++) y[e] = u[e] + s->d[e] * x[e];
#else
    vst(y, vfma_vv(vld(u), vld(s->d), vld(x)));
#endif
    for (e = 0; e < s->nc; e++) {
        const int k = s->off[e];
        y[F->row[k]] += F->val[k] * x[F->col[k]];
    }
}

/*
 * P = F A F' + Q for a sparse F = diag(d) + N and a symmetric A (G = F A
 * on the way):
 *   G = F A  = d .* A (rows scaled) + sum_N v A[c] into G[r]
 *   P = G F' = G .* d' (columns scaled) + sum_N v G[., c] into P[., r]
 * so the common case (a diagonal plus a few couplings, the 7-state model
 * has 7 + 3) costs a few row operations and no transpose; the column
 * operations only touch the upper triangle.  Q is packed and added to the
 * upper triangle, which is then mirrored when `mirror`: P is exactly
 * symmetric (else only its upper triangle is defined).  P may be A.  Rows
 * >= nr of G and P are not written.
 */
LKF_INLINE void sandwich(const lkf_sparse_t *F, const fsplit_t *s,
                         const double *A /* W x W */, const double *Q,
                         double (*G)[W], double (*P)[W], int mirror, int n, int nr, int ncol)
{
    int e, i;
#if VL == 1
    /* rows < nr, columns < ncol of G and P (the prediction: n, n, its
     * padding is read by nothing; the RTS gain: all, which the LDL' of the
     * padded P_p reads) */
    for (i = 0; i < nr; i++) {
        int j;
        for (j = 0; j < ncol; j++) G[i][j] = A[W * i + j] * s->d[i];
    }
    for (e = 0; e < s->nc; e++) {
        const int k = s->off[e], r = F->row[k], c = F->col[k];
        const double v = F->val[k];
        int j;
        for (j = 0; j < ncol; j++) G[r][j] += v * A[W * c + j];
    }
#else
    (void)ncol;
    UNROLL for (i = 0; i < nr; i++) vst(G[i], vscale(vld(A + W * i), s->d[i]));
    for (e = 0; e < s->nc; e++) {
        const int k = s->off[e], r = F->row[k], c = F->col[k];
        vst(G[r], vfma(vld(G[r]), F->val[k], vld(A + W * c)));
    }
#endif
#ifdef LKF_VSYM
    /* the rows of P stay in registers: the column operations add v G[i][c]
     * to lane r of every row as a vector (v in lane r, 0 elsewhere), the
     * same fused multiply-add as the scalar one; a row stored scalar by
     * scalar and then loaded as vectors would wait for the stores. */
    {
        const vrow dv = vld(s->d);
        vrow p[W];
        FENCE();
        UNROLL for (i = 0; i < W; i++) p[i] = i < nr ? vmul(vld(G[i]), dv) : vld(P[i]);
        for (e = 0; e < s->nc; e++) {
            const int k = s->off[e], r = F->row[k], c = F->col[k];
            const int h = r / VL;
            const double v = F->val[k];
            const vec_t ve = (vec_t)((vmask_t)(vec_t){v, v, v, v} &
                                     ((vmask_t){0, 1, 2, 3} == (long long)(r - VL * h)));
            int b;
            UNROLL for (b = 0; b < NV; b++)
                if (b == h) UNROLL for (i = 0; i < nr; i++) p[i].v[b] += G[i][c] * ve;
        }
        add_packed_rows(p, Q, n, mirror);
        UNROLL for (i = 0; i < W; i++) vst(P[i], p[i]);
    }
#else
    {
        /* (through a pointer: GCC 12 -O3 otherwise warns that the caller's
         * fsplit_t may be uninitialised) */
        const double *const dg = s->d;
        for (i = 0; i < nr; i++) {
            int j;
            /* the upper triangle (the lower one is mirrored or never read) */
            for (j = i; j < ncol; j++) P[i][j] = G[i][j] * dg[j];
        }
    }
    for (e = 0; e < s->nc; e++) {
        const int k = s->off[e], r = F->row[k], c = F->col[k];
        const double v = F->val[k];
        for (i = 0; i <= r; i++) P[i][r] += v * G[i][c];   /* upper part */
    }
    add_packed(P, Q, n, mirror);
#endif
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

static int row_ok(const lkf_row_t *h, int n)
{
    int e;
    if (h->nnz < 1 || h->nnz > n) return 0;
    for (e = 0; e < h->nnz; e++)
        if (h->idx[e] >= n || !finite(h->val[e])) return 0;
    return 1;
}

/* lkf_cholesky on rows `stride` doubles apart (small matrices on a small
 * stack); the same operations. */
static lkf_status_t cholesky_s(double *A, int stride, int n)
{
    int i, j, k;
    /* A = L L' (Cholesky–Banachiewicz, row by row), L in the lower triangle;
     * the strict upper triangle is left as it was (nothing here reads it). */
    for (i = 0; i < n; i++) {
        double *restrict Li = A + stride * i;
        for (j = 0; j < i; j++) {
            const double *restrict Lj = A + stride * j;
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

lkf_status_t lkf_cholesky(double A[LKF_NMAX][LKF_NMAX], int n)
{
    return cholesky_s(&A[0][0], LKF_NMAX, n);
}

lkf_status_t lkf_init(lkf_t *kf, int n, const double *x0, const double *P0)
{
    /* A: the symmetrised P0; its Cholesky factor replaces the lower
     * triangle and the diagonal, the strict upper triangle stays A's (the
     * diagonal of A is P0's). */
    double A[LKF_NMAX][LKF_NMAX];
    int i, j;
    if (!kf || !x0 || !P0 || n < 1 || n > LKF_NMAX) return LKF_E_ARG;
    for (i = 0; i < n; i++) {
        if (!finite(x0[i])) return LKF_E_NONFINITE;
        for (j = 0; j < n; j++)
            if (!finite(P0[i * n + j])) return LKF_E_NONFINITE;
    }
    /* Symmetric to rounding (lkf.h): the mean of the two halves, written so
     * that equal halves give themselves exactly (no overflow of a + b). */
    for (i = 0; i < n; i++) {
        A[i][i] = P0[i * n + i];
        for (j = i + 1; j < n; j++) {
            const double a = P0[i * n + j], b = P0[j * n + i];
            if (a != b) {
                const double tol = LKF_SYM_TOL * sqrt(fabs(P0[i * n + i]) * fabs(P0[j * n + j]));
                if (!(fabs(b - a) <= tol)) return LKF_E_ASYMMETRIC;
                A[i][j] = A[j][i] = a + 0.5 * (b - a);
            } else {
                A[i][j] = A[j][i] = a;
            }
        }
    }
    if (lkf_cholesky(A, n) != LKF_OK) return LKF_E_NOT_PD;
    memset(kf, 0, sizeof *kf);
    kf->n = n;
    for (i = 0; i < n; i++) {
        kf->x[i] = x0[i];
        kf->P[i][i] = P0[i * n + i];
        for (j = i + 1; j < n; j++) kf->P[i][j] = kf->P[j][i] = A[i][j];
    }
    return LKF_OK;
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


/*
 * x = F x + u,  P = F P F' + Q  (Gelb Table 4.2-1).
 * With F given by its nnz entries, F P costs nnz row operations and (F P) F'
 * a row scaling per row plus a column operation per off-diagonal entry: for
 * the 7-state model (10 non-zeros) about 100 multiply-adds instead of
 * 2 n^3 = 686 for the dense products.
 */
LKF_INLINE lkf_status_t predict_n(lkf_t *kf, const lkf_sparse_t *F, const double *Q,
                                  const double *u, double G[W][W], int n, int nr)
{
    double xn[W], up[W];
    fsplit_t s;
    lkf_status_t st = split_F(F, n, &s);
    if (st != LKF_OK) return st;
    if (!all_finite(Q, LKF_NPACK(n)) || (u && !all_finite(u, n))) return LKF_E_NONFINITE;
    ROW_ZERO(up);
    if (u) memcpy(up, u, 8u * (size_t)n);
    apply_F(F, &s, kf->x, up, xn);
    sandwich(F, &s, &kf->P[0][0], Q, G, kf->P, 1, n, VL == 1 ? n : nr, n);
    ROW_COPY(kf->x, xn);
    return LKF_OK;
}

lkf_status_t lkf_predict_ws(lkf_t *kf, const lkf_sparse_t *F, const double *Q,
                            const double *u, double G[LKF_NMAX][LKF_NMAX])
{
    lkf_status_t st;
    if (!kf || !F || !Q || !G) return LKF_E_ARG;   /* (F's entries: split_F) */
    CALL_N(st =, predict_n, kf->n, kf, F, Q, u, G);
    return st;
}

lkf_status_t lkf_predict(lkf_t *kf, const lkf_sparse_t *F, const double *Q,
                         const double *u)
{
    double G[W][W];
    return lkf_predict_ws(kf, F, Q, u, G);
}

/*
 * Scalar update, Joseph form (Bierman 1977, ch. II; Gelb eq. 4.2-19 with
 * the gain K = P h' / S):
 *     s  = P h'            S = h s + r            K = s / S
 *     M  = (I - K h) P  = P - K s'
 *     P+ = M (I - K h)' + K r K' = M - t K' + r K K',  t = M h' = s - K (h s)
 *     x+ = x + K (z - h x - d)
 * (t from the rows of P: P is exactly symmetric, so P h' = s.)  h has few
 * non-zeros, so s costs O(nnz n); each row of P+ is
 *     P+[i] = P[i] - K_i s + (r K_i - t_i) K,
 * two row operations, and the upper triangle is mirrored: exact symmetry.
 */
#if VL == 1
/* The scalar form (see apply_F): the same operations per element. */
LKF_INLINE lkf_status_t update_n(lkf_t *kf, const lkf_row_t *h, double z, double d,
                                 double r, lkf_update_info_t *info, int n, int nr)
{
    double sm[W], K[W], t[W];
    double hs = 0.0, hx = 0.0, nu, S, iS;
    int i, j, e;
    /* rows and columns < n: the padding (zero) is read by nothing */
    (void)nr;
    for (j = 0; j < n; j++) sm[j] = 0.0;
    for (e = 0; e < h->nnz; e++) {
        const double v = h->val[e];
        const double *Pr = kf->P[h->idx[e]];
        for (j = 0; j < n; j++) sm[j] += v * Pr[j];
    }
    for (e = 0; e < h->nnz; e++) {
        hs += h->val[e] * sm[h->idx[e]];
        hx += h->val[e] * kf->x[h->idx[e]];
    }
    nu = z - (hx + d);
    S = hs + r;
    if (!(S > 0.0) || !finite(S) || !finite(nu)) return LKF_E_NOT_PD;
    if (info) {
        info->innovation = nu;
        info->innovation_var = S;
        info->test_ratio = nu * nu / S;
    }
    iS = 1.0 / S;
    for (j = 0; j < n; j++) {
        K[j] = sm[j] * iS;
        t[j] = sm[j] - hs * K[j];
    }
    for (i = 0; i < n; i++) {
        double *Pi = kf->P[i];
        const double Ki = K[i], ci = r * K[i] - t[i];
        for (j = i; j < n; j++) {
            const double p = Pi[j] - Ki * sm[j];
            Pi[j] = p + ci * K[j];
        }
    }
    for (j = 0; j < n; j++) kf->x[j] = kf->x[j] + nu * K[j];
    mirror_upper(kf->P, n);
    return LKF_OK;
}
#else
LKF_INLINE lkf_status_t update_n(lkf_t *kf, const lkf_row_t *h, double z, double d,
                                 double r, lkf_update_info_t *info, int n, int nr)
{
    double sm[W], K[W], t[W];
    vrow s = vzero(), Kv, tv;
    double hs = 0.0, hx = 0.0, nu, S, iS;
    int i, e;
    /* s = P h' = sum_e h_e P[idx_e] (P symmetric: rows, not columns) */
    for (e = 0; e < h->nnz; e++) s = vfma(s, h->val[e], vld(kf->P[h->idx[e]]));
    vst(sm, s);
    for (e = 0; e < h->nnz; e++) {
        hs += h->val[e] * sm[h->idx[e]];
        hx += h->val[e] * kf->x[h->idx[e]];
    }
    nu = z - (hx + d);
    S = hs + r;
    if (!(S > 0.0) || !finite(S) || !finite(nu)) return LKF_E_NOT_PD;
    if (info) {
        info->innovation = nu;
        info->innovation_var = S;
        info->test_ratio = nu * nu / S;
    }
    iS = 1.0 / S;
    Kv = vscale(s, iS);
    tv = vfms_from(s, hs, Kv, 0);
    vst(K, Kv);
    vst(t, tv);
    FENCE();
    UNROLL for (i = 0; i < nr; i++) {
        vrow p = vld(kf->P[i]);
        p = vfms_from(p, K[i], s, i);
        p = vfma_from(p, r * K[i] - t[i], Kv, i);
        vst(kf->P[i], p);
    }
    vst(kf->x, vfma(vld(kf->x), nu, Kv));
    mirror_upper(kf->P, n);
    return LKF_OK;
}
#endif
lkf_status_t lkf_update_scalar(lkf_t *kf, const lkf_row_t *h, double z,
                               double d, double r, lkf_update_info_t *info)
{
    lkf_status_t st;
    if (!kf || !h) return LKF_E_ARG;
    if (!row_ok(h, kf->n)) return LKF_E_ARG;
    if (!finite(z) || !finite(d) || !finite(r)) return LKF_E_NONFINITE;
    if (!(r > 0.0)) return LKF_E_ARG;
    CALL_N(st =, update_n, kf->n, kf, h, z, d, r, info);
    return st;
}

lkf_status_t lkf_innovation(const lkf_t *kf, int m, const lkf_row_t *H,
                            const double *z, const double *d, const double *R,
                            double *nu, double *S, double *nis)
{
    double Sm[LKF_MMAX][LKF_MMAX], v[LKF_MMAX], w[LKF_MMAX];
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
    if (cholesky_s(&Sm[0][0], LKF_MMAX, m) != LKF_OK) return LKF_E_NOT_PD;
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
/* Rows of L^-1 H, L^-1 z, L^-1 d for R = L L' (the correlated case of
 * lkf_update), in a frame of their own: L is not on the stack during the
 * updates. */
#if defined(__GNUC__)
__attribute__((noinline))
#endif
static lkf_status_t whiten(const lkf_t *kf, int m, const lkf_row_t *H, const double *z,
                           const double *d, const double *R, lkf_row_t *Hw,
                           double *zw, double *dw, double *rw)
{
    double L[LKF_MMAX][LKF_MMAX];
    int i, j, k;
    for (i = 0; i < m; i++)
        for (j = 0; j < m; j++) L[i][j] = R[i * m + j];
    if (cholesky_s(&L[0][0], LKF_MMAX, m) != LKF_OK) return LKF_E_NOT_PD;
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
    return LKF_OK;
}

/* The scalar updates of lkf_update, all-or-nothing: run on a copy, committed
 * on success (a frame of its own, without the whitening's). */
#if defined(__GNUC__)
__attribute__((noinline))
#endif
static lkf_status_t update_seq(lkf_t *kf, int m, const lkf_row_t *H, const double *zw,
                               const double *dw, const double *rw)
{
    lkf_t trial = *kf;
    int i;
    for (i = 0; i < m; i++) {
        lkf_status_t st = lkf_update_scalar(&trial, &H[i], zw[i], dw[i], rw[i], NULL);
        if (st != LKF_OK) return st;
    }
    *kf = trial;
    return LKF_OK;
}

/* The correlated case of lkf_update: whitened rows, then the updates. */
#if defined(__GNUC__)
__attribute__((noinline))
#endif
static lkf_status_t update_whitened(lkf_t *kf, int m, const lkf_row_t *H, const double *z,
                                    const double *d, const double *R)
{
    double zw[LKF_MMAX], dw[LKF_MMAX], rw[LKF_MMAX];
    lkf_row_t Hw[LKF_MMAX];
    const lkf_status_t st = whiten(kf, m, H, z, d, R, Hw, zw, dw, rw);
    if (st != LKF_OK) return st;
    return update_seq(kf, m, Hw, zw, dw, rw);
}

lkf_status_t lkf_update(lkf_t *kf, int m, const lkf_row_t *H, const double *z,
                        const double *d, const double *R)
{
    double zw[LKF_MMAX], dw[LKF_MMAX], rw[LKF_MMAX];
    int i, j, diag = 1;
    if (!kf || !H || !z || !R || m < 1 || m > LKF_MMAX) return LKF_E_ARG;
    for (i = 0; i < m; i++) {
        if (!row_ok(&H[i], kf->n)) return LKF_E_ARG;
        if (!finite(z[i]) || (d && !finite(d[i]))) return LKF_E_NONFINITE;
        for (j = 0; j < m; j++) {
            if (!finite(R[i * m + j])) return LKF_E_NONFINITE;
            if (i != j && R[i * m + j] != 0.0) diag = 0;
        }
    }
    if (!diag) return update_whitened(kf, m, H, z, d, R);
    for (i = 0; i < m; i++) {
        if (!(R[i * m + i] > 0.0)) return LKF_E_NOT_PD;
        zw[i] = z[i];
        dw[i] = d ? d[i] : 0.0;
        rw[i] = R[i * m + i];
    }
    return update_seq(kf, m, H, zw, dw, rw);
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
LKF_INLINE void store_n(uint8_t *rec, const lkf_t *kf, int n, int nr)
{
    (void)nr;
    pack_xp(rec, kf->x, &kf->P[0][0], n);
}

lkf_status_t lkf_store(const lkf_t *kf, const lkf_storage_t *st, uint64_t k,
                       const void *user, size_t user_bytes)
{
    uint8_t rec[LKF_RECORD_MAX], *p = rec;
    size_t size;
    if (!kf || !st || !st->write || user_bytes > LKF_USER_MAX) return LKF_E_ARG;
    size = lkf_record_size(kf->n, user_bytes);
    if (st->map && !(p = st->map(st->ctx, k, size, LKF_MAP_WRITE))) return LKF_E_STORAGE;
    CALL_N(, store_n, kf->n, p, kf);
    if (user_bytes) {
        if (user) memcpy(p + size - user_bytes, user, user_bytes);
        else memset(p + size - user_bytes, 0, user_bytes);
    }
    if (!st->map && st->write(st->ctx, k, rec, size) != 0) return LKF_E_STORAGE;
    return LKF_OK;
}

/* x (n) and P (n x n row-major) from a record; either may be NULL */
LKF_INLINE void load_n(const uint8_t *rec, double *x, double *P, int n, int nr)
{
    int i, j;
    (void)nr;
    if (x) memcpy(x, rec, 8u * (size_t)n);
#ifdef LKF_VSYM
    if (P) unpack_dense(rec, P, n);
    (void)i; (void)j;
#else
    if (P) {
        /* element by element from the record (it may be unaligned) */
        const uint8_t *pk = rec + 8u * (size_t)n;
        UNROLL for (i = 0; i < n; i++)
            UNROLL for (j = i; j < n; j++) {
                double v;
                memcpy(&v, pk + 8u * (size_t)(PK0(i, n) + j - i), 8u);
                P[i * n + j] = v;
                P[j * n + i] = v;
            }
    }
#endif
}

lkf_status_t lkf_load(const lkf_storage_t *st, int n, size_t user_bytes,
                      uint64_t k, double *x, double *P, void *user)
{
    uint8_t rec[LKF_RECORD_MAX];
    const uint8_t *p = rec;
    size_t size;
    if (!st || !st->read || n < 1 || n > LKF_NMAX || user_bytes > LKF_USER_MAX)
        return LKF_E_ARG;
    size = lkf_record_size(n, user_bytes);
    if (st->map) {
        if (!(p = st->map(st->ctx, k, size, LKF_MAP_READ))) return LKF_E_STORAGE;
        if (P && !UNPACK_IN_PLACE(user_bytes, n)) {
            memcpy(rec, p, size);
            p = rec;
        }
    } else if (st->read(st->ctx, k, rec, size) != 0) {
        return LKF_E_STORAGE;
    }
    CALL_N(, load_n, n, p, x, P);
    if (user && user_bytes) memcpy(user, p + size - user_bytes, user_bytes);
    return LKF_OK;
}

/*
 * One backward step (Gelb Table 5.2-2), everything for step k:
 *     x_p = F x_f + u                P_p = F P_f F' + Q       (F, Q, u: into k+1)
 *     C'  = P_p^-1 (F P_f)
 *     x_s = x_f + C (x_s1 - x_p)
 *     P_s = P_f + C (P_s1 - P_p) C'
 * in two stages: the gain (rts_gain: x_p, P_p, C', from record k and the
 * transition alone) for the LKF_RTS_LANES lanes at once, their
 * instructions interleaved, then the recursion (rts_recursion: x_s, P_s)
 * lane by lane.
 * The sparse F makes F P_f and P_p cheap (sandwich).  The solve is an LDL'
 * factorisation (symmetric Gaussian elimination, Golub & Van Loan §4.1):
 * P_p = U' diag(p)^-1 U with U upper triangular and the pivots p on its
 * diagonal, all p > 0 exactly when P_p is positive definite.  It needs no
 * square root, and the forward substitution rides along the elimination:
 * row i of U and of Y = diag(p)^-1 U'^-1 (F P_f) are
 *     U[i] = P_p[i] - sum_{m<i} U[m][i] Us[m],   Us[m] = U[m] / p_m
 *     Y[i] = (F P_f[i] - sum_{m<i} U[m][i] Y[m]) / p_i
 * then C'[i] = Y[i] - sum_{m>i} Us[i][m] C'[m] (back substitution).  Rows of
 * U only from column i on (the rest is never read).  The two products with
 * C are row operations; of P_s (and of P_p, D) only the upper triangle is
 * formed, and stored packed: the smoothed covariance is exactly symmetric.
 * rts_gain returns a bit mask of the lanes whose P_p is not positive
 * definite (0: all are).
 */
#define NL LKF_RTS_LANES
LKF_INLINE unsigned rts_gain(lkf_rts_t *ws, int n, int nr)
{
    lkf_rts_lane_t *const g = ws->lane;
    unsigned bad = 0;
    int i, m, j;
    /* x_p = F x_f + u;  C = F P_f;  P_p = C F' + Q */
    for (j = 0; j < NL; j++) {
        apply_F(&g[j].F, &g[j].fs, g[j].xf, g[j].u, g[j].xp);
        /* P_p: its upper triangle (all the solve and the recursion read) */
        sandwich(&g[j].F, &g[j].fs, &g[j].Pf[0][0], g[j].Q, g[j].C, g[j].Pp, 0, n, nr, W);
        /* padding rows (generic path only): identity, so their solution is 0 */
        for (i = n; i < nr; i++) g[j].Pp[i][i] = 1.0;
    }
    FENCE();
#if VL == 1
    /* The scalar form (see apply_F), on the rows in place: U[i] and Y[i]
     * (in C[i]) are built where they are stored. */
    for (i = 0; i < nr; i++) {
        int c;
        for (j = 0; j < NL; j++) {
            double *Ui = g[j].U[i], *Yi = g[j].C[i];
            /* U and Us from column i on (nothing reads the rest) */
            for (c = i; c < W; c++) Ui[c] = g[j].Pp[i][c];
            for (m = 0; m < i; m++) {
                const double l = g[j].U[m][i];
                const double *Usm = g[j].Us[m], *Ym = g[j].C[m];
                for (c = i; c < W; c++) Ui[c] -= l * Usm[c];
                for (c = 0; c < W; c++) Yi[c] -= l * Ym[c];
            }
            {
                const double p = Ui[i], ip = 1.0 / p;
                if (!(p > 0.0) || !finite(p)) bad |= 1u << j;
                for (c = i; c < W; c++) g[j].Us[i][c] = Ui[c] * ip;
                for (c = 0; c < W; c++) Yi[c] *= ip;
            }
        }
    }
    for (i = nr - 1; i >= 0; i--)
        for (j = 0; j < NL; j++) {
            double *Ci = g[j].C[i];
            int c;
            for (m = i + 1; m < nr; m++) {
                const double l = g[j].Us[i][m];
                const double *Cm = g[j].C[m];
                for (c = 0; c < W; c++) Ci[c] -= l * Cm[c];
            }
        }
#else
    /* LDL' with the forward substitution of F P_f (into Y = C) */
    UNROLL for (i = 0; i < nr; i++) {
        vrow a[NL], y[NL];
        UNROLL for (j = 0; j < NL; j++) {
            a[j] = vld(g[j].Pp[i]);
            y[j] = vld(g[j].C[i]);
        }
        UNROLL for (m = 0; m < i; m++)
            UNROLL for (j = 0; j < NL; j++) {
                const double l = g[j].U[m][i];
                a[j] = vfms_from(a[j], l, vld(g[j].Us[m]), i);
                y[j] = vfms_from(y[j], l, vld(g[j].C[m]), 0);
            }
        UNROLL for (j = 0; j < NL; j++) vst(g[j].U[i], a[j]);
        UNROLL for (j = 0; j < NL; j++) {
            const double p = g[j].U[i][i], ip = 1.0 / p;
            if (!(p > 0.0) || !finite(p)) bad |= 1u << j;
            vst(g[j].Us[i], vscale(a[j], ip));
            vst(g[j].C[i], vscale(y[j], ip));
        }
        FENCE();
    }
    /* back substitution: C' in place of Y */
    UNROLL for (i = nr - 1; i >= 0; i--) {
        vrow c[NL];
        UNROLL for (j = 0; j < NL; j++) c[j] = vld(g[j].C[i]);
        UNROLL for (m = i + 1; m < nr; m++)
            UNROLL for (j = 0; j < NL; j++) c[j] = vfms_from(c[j], g[j].Us[i][m], vld(g[j].C[m]), 0);
        UNROLL for (j = 0; j < NL; j++) vst(g[j].C[i], c[j]);
        FENCE();
    }
#endif
    return bad;
}

/* x_s, P_s of the lane's step from those of the next step (in ws).  Of the
 * symmetric P_p, P_s1, P_s and D only the upper triangles are formed and
 * read (D[i][m] for m < i as D[m][i]). */
LKF_INLINE void rts_recursion(lkf_rts_t *ws, lkf_rts_lane_t *g, int nr)
{
    double (*D)[W] = ws->D;
    double (*E)[W] = g->U;               /* (U is free after the gain) */
    double (*C)[W] = g->C;               /* C' (C[m][i] = C_im) */
    double dx[W];
#if VL == 1
    int i, m, c;
    /* of D, P_s (and P_p) the upper triangles only */
    for (i = 0; i < nr; i++)
        for (c = i; c < W; c++) D[i][c] = ws->Ps[i][c] - g->Pp[i][c];
    for (c = 0; c < W; c++) dx[c] = ws->xs[c] - g->xp[c];
    for (c = 0; c < W; c++) ws->xs[c] = g->xf[c];
    for (m = 0; m < nr; m++)
        for (c = 0; c < W; c++) ws->xs[c] += dx[m] * C[m][c];
    for (i = 0; i < nr; i++) {
        for (c = 0; c < W; c++) E[i][c] = 0.0;
        for (m = 0; m < nr; m++) {
            const double v = m < i ? D[m][i] : D[i][m];
            for (c = 0; c < W; c++) E[i][c] += v * C[m][c];
        }
    }
    for (i = 0; i < nr; i++) {
        double *Psi = ws->Ps[i];
        for (c = i; c < W; c++) Psi[c] = g->Pf[i][c];
        for (m = 0; m < nr; m++) {
            const double v = C[m][i];
            for (c = i; c < W; c++) Psi[c] += v * E[m][c];
        }
    }
#else
    vrow xs;
    int i, m;
    /* D = P_s1 - P_p */
    UNROLL for (i = 0; i < nr; i++) vst(D[i], vsub(vld(ws->Ps[i]), vld(g->Pp[i])));
    /* x_s = x_f + sum_m dx_m C'[m] */
    vst(dx, vsub(vld(ws->xs), vld(g->xp)));
    FENCE();
    xs = vld(g->xf);
    UNROLL for (m = 0; m < nr; m++) xs = vfma(xs, dx[m], vld(C[m]));
    vst(ws->xs, xs);
    /* E = D C' */
    UNROLL for (i = 0; i < nr; i++) {
        vrow acc = vzero();
        UNROLL for (m = 0; m < nr; m++) acc = vfma(acc, m < i ? D[m][i] : D[i][m], vld(C[m]));
        vst(E[i], acc);
    }
    FENCE();
    /* P_s = P_f + C E, upper triangle */
    UNROLL for (i = 0; i < nr; i++) {
        vrow p = vld(g->Pf[i]);
        UNROLL for (m = 0; m < nr; m++) p = vfma_from(p, C[m][i], vld(E[m]), i);
        vst(ws->Ps[i], p);
    }
#endif
}

/* Record k of the backward pass into lane g (g->recp: where it is rewritten)
 * and its x_f, P_f (the padding stays 0).  Returns 0 or -1. */
LKF_INLINE int rts_record_n(lkf_rts_lane_t *g, const lkf_storage_t *st, size_t size,
                            size_t user_bytes, uint64_t k, double *x, double P[W][W], int n)
{
    const uint8_t *src = g->rec;
    if (st->map) {
        if (!(g->recp = st->map(st->ctx, k, size, LKF_MAP_UPDATE))) return -1;
        src = g->recp;
        if (!UNPACK_IN_PLACE(user_bytes, n)) {
            memcpy(g->rec, g->recp, size);
            src = g->rec;
        }
    } else {
        if (st->read(st->ctx, k, g->rec, size) != 0) return -1;
        g->recp = g->rec;
    }
    unpack_xp(src, x, P, n);
    return 0;
}

/* Record k into lane g: its x_f, P_f, and the transition into k+1 from the
 * user bytes `user_next` (of record k+1), checked. */
LKF_INLINE lkf_status_t rts_lane_load(lkf_rts_lane_t *g, const lkf_storage_t *st,
                                      size_t size, size_t user_bytes, uint64_t k,
                                      const uint8_t *user_next,
                                      lkf_transition_fn transition, void *ctx, int n)
{
    lkf_sparse_t *F = &g->F;
    if (rts_record_n(g, st, size, user_bytes, k, g->xf, g->Pf, n) != 0) return LKF_E_STORAGE;
    F->nnz = 0;
    memset(g->Q, 0, 8u * (size_t)LKF_NPACK(n));
    ROW_ZERO(g->u);
    if (transition(ctx, user_next, F, g->Q, g->u) != 0) return LKF_E_CALLBACK;
    if (split_F(F, n, &g->fs) != LKF_OK) return LKF_E_CALLBACK;
    if (!all_finite(g->Q, LKF_NPACK(n)) || !all_finite(g->u, n)) return LKF_E_CALLBACK;
    return LKF_OK;
}

/*
 * The hook of lkf_smooth_hook for the step lane g has just smoothed (record
 * k): G_k = C (g->C holds C') into g->U and the symmetric P_s(k) (ws->Ps,
 * upper triangle) into ws->D, both n x n in rows W apart.  U and D are
 * scratch of the recursion (rts_gain rewrites U, rts_recursion D, before
 * either is read again, and only their upper triangles are read): the
 * smoothed results do not depend on the hook.  Not inlined: the pass
 * without a hook keeps its code as it was.
 */
#if defined(__GNUC__)
__attribute__((noinline))
#endif
static int rts_hook_call(lkf_rts_t *ws, lkf_rts_lane_t *g, const uint8_t *user, uint64_t k,
                         int n, lkf_smooth_hook_fn hook, void *hook_ctx)
{
    double (*Gk)[W] = g->U, (*Pk)[W] = ws->D;
    int i, j;
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) {
            Gk[i][j] = g->C[j][i];
            Pk[i][j] = j >= i ? ws->Ps[i][j] : ws->Ps[j][i];
        }
    return hook(hook_ctx, k, user, &Gk[0][0], &Pk[0][0]);
}

LKF_INLINE lkf_status_t smooth_n(lkf_rts_t *ws, const lkf_storage_t *st,
                                 size_t user_bytes, uint64_t nrec,
                                 lkf_transition_fn transition, void *ctx,
                                 lkf_smooth_hook_fn hook, void *hook_ctx,
                                 int n, int nr)
{
    lkf_rts_lane_t *const g = ws->lane;
    const size_t size = lkf_record_size(n, user_bytes);
    uint64_t k = nrec - 1;               /* records k.. are smoothed */

    if (rts_record_n(&g[0], st, size, user_bytes, k, ws->xs, ws->Ps, n) != 0) return LKF_E_STORAGE;
    memcpy(ws->user_next, g[0].recp + size - user_bytes, user_bytes);
    /* the last record: smoothed = filtered, P_s complete (unpacked) */
    if (hook && hook(hook_ctx, k, ws->user_next, NULL, &ws->Ps[0][0]) != 0) return LKF_E_CALLBACK;

    while (k > 0) {
        /* lanes j < nl take steps k-1-j; a failure to load lane j is
         * reported after the lanes before it are smoothed and written */
        lkf_status_t err = LKF_OK;
        int nl = k < NL ? (int)k : NL, j;
        unsigned bad;
        for (j = 0; j < nl; j++) {
            const uint8_t *un = j ? g[j - 1].recp + size - user_bytes : ws->user_next;
            err = rts_lane_load(&g[j], st, size, user_bytes, k - 1 - (uint64_t)j, un,
                                transition, ctx, n);
            if (err != LKF_OK) { nl = j; break; }
        }
        if (nl == 0) return err;
        /* unused lanes compute a copy of lane 0 (at the end of the pass) */
        for (j = nl; j < NL; j++) g[j] = g[0];
        bad = rts_gain(ws, n, nr);
        for (j = 0; j < nl; j++) {
            if (bad & (1u << j)) return LKF_E_NOT_PD;
            rts_recursion(ws, &g[j], nr);
            /* Rewrite the record with the smoothed estimate; its user bytes
             * stay in place (and describe the transition into it). */
            pack_xp(g[j].recp, ws->xs, &ws->Ps[0][0], n);
            if (!st->map && st->write(st->ctx, k - 1 - (uint64_t)j, g[j].rec, size) != 0)
                return LKF_E_STORAGE;
            if (hook && rts_hook_call(ws, &g[j], g[j].recp + size - user_bytes,
                                      k - 1 - (uint64_t)j, n, hook, hook_ctx) != 0)
                return LKF_E_CALLBACK;
        }
        if (err != LKF_OK) return err;
        memcpy(ws->user_next, g[nl - 1].recp + size - user_bytes, user_bytes);
        k -= (uint64_t)nl;
    }
    return LKF_OK;
}
#undef NL

lkf_status_t lkf_smooth(lkf_rts_t *ws, const lkf_storage_t *st, int n,
                        size_t user_bytes, uint64_t nrec,
                        lkf_transition_fn transition, void *ctx)
{
    lkf_status_t rc;
    if (!ws || !st || !st->read || !st->write || !transition || n < 1 ||
        n > LKF_NMAX || user_bytes > LKF_USER_MAX)
        return LKF_E_ARG;
    if (nrec == 0) return LKF_OK;
    memset(ws, 0, sizeof *ws);
    CALL_N(rc =, smooth_n, n, ws, st, user_bytes, nrec, transition, ctx, NULL, NULL);
    return rc;
}

lkf_status_t lkf_smooth_hook(lkf_rts_t *ws, const lkf_storage_t *st, int n,
                             size_t user_bytes, uint64_t nrec,
                             lkf_transition_fn transition, void *ctx,
                             lkf_smooth_hook_fn hook, void *hook_ctx)
{
    lkf_status_t rc;
    /* (hook NULL runs as lkf_smooth: the test in smooth_n skips it; not a
     * call of lkf_smooth, which GCC would then split, and warn about) */
    if (!ws || !st || !st->read || !st->write || !transition || n < 1 ||
        n > LKF_NMAX || user_bytes > LKF_USER_MAX)
        return LKF_E_ARG;
    if (nrec == 0) return LKF_OK;
    memset(ws, 0, sizeof *ws);
    CALL_N(rc =, smooth_n, n, ws, st, user_bytes, nrec, transition, ctx, hook, hook_ctx);
    return rc;
}
