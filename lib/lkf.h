/*
 * lkf.h — generic fixed-size linear Kalman filter and Rauch–Tung–Striebel
 * smoother (the bottom layer of aidnav's core).
 *
 * The filter knows only matrices: a transition F (sparse, given as its
 * non-zero entries), a process noise Q (packed symmetric), an optional
 * transition offset u, observation rows H (sparse), a measurement noise R and
 * an optional observation offset d:
 *
 *     x_k = F_k x_{k-1} + u_k + w_k,      w_k ~ N(0, Q_k)
 *     z_k = H_k x_k + d_k + v_k,           v_k ~ N(0, R_k)
 *
 * and a storage interface through which the forward pass saves one
 * fixed-size record per step and the RTS pass reads them back in reverse.
 * It knows nothing of navigation; the 7-state model (nav7.h) sits on top.
 *
 * Memory: sizes are compile-time maxima (LKF_NMAX states, LKF_MMAX rows per
 * vector update, LKF_USER_MAX opaque bytes per record).  Every object is a
 * complete struct the caller allocates (statically, on the stack, anywhere);
 * nothing here allocates, does I/O or keeps global state.  Functions are
 * re-entrant; an object must not be used from two threads at once.
 *
 * Failure: every function returns an lkf_status_t (LKF_OK = 0).  A call that
 * fails leaves its lkf_t byte-identical to what it was before the call.
 *
 * Numerics: updates are sequential scalar Joseph-form updates
 * P+ = (I - K h) P (I - K h)' + K r K', evaluated exploiting the sparsity of
 * h, with P kept exactly symmetric (only the upper triangle is computed and
 * mirrored).  A correlated R is whitened with its Cholesky factor first.
 * No explicit inverse is formed anywhere: S^-1 is a Cholesky solve, P_pred^-1
 * in the RTS pass an LDL' solve (symmetric elimination without square
 * roots; its pivots are all positive exactly when P_pred is positive
 * definite, otherwise LKF_E_NOT_PD).
 *
 * Speed: all matrices are padded to LKF_NMAX columns and handled as whole
 * rows of short vectors (GNU C vector extension where available, plain
 * loops otherwise, or with -DLKF_NO_VECTOR).  For one state dimension,
 * LKF_FAST_N (default 7, the dimension of aidnav's navigation model; 0
 * disables it), the kernels are instantiated with n as a compile-time
 * constant and unroll completely; every other n runs the same kernels with
 * a runtime n.  Both paths do the same operations in the same order (the
 * padding contributes exact zeros), so they agree bit for bit wherever the
 * compiler fuses the same multiply-adds in both: tests/test_lkf_fastn.c
 * checks it for the build at hand (bit-identical for the x86-64 vector
 * build; the scalar fallback with -ffp-contract=fast may differ in the last
 * bit).  When compiled with -Os only the runtime-n path is built.  On a
 * target without SIMD for doubles (the Cortex-M7) the kernels are plain
 * loops on the rows where they lie, skipping the padding and the triangles
 * nothing reads; the same operations on every element that is read, so the
 * same bits (test-m7 checks it against the host).
 *
 * Storage record k (see lkf_store / lkf_load), little or native endian as the
 * machine writes doubles, size lkf_record_size(n, user_bytes):
 *
 *     double x[n]              estimate of step k after its updates
 *     double P[n(n+1)/2]       its covariance, upper triangle row by row
 *                              (P00 P01 .. P0n-1 P11 P12 .. Pn-1n-1)
 *     uint8  user[user_bytes]  opaque to lkf: whatever the caller needs to
 *                              rebuild the transition INTO step k (F_k, Q_k,
 *                              u_k) in the backward pass
 *
 * RTS indexing (the classic bug, stated once): record k holds the FILTERED
 * x_f(k), P_f(k) of step k and the user bytes describing the transition from
 * step k-1 to step k.  The backward pass smoothing step k therefore reads
 * record k for x_f(k), P_f(k) and asks the caller's transition callback for
 * F_{k+1}, Q_{k+1}, u_{k+1} from the user bytes of record k+1.  lkf_smooth
 * overwrites x and P of each record with the SMOOTHED x_s(k), P_s(k) (the user
 * bytes are kept), so the caller can then read the smoothed solution forward
 * in time order with lkf_load.  Record N-1 is left as it is: its smoothed
 * estimate equals its filtered one.
 *
 * Example (a constant-velocity model, 1 m position measurements z[0..N-1]
 * at 0.1 s, the records in any storage; tests/c/test_header_examples.c
 * compiles and runs the code between the EXAMPLE markers):
 *
 *     // EXAMPLE lkf_cv
 *     static int cv_transition(void *ctx, const uint8_t *user, lkf_sparse_t *F,
 *                              double *Q, double *u)
 *     {
 *         const double *q = (const double *)ctx;   // the packed Q
 *         (void)user; (void)u;                     // u stays zero
 *         lkf_sparse_add(F, 0, 0, 1.0); lkf_sparse_add(F, 0, 1, 0.1);
 *         lkf_sparse_add(F, 1, 1, 1.0);
 *         Q[0] = q[0]; Q[1] = q[1]; Q[2] = q[2];
 *         return 0;
 *     }
 *
 *     static lkf_status_t cv_example(const double *z, int N, const lkf_storage_t *store,
 *                                    lkf_rts_t *ws, double *xs)   // xs: 2 N
 *     {
 *         lkf_t kf;  double x0[2] = {0, 1}, P0[4] = {100, 0, 0, 100};
 *         lkf_sparse_t F = {0};  double Q[3] = {1e-3, 1e-3, 1e-2};   // packed
 *         lkf_row_t h = {0};  lkf_status_t st;  int k;
 *         lkf_sparse_add(&F, 0, 0, 1.0); lkf_sparse_add(&F, 0, 1, 0.1);
 *         lkf_sparse_add(&F, 1, 1, 1.0);
 *         lkf_row_add(&h, 0, 1.0);
 *         if ((st = lkf_init(&kf, 2, x0, P0)) != LKF_OK) return st;
 *         if ((st = lkf_update_scalar(&kf, &h, z[0], 0.0, 1.0, NULL)) != LKF_OK) return st;
 *         for (k = 1; k < N; k++) {
 *             if ((st = lkf_store(&kf, store, (uint64_t)k - 1, NULL, 0)) != LKF_OK)
 *                 return st;                       // commit step k-1
 *             lkf_predict(&kf, &F, Q, NULL);
 *             lkf_update_scalar(&kf, &h, z[k], 0.0, 1.0, NULL);
 *         }
 *         if ((st = lkf_store(&kf, store, (uint64_t)N - 1, NULL, 0)) != LKF_OK) return st;
 *         st = lkf_smooth(ws, store, 2, 0, (uint64_t)N, cv_transition, Q);  // in place
 *         for (k = 0; st == LKF_OK && k < N; k++)
 *             st = lkf_load(store, 2, 0, (uint64_t)k, xs + 2 * k, NULL, NULL);
 *         return st;
 *     }
 *     // END EXAMPLE
 */
