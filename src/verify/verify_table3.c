/*
 * verify_table3.c — automatic association, grouping of observations per
 * object, pairing, and the exact 2-D probability of the offset magnitudes.
 *
 * Association (picks with an empty object_id):
 *   two picks i, j from different passes are candidates when the pass of
 *   one has a footprint that covers the other's object box (libccd, via
 *   the covers callback) and their georeferenced positions (best solution)
 *   agree:  m = d' S^-1 d <= assoc_gate,  d = x_i - x_j,
 *   S = C_i + C_j + 2 (size^2 / 12) I   (a pick may be anywhere on the
 *   object: uniform over its side).  Candidates are joined in ascending m
 *   (Kruskal), never two picks of one pass into one object.  Labelled picks
 *   start as their objects; an unlabelled pick may join one.
 * Pairing (the paper: "mapped two times separated with a time interval of
 *   30 minutes or more, passing the object from opposite directions"):
 *   among the object's observations, the pairs at least min_separation
 *   apart; opposite headings (cos of the difference < 0) first, then the
 *   earliest first observation, then the earliest second.  A pair needs
 *   the best solution at both picks; a solution missing at either pick
 *   (no fixes then, say) leaves that solution's columns of the pair empty.
 */
#include "verify.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* ------------------------------------------------------------ union-find */
typedef struct {
    int *parent;
    int **passes;          /* per root: passes of its picks */
    int *npass, *cappass;
} uf_t;

static int uf_find(uf_t *u, int i)
{
    while (u->parent[i] != i) {
        u->parent[i] = u->parent[u->parent[i]];
        i = u->parent[i];
    }
    return i;
}

static int uf_has_pass(const uf_t *u, int r, int p)
{
    for (int k = 0; k < u->npass[r]; k++)
        if (u->passes[r][k] == p) return 1;
    return 0;
}

static void uf_add_pass(uf_t *u, int r, int p)
{
    if (u->npass[r] == u->cappass[r]) {
        int cap = u->cappass[r] ? 2 * u->cappass[r] : 4;
        int *q = realloc(u->passes[r], (size_t)cap * sizeof *q);
        if (!q) return;
        u->passes[r] = q;
        u->cappass[r] = cap;
    }
    u->passes[r][u->npass[r]++] = p;
}

/* Join roots a, b unless they share a pass: 1 joined, 0 refused. */
static int uf_join(uf_t *u, int a, int b)
{
    a = uf_find(u, a);
    b = uf_find(u, b);
    if (a == b) return 1;
    for (int k = 0; k < u->npass[b]; k++)
        if (u->passes[b][k] >= 0 && uf_has_pass(u, a, u->passes[b][k])) return 0;
    for (int k = 0; k < u->npass[b]; k++) uf_add_pass(u, a, u->passes[b][k]);
    u->parent[b] = a;
    return 1;
}

typedef struct {
    double m;
    int i, j;
} cand_t;

static int cmp_cand(const void *a, const void *b)
{
    double x = ((const cand_t *)a)->m, y = ((const cand_t *)b)->m;
    return (x > y) - (x < y);
}

static int best_obs(const verify_pickobs_t *p, int best_sol)
{
    for (int s = best_sol; s >= 0; s--)
        if (p->obs[s].ok) return s;
    return -1;
}