#ifndef AIDNAV_LKF_H
#define AIDNAV_LKF_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#ifndef LKF_NMAX
#define LKF_NMAX 8                       /* maximum state dimension */
#endif
#ifndef LKF_MMAX
#define LKF_MMAX 4                       /* maximum rows per vector update */
#endif
#ifndef LKF_USER_MAX
#define LKF_USER_MAX 32                  /* maximum opaque bytes per record */
#endif
#ifndef LKF_FAST_N
#define LKF_FAST_N 7                     /* n with an unrolled path (above) */
#endif
#define LKF_NNZ_MAX (LKF_NMAX * LKF_NMAX)
/* Number of elements of a packed symmetric n x n matrix. */
#define LKF_NPACK(n) ((n) * ((n) + 1) / 2)
/* Size in bytes of one storage record; usable in constant expressions. */
#define LKF_RECORD_SIZE(n, user_bytes) \
    (8u * (unsigned)((n) + LKF_NPACK(n)) + (unsigned)(user_bytes))
#define LKF_RECORD_MAX LKF_RECORD_SIZE(LKF_NMAX, LKF_USER_MAX)

typedef enum {
    LKF_OK = 0,
    LKF_E_ARG,          /* bad dimension, index or NULL pointer */
    LKF_E_NONFINITE,    /* an input was NaN or infinite */
    LKF_E_NOT_PD,       /* a matrix that must be positive definite is not */
    LKF_E_STORAGE,      /* the storage callback reported a failure */
    LKF_E_CALLBACK,     /* the transition callback reported a failure */
    LKF_E_ASYMMETRIC    /* a matrix that must be symmetric is not (lkf_init) */
} lkf_status_t;

const char *lkf_status_str(lkf_status_t s);

/* A sparse matrix as its non-zero entries (coordinate form). */
typedef struct {
    int nnz;
    uint8_t row[LKF_NNZ_MAX];
    uint8_t col[LKF_NNZ_MAX];
    double val[LKF_NNZ_MAX];
} lkf_sparse_t;

/* One sparse observation row h (1 x n). */
typedef struct {
    int nnz;
    uint8_t idx[LKF_NMAX];
    double val[LKF_NMAX];
} lkf_row_t;

/* Append an entry; returns LKF_E_ARG when full or out of range. */
lkf_status_t lkf_sparse_add(lkf_sparse_t *F, int row, int col, double v);
lkf_status_t lkf_row_add(lkf_row_t *h, int idx, double v);

/* Filter state. All fields may be read; change them only through lkf_*. */
typedef struct {
    int n;                               /* state dimension, 1..LKF_NMAX */
    double x[LKF_NMAX];                  /* estimate */
    double P[LKF_NMAX][LKF_NMAX];        /* covariance, exactly symmetric */
} lkf_t;

/* What a scalar update did (pass NULL if not wanted). */
typedef struct {
    double innovation;                   /* nu = z - (h x + d) */
    double innovation_var;               /* S = h P h' + r */
    double test_ratio;                   /* nu^2 / S (the scalar NIS) */
} lkf_update_info_t;

/*
 * Storage interface.  Rules:
 *  1. write(ctx, k, rec, size) stores `size` bytes as record k and returns 0
 *     on success, non-zero on failure.  size is the same for every call.
 *  2. read(ctx, k, rec, size) fills `rec` with record k as last written and
 *     returns 0, or non-zero on failure (e.g. k never written).
 *  3. The forward pass writes records 0, 1, 2, ... in order, and may rewrite
 *     the last one; the backward pass reads N-1 down to 0 and rewrites each
 *     record it has read, up to LKF_RTS_LANES reads ahead of its writes
 *     (it reads k-1 .. k-LKF_RTS_LANES, then rewrites them in that order).
 *  4. The callbacks must not call back into lkf.
 *  5. map is optional (NULL: lkf uses read and write only; a storage built
 *     field by field must set it).  map(ctx, k, size, mode) returns a
 *     pointer to the `size` bytes of record k in the storage's own memory,
 *     so lkf packs and unpacks records in place instead of copying them
 *     through read and write, or NULL on failure.  mode LKF_MAP_READ:
 *     record k as last written, only read through the pointer;
 *     LKF_MAP_UPDATE: the same, and lkf may rewrite it through the pointer;
 *     LKF_MAP_WRITE: record k to be written whole (k as for write; the
 *     bytes are undefined until lkf writes them).  What lkf writes through
 *     the pointer is record k as if passed to write.  A pointer stays valid
 *     until the storage is next called for a record more than
 *     LKF_RTS_LANES records away from k.
 */
#define LKF_MAP_READ 0
#define LKF_MAP_UPDATE 1
#define LKF_MAP_WRITE 2
typedef struct {
    void *ctx;
    int (*write)(void *ctx, uint64_t k, const uint8_t *rec, size_t size);
    int (*read)(void *ctx, uint64_t k, uint8_t *rec, size_t size);
    uint8_t *(*map)(void *ctx, uint64_t k, size_t size, int mode);
} lkf_storage_t;

/*
 * Transition callback for the backward pass: fill F (given empty, nnz = 0),
 * Q (packed, n(n+1)/2) and u (n; zero-filled by the caller) of the transition
 * INTO the step whose record carries `user`.  Return 0, or non-zero on
 * failure.
 */
typedef int (*lkf_transition_fn)(void *ctx, const uint8_t *user,
                                 lkf_sparse_t *F, double *Q, double *u);