void verify_associate(verify_pickobs_t *po, size_t npo, const verify_config_t *c, int best_sol,
                      verify_covers_fn covers, void *ctx, verify_assoc_stats_t *st)
{
    size_t i, j;
    uf_t u;
    memset(st, 0, sizeof *st);
    u.parent = malloc(npo * sizeof *u.parent);
    u.passes = calloc(npo, sizeof *u.passes);
    u.npass = calloc(npo, sizeof *u.npass);
    u.cappass = calloc(npo, sizeof *u.cappass);
    int *cov = malloc(npo * VERIFY_MAX_PASSES_PER_OBJECT * sizeof *cov);
    int *ncov = calloc(npo, sizeof *ncov);
    int64_t times[VERIFY_MAX_PASSES_PER_OBJECT];
    if (!u.parent || !u.passes || !u.npass || !u.cappass || !cov || !ncov) goto out;
    for (i = 0; i < npo; i++) {
        u.parent[i] = (int)i;
        uf_add_pass(&u, (int)i, po[i].pass);
        if (!po[i].pick.id[0]) st->unlabelled++;
    }
    /* labelled picks: their objects */
    for (i = 0; i < npo; i++) {
        if (!po[i].pick.id[0]) continue;
        for (j = 0; j < i; j++)
            if (!strcmp(po[j].pick.id, po[i].pick.id)) {
                /* same id: one object whatever the passes say */
                int a = uf_find(&u, (int)j), b = uf_find(&u, (int)i);
                if (a != b) {
                    for (int k = 0; k < u.npass[b]; k++) uf_add_pass(&u, a, u.passes[b][k]);
                    u.parent[b] = a;
                }
                break;
            }
    }
    if (st->unlabelled) {
        for (i = 0; i < npo; i++) {
            int s = best_obs(&po[i], best_sol);
            if (s < 0) continue;
            ncov[i] = covers(ctx, po[i].obs[s].n, po[i].obs[s].e, cov + i * VERIFY_MAX_PASSES_PER_OBJECT,
                             times, VERIFY_MAX_PASSES_PER_OBJECT);
        }
        size_t ncand = 0, capc = 256;
        cand_t *cd = malloc(capc * sizeof *cd);
        double sz2 = 2.0 * c->object_size * c->object_size / 12.0;
        for (i = 0; cd && i < npo; i++)
            for (j = i + 1; j < npo; j++) {
                if (po[i].pick.id[0] && po[j].pick.id[0]) continue;
                if (po[i].pass == po[j].pass && po[i].pass >= 0) continue;
                int si = best_obs(&po[i], best_sol), sj = best_obs(&po[j], best_sol);
                if (si < 0 || sj < 0) continue;
                const verify_obs_t *a = &po[i].obs[si], *b = &po[j].obs[sj];
                double dn = a->n - b->n, de = a->e - b->e;
                double S0 = a->C[0] + b->C[0] + sz2, S1 = a->C[1] + b->C[1], S2 = a->C[2] + b->C[2] + sz2;
                double det = S0 * S2 - S1 * S1;
                if (!(det > 0)) continue;
                double m = (S2 * dn * dn - 2 * S1 * dn * de + S0 * de * de) / det;
                if (m > c->assoc_gate) continue;
                /* the other pass's footprint must cover this pick's object */
                int seen = 0;
                for (int k = 0; k < ncov[i] && !seen; k++) seen = cov[i * VERIFY_MAX_PASSES_PER_OBJECT + k] == po[j].pass;
                for (int k = 0; k < ncov[j] && !seen; k++) seen = cov[j * VERIFY_MAX_PASSES_PER_OBJECT + k] == po[i].pass;
                if (!seen) continue;
                if (ncand == capc) {
                    capc *= 2;
                    cand_t *q = realloc(cd, capc * sizeof *q);
                    if (!q) break;
                    cd = q;
                }
                cd[ncand].m = m;
                cd[ncand].i = (int)i;
                cd[ncand].j = (int)j;
                ncand++;
            }
        if (cd) {
            qsort(cd, ncand, sizeof *cd, cmp_cand);
            for (size_t k = 0; k < ncand; k++) {
                int a = uf_find(&u, cd[k].i), b = uf_find(&u, cd[k].j);
                if (a == b) continue;
                /* never two labelled objects into one */
                const char *ida = NULL, *idb = NULL;
                for (size_t q = 0; q < npo && (!ida || !idb); q++) {
                    if (!po[q].pick.id[0]) continue;
                    int r = uf_find(&u, (int)q);
                    if (r == a && !ida) ida = po[q].pick.id;
                    if (r == b && !idb) idb = po[q].pick.id;
                }
                if (ida && idb) { st->assoc_conflicts++; continue; }
                if (uf_join(&u, a, b)) st->assoc_links++;
                else st->assoc_conflicts++;
            }
            free(cd);
        }
    }
    /* names: the labelled id of the group, else auto-K in order of first sight */
    {
        int *name_of = malloc(npo * sizeof *name_of);
        int next = 1;
        for (i = 0; name_of && i < npo; i++) name_of[i] = -1;
        for (i = 0; name_of && i < npo; i++) {
            int r = uf_find(&u, (int)i);
            const char *lab = NULL;
            for (j = 0; j < npo && !lab; j++)
                if (po[j].pick.id[0] && uf_find(&u, (int)j) == r) lab = po[j].pick.id;
            if (lab) {
                snprintf(po[i].assoc_id, sizeof po[i].assoc_id, "%s", lab);
            } else {
                if (name_of[r] < 0) name_of[r] = next++;
                snprintf(po[i].assoc_id, sizeof po[i].assoc_id, "auto-%d", name_of[r]);
            }
        }
        free(name_of);
    }
out:
    if (u.passes)
        for (i = 0; i < npo; i++) free(u.passes[i]);
    free(u.parent);
    free(u.passes);
    free(u.npass);
    free(u.cappass);
    free(cov);
    free(ncov);
}