/* F = diag(d) + N split for the kernels (lkf.c; part of lkf_rts_t only). */
typedef struct {
    double d[LKF_NMAX];                  /* diagonal, duplicates summed */
    int nc;                              /* off-diagonal entries */
    uint8_t off[LKF_NNZ_MAX];            /* their indices in the lkf_sparse_t */
} lkf_fsplit_t;

/*
 * Lanes of the backward pass: the gain C_k = P_f(k) F' P_p(k+1)^-1 does not
 * depend on the smoothed estimates, so lkf_smooth computes it for
 * LKF_RTS_LANES consecutive steps at once with their instructions
 * interleaved (the LDL' solve is a chain of dependent divisions and
 * multiply-adds; independent chains fill each other's latency), then runs
 * the smoothed recursion through them one by one.  Same operations per
 * step in the same order as one lane: the results do not depend on it.
 * 3: the fastest of 1..4 on an x86-64-v3 build (1e6 epochs, memory
 * backend, min of 8-10 runs: 3 lanes smooth in about 10 % less time than
 * 2 and 20 % less than 1; 4 are no faster than 3).
 */
#ifndef LKF_RTS_LANES
#define LKF_RTS_LANES 3
#endif

/* One step of the backward pass (inside lkf_rts_t). */
typedef struct {
    lkf_sparse_t F;                      /* transition into step k+1 */
    lkf_fsplit_t fs;
    double Q[LKF_NPACK(LKF_NMAX)];
    double u[LKF_NMAX];
    double xf[LKF_NMAX];                 /* x_f(k) */
    double xp[LKF_NMAX];                 /* x_p(k+1) */
    double Pf[LKF_NMAX][LKF_NMAX];       /* P_f(k) */
    double Pp[LKF_NMAX][LKF_NMAX];       /* P_p(k+1) */
    double C[LKF_NMAX][LKF_NMAX];        /* F P_f(k), then Y, then C' */
    double U[LKF_NMAX][LKF_NMAX];        /* U of the LDL' of P_p(k+1), then D C' */
    double Us[LKF_NMAX][LKF_NMAX];       /* rows of U over their pivots */
    uint8_t rec[LKF_RECORD_MAX];         /* record k (storage without map) */
    uint8_t *recp;                       /* record k: rec, or in the storage */
} lkf_rts_lane_t;

/* Workspace of the backward pass (caller-allocated, about 14 KB). */
typedef struct {
    double xs[LKF_NMAX];                 /* x_s(k+1) */
    double Ps[LKF_NMAX][LKF_NMAX];       /* P_s(k+1) */
    double D[LKF_NMAX][LKF_NMAX];        /* P_s(k+1) - P_p(k+1), upper triangle */
    lkf_rts_lane_t lane[LKF_RTS_LANES];
    uint8_t user_next[LKF_USER_MAX];     /* user bytes of record k+1 */
} lkf_rts_t;

size_t lkf_record_size(int n, size_t user_bytes);

/*
 * x0 (n) and P0 (n x n row-major, symmetric positive definite).  P0 need be
 * symmetric only to rounding, as a covariance computed by matrix products
 * is: |P0[i][j] - P0[j][i]| <= LKF_SYM_TOL * sqrt(|P0[i][i] P0[j][j]|) for
 * every i < j, and the filter starts from the mean of the two,
 * P0[i][j] + (P0[j][i] - P0[i][j]) / 2 (an exactly symmetric P0 is taken
 * as it is).  A larger asymmetry is LKF_E_ASYMMETRIC, a P0 that is not
 * positive definite LKF_E_NOT_PD.
 */
#define LKF_SYM_TOL 1e-9
lkf_status_t lkf_init(lkf_t *kf, int n, const double *x0, const double *P0);

/* x = F x + u; P = F P F' + Q.  Q packed (n(n+1)/2), u may be NULL. */
lkf_status_t lkf_predict(lkf_t *kf, const lkf_sparse_t *F, const double *Q,
                         const double *u);
/* The same with the caller's workspace G for F P (lkf_predict keeps it on
 * its stack: 8 LKF_NMAX^2 bytes; an embedded caller with a small stack
 * passes memory of its own).  Bit-identical results. */
lkf_status_t lkf_predict_ws(lkf_t *kf, const lkf_sparse_t *F, const double *Q,
                            const double *u, double G[LKF_NMAX][LKF_NMAX]);

/* Scalar update with z = h x + d + v, v ~ N(0, r), r > 0. */
lkf_status_t lkf_update_scalar(lkf_t *kf, const lkf_row_t *h, double z,
                               double d, double r, lkf_update_info_t *info);

/*
 * Innovation of an m-row measurement without changing the filter:
 * nu = z - (H x + d) (d may be NULL), S = H P H' + R (R m x m row-major),
 * nis = nu' S^-1 nu.  nu, S may be NULL.  Used for gating.
 */
lkf_status_t lkf_innovation(const lkf_t *kf, int m, const lkf_row_t *H,
                            const double *z, const double *d, const double *R,
                            double *nu, double *S, double *nis);

/* m-row update (R m x m, symmetric positive definite; d may be NULL). */
lkf_status_t lkf_update(lkf_t *kf, int m, const lkf_row_t *H, const double *z,
                        const double *d, const double *R);

/* Add a symmetric positive semi-definite packed matrix to P (inflation). */
lkf_status_t lkf_add_cov(lkf_t *kf, const double *Qpacked);

/* Serialise x, P and `user` (user_bytes, may be NULL = zeros) as record k. */
lkf_status_t lkf_store(const lkf_t *kf, const lkf_storage_t *st, uint64_t k,
                       const void *user, size_t user_bytes);

/* Read record k: x (n), P (n x n row-major, may be NULL), user (may be NULL). */
lkf_status_t lkf_load(const lkf_storage_t *st, int n, size_t user_bytes,
                      uint64_t k, double *x, double *P, void *user);

/*
 * RTS backward pass over records 0..nrec-1, in place (see the header
 * comment for the indexing).  On failure the records already rewritten are
 * smoothed and the rest filtered; the caller should treat the storage as
 * unusable.
 */
lkf_status_t lkf_smooth(lkf_rts_t *ws, const lkf_storage_t *st, int n,
                        size_t user_bytes, uint64_t nrec,
                        lkf_transition_fn transition, void *ctx);

/*
 * The same backward pass with a hook that sees the matrices of every step,
 * for a caller that carries matrices of its own through the pass (e.g. the
 * smoothed cross-covariance of two steps, below).  After record k is
 * smoothed and rewritten, hook(hook_ctx, k, user, G, Ps) is called, in step
 * order k = nrec-1, nrec-2, ..., 0:
 *     user   the user bytes of record k (user_bytes of them)
 *     G      the RTS gain G_k = P_f(k) F_{k+1}' P_p(k+1)^-1 (n x n), NULL
 *            for the last record (which has no later step)
 *     Ps     the smoothed covariance P_s(k) (n x n, exactly symmetric)
 * both row-major with rows LKF_NMAX doubles apart: element (i, j) at
 * [i * LKF_NMAX + j], i, j < n; valid only during the call (they lie in
 * the workspace).  The smoothed errors of two steps j > k are correlated:
 *     Cov(x_s(k) - x(k), x_s(j) - x(j)) = G_k G_{k+1} ... G_{j-1} P_s(j)
 * (Rauch, Tung & Striebel 1965; P_s(k,j) = G_k P_s(k+1,j)): a caller
 * starts a carry M = P_s(j) (or some of its columns) at step j and
 * multiplies it by G from the left at every earlier step.  A non-zero
 * return stops the pass with LKF_E_CALLBACK (records k.. smoothed).  The
 * smoothed records are bit-identical with and without a hook (the hook's
 * matrices are built in scratch the pass rewrites before reading); hook =
 * NULL is lkf_smooth.
 */
typedef int (*lkf_smooth_hook_fn)(void *hook_ctx, uint64_t k, const uint8_t *user,
                                  const double *G, const double *Ps);
lkf_status_t lkf_smooth_hook(lkf_rts_t *ws, const lkf_storage_t *st, int n,
                             size_t user_bytes, uint64_t nrec,
                             lkf_transition_fn transition, void *ctx,
                             lkf_smooth_hook_fn hook, void *hook_ctx);

/* Cholesky factor of an n x n SPD matrix: L in the lower triangle, in
 * place; the strict upper triangle is left unchanged. */
lkf_status_t lkf_cholesky(double A[LKF_NMAX][LKF_NMAX], int n);

#ifdef __cplusplus
}
#endif
#endif /* AIDNAV_LKF_H */