static const verify_pickobs_t *sort_po;
static int cmp_obs_time(const void *a, const void *b)
{
    int64_t x = sort_po[*(const int *)a].pick.utime, y = sort_po[*(const int *)b].pick.utime;
    return (x > y) - (x < y);
}

verify_object_t *verify_objects(verify_pickobs_t *po, size_t npo, const verify_config_t *c,
                                int best_sol, size_t *nobj)
{
    verify_object_t *ob = calloc(npo ? npo : 1, sizeof *ob);
    size_t n = 0;
    if (!ob) return NULL;
    /* picks in time order, objects in order of first sight */
    int *ord = malloc((npo ? npo : 1) * sizeof *ord);
    if (!ord) { free(ob); return NULL; }
    for (size_t i = 0; i < npo; i++) ord[i] = (int)i;
    sort_po = po;
    qsort(ord, npo, sizeof *ord, cmp_obs_time);
    for (size_t k = 0; k < npo; k++) {
        int i = ord[k];
        size_t o;
        for (o = 0; o < n; o++)
            if (!strcmp(ob[o].id, po[i].assoc_id)) break;
        if (o == n) {
            snprintf(ob[n].id, sizeof ob[n].id, "%s", po[i].assoc_id);
            ob[n].auto_id = po[i].pick.id[0] == '\0';
            ob[n].obs = malloc(npo * sizeof(int));
            ob[n].pair_a = ob[n].pair_b = -1;
            ob[n].truth = -1;
            n++;
        }
        if (po[i].pick.id[0]) ob[o].auto_id = 0;
        ob[o].obs[ob[o].nobs++] = i;
        po[i].object = (int)o;
    }
    free(ord);
    for (size_t o = 0; o < n; o++) {
        verify_object_t *b = &ob[o];
        double sn = 0, se = 0;
        int cnt = 0;
        for (int k = 0; k < b->nobs; k++) {
            int s = best_obs(&po[b->obs[k]], best_sol);
            if (s < 0) continue;
            sn += po[b->obs[k]].obs[s].n;
            se += po[b->obs[k]].obs[s].e;
            cnt++;
        }
        b->n = cnt ? sn / cnt : NAN;
        b->e = cnt ? se / cnt : NAN;
        int best_a = -1, best_b = -1, best_opp = -1;
        for (int x = 0; x < b->nobs; x++)
            for (int y = x + 1; y < b->nobs; y++) {
                const verify_pickobs_t *p = &po[b->obs[x]], *q = &po[b->obs[y]];
                if ((double)(q->pick.utime - p->pick.utime) * 1e-6 < c->min_separation) continue;
                if (!p->obs[best_sol].ok || !q->obs[best_sol].ok) continue;
                int opp = cos(p->obs[best_sol].psi - q->obs[best_sol].psi) < 0;
                if (opp > best_opp) { best_opp = opp; best_a = x; best_b = y; }
            }
        if (best_a >= 0) {
            b->pair_a = b->obs[best_a];
            b->pair_b = b->obs[best_b];
        } else if (b->nobs < 2) {
            b->unpaired = "observed once";
        } else {
            b->unpaired = "no two observations far enough apart in time";
        }
    }
    *nobj = n;
    return ob;
}

/* d = C^{1/2} z, |d|^2 = l1 z1^2 + l2 z2^2 (l eigenvalues of C); in polar
 * coordinates of z (rho^2 ~ chi-square 2, theta uniform):
 *   P(|d| <= R) = 1/(2 pi) int_0^{2 pi} 1 - exp(-R^2 / (2 q(theta))) dtheta,
 *   q = l1 cos^2 + l2 sin^2.  The integrand is smooth and periodic: the
 * trapezoid rule converges geometrically (720 nodes: far below 1e-12). */
double verify_p_within_radius(const double C[3], double R)
{
    double tr = C[0] + C[2], det = C[0] * C[2] - C[1] * C[1];
    double disc = sqrt(fmax(tr * tr / 4 - det, 0.0));
    double l1 = tr / 2 + disc, l2 = fmax(tr / 2 - disc, 0.0);
    if (!(l1 > 0)) return 1.0;
    const int N = 720;
    double s = 0;
    for (int k = 0; k < N; k++) {
        double th = 2 * M_PI * (k + 0.5) / N, cs = cos(th), sn = sin(th);
        double q = l1 * cs * cs + l2 * sn * sn;
        s += q > 0 ? 1 - exp(-R * R / (2 * q)) : 1.0;
    }
    return s / N;
}
