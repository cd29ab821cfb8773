/* crowd_orca.c - ORCA reciprocal collision avoidance for discs on the ground
 * plane (see ls_crowd.h).  The half-planes and the three linear programs follow
 * the ORCA paper and RVO2's computeNewVelocity / linearProgram1/2/3 (without
 * obstacles), in double precision; 2D vectors are (x, z) with RVO2's y read as z.
 * Then, optionally, the dense pass (neighbours of agents whose program was
 * infeasible re-plan around their chosen motion) and the contact pass (end
 * points of the step pushed apart where two discs would overlap).
 * Neighbours: a uniform grid of neighbor_dist cells, hashed into n buckets
 * (counting sort), scanned over the 3 x 3 cells around each agent. */
#include "ls_crowd.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define ORCA_EPS 1e-9         /* parallel-line test on unit directions (RVO_EPSILON) */
#define ORCA_CELL_MARGIN 1e-4 /* cells a little larger than neighbor_dist: rounding never hides a neighbour */
#define ORCA_MAX_CELLS 1073741824.0 /* 2^30 cells across at most (keeps cell indices exact) */

typedef struct { double px, pz, dx, dz; } orca_line; /* point on the line, unit direction */
typedef struct { double d2; int idx; } orca_nb;

typedef struct {
    const float *pos;
    int n, k;           /* k: neighbour list capacity */
    double range2;
    /* grid (NULL for all pairs) */
    int64_t *cx, *cz;
    int *start, *order; /* start[n_buckets + 1], order[n] */
    size_t mask;
    /* per-agent scratch */
    orca_nb *nb;
    orca_line *lines, *proj;
    unsigned char *stuck; /* [n] first pass needed linearProgram3 */
    double *pred;         /* [n * 2] end points of the step (contact pass) */
    int *cand;            /* [n] contact candidates of one agent */
} orca_ws;

ls_orca_params ls_orca_default_params(void)
{
    ls_orca_params p;
    p.time_horizon = 2.0f;
    p.neighbor_dist = 5.0f;
    p.max_neighbors = 10;
    p.dt = 0.1f;
    p.search = LS_ORCA_GRID;
    p.dense_pass = 1;
    p.contact_iterations = 4;
    p.forward_only = 0;
    p.forward = NULL;
    p.forward_count = 0;
    return p;
}

static double det2(double ax, double az, double bx, double bz) { return ax * bz - az * bx; }

/* ---- linear programs (RVO2) ---------------------------------------------- */

/* Optimum on line `no` subject to lines[0..no-1] and the disc of `radius`. */
static int lp1(const orca_line *L, int no, double radius, double ox, double oz, int dir_opt,
               double *rx, double *rz)
{
    const orca_line *ln = &L[no];
    double dot = ln->px * ln->dx + ln->pz * ln->dz;
    double disc = dot * dot + radius * radius - (ln->px * ln->px + ln->pz * ln->pz);
    if (disc < 0.0) return 0; /* the max-speed disc misses this line entirely */
    double sq = sqrt(disc);
    double t_left = -dot - sq, t_right = -dot + sq;
    for (int i = 0; i < no; i++) {
        double den = det2(ln->dx, ln->dz, L[i].dx, L[i].dz);
        double num = det2(L[i].dx, L[i].dz, ln->px - L[i].px, ln->pz - L[i].pz);
        if (fabs(den) <= ORCA_EPS) { /* (almost) parallel */
            if (num < 0.0) return 0;
            continue;
        }
        double t = num / den;
        if (den >= 0.0) {
            if (t < t_right) t_right = t; /* line i bounds line no on the right */
        } else {
            if (t > t_left) t_left = t;
        }
        if (t_left > t_right) return 0;
    }
    double t;
    if (dir_opt) {
        t = (ox * ln->dx + oz * ln->dz > 0.0) ? t_right : t_left;
    } else {
        t = ln->dx * (ox - ln->px) + ln->dz * (oz - ln->pz);
        if (t < t_left) t = t_left;
        else if (t > t_right) t = t_right;
    }
    *rx = ln->px + t * ln->dx;
    *rz = ln->pz + t * ln->dz;
    return 1;
}

/* Velocity closest to (ox, oz) (or furthest along it, dir_opt) inside the disc and
 * every half-plane; returns the number of lines satisfied before the first failure
 * (n_lines on success), the result being the optimum of the lines before it. */
static int lp2(const orca_line *L, int n_lines, double radius, double ox, double oz, int dir_opt,
               double *rx, double *rz)
{
    if (dir_opt) {
        *rx = ox * radius;
        *rz = oz * radius;
    } else if (ox * ox + oz * oz > radius * radius) {
        double len = sqrt(ox * ox + oz * oz);
        *rx = ox / len * radius;
        *rz = oz / len * radius;
    } else {
        *rx = ox;
        *rz = oz;
    }
    for (int i = 0; i < n_lines; i++) {
        if (det2(L[i].dx, L[i].dz, L[i].px - *rx, L[i].pz - *rz) > 0.0) {
            double tx = *rx, tz = *rz;
            if (!lp1(L, i, radius, ox, oz, dir_opt, rx, rz)) {
                *rx = tx;
                *rz = tz;
                return i;
            }
        }
    }
    return n_lines;
}

/* Infeasible: minimise the largest violation, from line `begin` on (RVO2's
 * linearProgram3); the first `n_hard` lines are kept exactly (RVO2's obstacle lines:
 * here the forward-only half-plane). */
static void lp3(const orca_line *L, int n_lines, int n_hard, int begin, double radius, orca_line *proj,
                double *rx, double *rz)
{
    double distance = 0.0;
    for (int i = begin; i < n_lines; i++) {
        if (det2(L[i].dx, L[i].dz, L[i].px - *rx, L[i].pz - *rz) <= distance) continue;
        int np = 0;
        for (int j = 0; j < n_hard; j++) proj[np++] = L[j];
        for (int j = n_hard; j < i; j++) {
            orca_line pl;
            double d = det2(L[i].dx, L[i].dz, L[j].dx, L[j].dz);
            if (fabs(d) <= ORCA_EPS) {
                if (L[i].dx * L[j].dx + L[i].dz * L[j].dz > 0.0) continue; /* same direction */
                pl.px = 0.5 * (L[i].px + L[j].px);
                pl.pz = 0.5 * (L[i].pz + L[j].pz);
            } else {
                double s = det2(L[j].dx, L[j].dz, L[i].px - L[j].px, L[i].pz - L[j].pz) / d;
                pl.px = L[i].px + s * L[i].dx;
                pl.pz = L[i].pz + s * L[i].dz;
            }
            double ddx = L[j].dx - L[i].dx, ddz = L[j].dz - L[i].dz;
            double len = sqrt(ddx * ddx + ddz * ddz);
            if (!(len > 0.0)) continue; /* cannot happen for unit, non-parallel-same lines */
            pl.dx = ddx / len;
            pl.dz = ddz / len;
            proj[np++] = pl;
        }
        double tx = *rx, tz = *rz;
        if (lp2(proj, np, radius, -L[i].dz, L[i].dx, 1, rx, rz) < np) {
            /* only through rounding: keep the previous result (as RVO2 does) */
            *rx = tx;
            *rz = tz;
        }
        distance = det2(L[i].dx, L[i].dz, L[i].px - *rx, L[i].pz - *rz);
    }
}

/* ---- neighbours ------------------------------------------------------------ */

static size_t cell_hash(int64_t x, int64_t z, size_t mask)
{
    uint64_t h = (uint64_t)x * 0x9E3779B97F4A7C15ull ^ (uint64_t)z * 0xC2B2AE3D27D4EB4Full;
    h ^= h >> 31;
    h *= 0xD6E8FEB86659FD93ull;
    h ^= h >> 32;
    return (size_t)(h & mask);
}

static double dist2(const float *pos, int i, int j)
{
    double dx = (double)pos[2 * j] - (double)pos[2 * i];
    double dz = (double)pos[2 * j + 1] - (double)pos[2 * i + 1];
    return dx * dx + dz * dz;
}

/* Keep the k nearest by (d2, index): a total order, so the list never depends on
 * the order candidates are visited in. */
static void nb_insert(orca_nb *nb, int *count, int k, double d2, int idx)
{
    int at;
    if (*count < k) {
        at = (*count)++;
    } else {
        const orca_nb *last = &nb[k - 1];
        if (d2 > last->d2 || (d2 == last->d2 && idx > last->idx)) return;
        at = k - 1;
    }
    while (at > 0 && (d2 < nb[at - 1].d2 || (d2 == nb[at - 1].d2 && idx < nb[at - 1].idx))) {
        nb[at] = nb[at - 1];
        at--;
    }
    nb[at].d2 = d2;
    nb[at].idx = idx;
}

static int find_neighbors(const orca_ws *w, int i)
{
    int count = 0;
    if (w->k <= 0) return 0;
    if (!w->cx) {
        for (int j = 0; j < w->n; j++) {
            if (j == i) continue;
            double d2 = dist2(w->pos, i, j);
            if (d2 < w->range2) nb_insert(w->nb, &count, w->k, d2, j);
        }
        return count;
    }
    for (int64_t gx = w->cx[i] - 1; gx <= w->cx[i] + 1; gx++) {
        for (int64_t gz = w->cz[i] - 1; gz <= w->cz[i] + 1; gz++) {
            size_t b = cell_hash(gx, gz, w->mask);
            for (int e = w->start[b]; e < w->start[b + 1]; e++) {
                int j = w->order[e];
                if (j == i || w->cx[j] != gx || w->cz[j] != gz) continue; /* other cell, same bucket */
                double d2 = dist2(w->pos, i, j);
                if (d2 < w->range2) nb_insert(w->nb, &count, w->k, d2, j);
            }
        }
    }
    return count;
}

static void build_grid(orca_ws *w, double min_cell)
{
    const float *pos = w->pos;
    int n = w->n;
    double minx = pos[0], minz = pos[1], maxx = pos[0], maxz = pos[1];
    for (int i = 1; i < n; i++) {
        double x = pos[2 * i], z = pos[2 * i + 1];
        if (x < minx) minx = x;
        if (x > maxx) maxx = x;
        if (z < minz) minz = z;
        if (z > maxz) maxz = z;
    }
    double cell = min_cell * (1.0 + ORCA_CELL_MARGIN);
    double extent = fmax(maxx - minx, maxz - minz);
    if (extent / cell > ORCA_MAX_CELLS) cell = extent / ORCA_MAX_CELLS; /* bigger cells: still correct */
    size_t n_buckets = w->mask + 1;
    memset(w->start, 0, (n_buckets + 1) * sizeof(int));
    for (int i = 0; i < n; i++) {
        w->cx[i] = (int64_t)floor(((double)pos[2 * i] - minx) / cell);
        w->cz[i] = (int64_t)floor(((double)pos[2 * i + 1] - minz) / cell);
        w->start[cell_hash(w->cx[i], w->cz[i], w->mask) + 1]++;
    }
    for (size_t b = 0; b < n_buckets; b++) w->start[b + 1] += w->start[b];
    /* fill: order[] sorted by bucket, ascending index within a bucket; start[b] is
     * used as the fill cursor, then restored by shifting */
    for (int i = 0; i < n; i++) {
        size_t b = cell_hash(w->cx[i], w->cz[i], w->mask);
        w->order[w->start[b]++] = i;
    }
    for (size_t b = n_buckets; b > 0; b--) w->start[b] = w->start[b - 1];
    w->start[0] = 0;
}

/* ---- validation ------------------------------------------------------------ */

static int overlaps(const float *a, size_t na, const float *b, size_t nb)
{
    uintptr_t a0 = (uintptr_t)a, a1 = a0 + na * sizeof(float);
    uintptr_t b0 = (uintptr_t)b, b1 = b0 + nb * sizeof(float);
    return a0 < b1 && b0 < a1;
}

static int check_input(const float *pos, const float *vel, const float *pref, const float *radius,
                       const float *max_speed, const float *resp, int n, const ls_orca_params *p,
                       const float *out, ls_error *err)
{
    if (!p) return ls_error_set(err, LS_ERR_VALUE, "orca: params is NULL");
    if (n < 0) return ls_error_set(err, LS_ERR_VALUE, "orca: n is %d; expected >= 0", n);
    if (!(isfinite(p->time_horizon) && p->time_horizon > 0))
        return ls_error_set(err, LS_ERR_VALUE, "orca: time_horizon is %g; expected a finite value > 0",
                            (double)p->time_horizon);
    if (!(isfinite(p->neighbor_dist) && p->neighbor_dist > 0))
        return ls_error_set(err, LS_ERR_VALUE, "orca: neighbor_dist is %g; expected a finite value > 0",
                            (double)p->neighbor_dist);
    if (p->max_neighbors < 1)
        return ls_error_set(err, LS_ERR_VALUE, "orca: max_neighbors is %d; expected >= 1", p->max_neighbors);
    if (!(isfinite(p->dt) && p->dt > 0))
        return ls_error_set(err, LS_ERR_VALUE, "orca: dt is %g; expected a finite value > 0", (double)p->dt);
    if (p->search != LS_ORCA_GRID && p->search != LS_ORCA_ALL_PAIRS)
        return ls_error_set(err, LS_ERR_VALUE, "orca: search is %d; expected 0 (grid) or 1 (all pairs)",
                            p->search);
    if (p->dense_pass != 0 && p->dense_pass != 1)
        return ls_error_set(err, LS_ERR_VALUE, "orca: dense_pass is %d; expected 0 or 1", p->dense_pass);
    if (p->forward_only != 0 && p->forward_only != 1)
        return ls_error_set(err, LS_ERR_VALUE, "orca: forward_only is %d; expected 0 or 1", p->forward_only);
    if (p->contact_iterations < 0 || p->contact_iterations > LS_ORCA_MAX_CONTACT_ITERATIONS)
        return ls_error_set(err, LS_ERR_VALUE, "orca: contact_iterations is %d; expected 0..%d",
                            p->contact_iterations, LS_ORCA_MAX_CONTACT_ITERATIONS);
    if (n == 0) return LS_OK;
    const float *arrays[5] = {pos, vel, pref, radius, max_speed};
    const char *names[5] = {"pos", "vel", "pref", "radius", "max_speed"};
    const size_t sizes[5] = {2, 2, 2, 1, 1};
    if (!out) return ls_error_set(err, LS_ERR_VALUE, "orca: out_vel is NULL");
    for (int a = 0; a < 5; a++) {
        if (!arrays[a]) return ls_error_set(err, LS_ERR_VALUE, "orca: %s is NULL", names[a]);
        if (overlaps(out, 2 * (size_t)n, arrays[a], sizes[a] * (size_t)n))
            return ls_error_set(err, LS_ERR_VALUE, "orca: out_vel overlaps %s; pass a separate output array",
                                names[a]);
    }
    if (resp && overlaps(out, 2 * (size_t)n, resp, (size_t)n))
        return ls_error_set(err, LS_ERR_VALUE, "orca: out_vel overlaps responsibility; pass a separate output array");
    if (p->forward_count < 0 || p->forward_count > LS_ORCA_MAX_FORWARD)
        return ls_error_set(err, LS_ERR_VALUE, "orca: forward_count is %d; expected 0..%d", p->forward_count,
                            LS_ORCA_MAX_FORWARD);
    if (p->forward_count > 0 && !p->forward)
        return ls_error_set(err, LS_ERR_VALUE, "orca: forward is NULL with forward_count %d", p->forward_count);
    const int nf = p->forward_count;
    if (nf && overlaps(out, 2 * (size_t)n, p->forward, 2 * (size_t)nf * (size_t)n))
        return ls_error_set(err, LS_ERR_VALUE, "orca: out_vel overlaps forward; pass a separate output array");
    static const char *const axis[2] = {"x", "z"};
    for (int i = 0; i < n; i++) {
        for (int c = 0; c < 2; c++) {
            if (!isfinite(pos[2 * i + c]))
                return ls_error_set(err, LS_ERR_VALUE, "orca: agent %d: position %s is %g; expected a finite number",
                                    i, axis[c], (double)pos[2 * i + c]);
            if (!isfinite(vel[2 * i + c]))
                return ls_error_set(err, LS_ERR_VALUE, "orca: agent %d: velocity %s is %g; expected a finite number",
                                    i, axis[c], (double)vel[2 * i + c]);
            if (!isfinite(pref[2 * i + c]))
                return ls_error_set(err, LS_ERR_VALUE,
                                    "orca: agent %d: preferred velocity %s is %g; expected a finite number", i,
                                    axis[c], (double)pref[2 * i + c]);
            for (int f = 0; f < nf; f++)
                if (!isfinite(p->forward[2 * ((size_t)i * nf + f) + c]))
                    return ls_error_set(err, LS_ERR_VALUE,
                                        "orca: agent %d: forward direction %d %s is %g; expected a finite number",
                                        i, f, axis[c], (double)p->forward[2 * ((size_t)i * nf + f) + c]);
        }
        if (!(isfinite(radius[i]) && radius[i] > 0))
            return ls_error_set(err, LS_ERR_VALUE, "orca: agent %d: radius is %g; expected a finite value > 0", i,
                                (double)radius[i]);
        if (!(isfinite(max_speed[i]) && max_speed[i] >= 0))
            return ls_error_set(err, LS_ERR_VALUE, "orca: agent %d: max_speed is %g; expected a finite value >= 0",
                                i, (double)max_speed[i]);
        if (resp && !(isfinite(resp[i]) && resp[i] >= 0))
            return ls_error_set(err, LS_ERR_VALUE,
                                "orca: agent %d: responsibility is %g; expected a finite value >= 0", i,
                                (double)resp[i]);
    }
    return LS_OK;
}

/* ---- one agent -------------------------------------------------------------- */

/* Agent i's new velocity into (*rx, *rz); returns 1 when its half-planes could not all be
 * met (linearProgram3 was needed), else 0.  Second pass (stuck != NULL): a neighbour j
 * with stuck[j] moves at its first-pass velocity first_vel[j] and agent i takes the full
 * avoidance of that motion; returns -1 (nothing written) when i has no stuck neighbour. */
static int agent_velocity(const orca_ws *w, int i, const float *vel, const float *pref, const float *radius,
                          const float *max_speed, const float *resp, const ls_orca_params *p,
                          const unsigned char *stuck, const float *first_vel, double *rx, double *rz)
{
    const float *pos = w->pos;
    double vmax = max_speed[i];
    double wi = resp ? resp[i] : 1.0;
    double ox = pref[2 * i], oz = pref[2 * i + 1];
    if (vmax == 0.0) { /* static: cannot move */
        *rx = *rz = 0.0;
        return stuck ? -1 : 0;
    }
    int n_nb = wi > 0.0 ? find_neighbors(w, i) : 0; /* responsibility 0: does not avoid */
    if (stuck) {
        int any = 0;
        for (int a = 0; a < n_nb && !any; a++) any = stuck[w->nb[a].idx];
        if (!any) return -1;
    }
    double inv_tau = 1.0 / p->time_horizon, inv_dt = 1.0 / p->dt;
    double vix = vel[2 * i], viz = vel[2 * i + 1];
    orca_line *L = w->lines;
    int n_hard = 0;
    double pl = sqrt(ox * ox + oz * oz);
    if (p->forward_only && pl > 0.0) { /* a hard half-plane: v . pref >= 0 (no backing away) */
        L[0].px = L[0].pz = 0.0;
        L[0].dx = oz / pl;
        L[0].dz = -ox / pl;
        n_hard = 1;
        L++;
        for (int f = 0; f < p->forward_count; f++) { /* and the caller's: v . forward_f >= 0 */
            const float *d = p->forward + 2 * ((size_t)i * p->forward_count + f);
            double fl = sqrt((double)d[0] * d[0] + (double)d[1] * d[1]);
            if (!(fl > 0.0)) continue;
            L[0].px = L[0].pz = 0.0;
            L[0].dx = d[1] / fl;
            L[0].dz = -d[0] / fl;
            n_hard++;
            L++;
        }
    }
    for (int a = 0; a < n_nb; a++) {
        int j = w->nb[a].idx;
        double rpx = (double)pos[2 * j] - (double)pos[2 * i];
        double rpz = (double)pos[2 * j + 1] - (double)pos[2 * i + 1];
        int full = stuck && stuck[j]; /* j's velocity is known: avoid all of it */
        const float *vj = full ? first_vel + 2 * j : vel + 2 * j;
        double rvx = vix - vj[0], rvz = viz - vj[1];
        double d2 = rpx * rpx + rpz * rpz;
        double R = (double)radius[i] + (double)radius[j], R2 = R * R;
        double wj = max_speed[j] > 0 && !full ? (resp ? resp[j] : 1.0) : 0.0;
        double share = wi / (wi + wj);
        orca_line *ln = &L[a];
        double ux, uz;
        if (d2 > R2) { /* no collision: truncated cone of the time horizon */
            double wx = rvx - inv_tau * rpx, wz = rvz - inv_tau * rpz;
            double wl2 = wx * wx + wz * wz;
            double dp1 = wx * rpx + wz * rpz;
            if (dp1 < 0.0 && dp1 * dp1 > R2 * wl2) { /* project on the cut-off circle */
                double wl = sqrt(wl2);
                double uwx = wx / wl, uwz = wz / wl;
                ln->dx = uwz;
                ln->dz = -uwx;
                ux = (R * inv_tau - wl) * uwx;
                uz = (R * inv_tau - wl) * uwz;
            } else { /* project on a leg */
                double leg = sqrt(d2 - R2);
                if (det2(rpx, rpz, wx, wz) > 0.0) { /* left leg */
                    ln->dx = (rpx * leg - rpz * R) / d2;
                    ln->dz = (rpx * R + rpz * leg) / d2;
                } else { /* right leg */
                    ln->dx = -(rpx * leg + rpz * R) / d2;
                    ln->dz = -(-rpx * R + rpz * leg) / d2;
                }
                double dp2 = rvx * ln->dx + rvz * ln->dz;
                ux = dp2 * ln->dx - rvx;
                uz = dp2 * ln->dz - rvz;
            }
        } else { /* overlapping: separate within one time step */
            double wx = rvx - inv_dt * rpx, wz = rvz - inv_dt * rpz;
            double wl = sqrt(wx * wx + wz * wz);
            double uwx, uwz;
            if (wl > 0.0) {
                uwx = wx / wl;
                uwz = wz / wl;
            } else if (d2 > 0.0) { /* exactly on course to the same point: push apart */
                double dl = sqrt(d2);
                uwx = -rpx / dl;
                uwz = -rpz / dl;
            } else { /* same position, same velocity: the lower index goes +x */
                uwx = i < j ? 1.0 : -1.0;
                uwz = 0.0;
            }
            ln->dx = uwz;
            ln->dz = -uwx;
            ux = (R * inv_dt - wl) * uwx;
            uz = (R * inv_dt - wl) * uwz;
        }
        ln->px = vix + share * ux;
        ln->pz = viz + share * uz;
    }
    L = w->lines;
    int n_lines = n_nb + n_hard;
    int fail = lp2(L, n_lines, vmax, ox, oz, 0, rx, rz);
    if (fail < n_lines) lp3(L, n_lines, n_hard, fail, vmax, w->proj, rx, rz);
    return fail < n_lines;
}

/* ---- contact pass ------------------------------------------------------------ */

static int cmp_int(const void *a, const void *b)
{
    int x = *(const int *)a, y = *(const int *)b;
    return (x > y) - (x < y);
}

/* Agents j > i closer than sqrt(range2) now, ascending. */
static int contact_candidates(const orca_ws *w, int i, double range2, int *cand)
{
    int m = 0;
    if (!w->cx) {
        for (int j = i + 1; j < w->n; j++)
            if (dist2(w->pos, i, j) < range2) cand[m++] = j;
        return m;
    }
    for (int64_t gx = w->cx[i] - 1; gx <= w->cx[i] + 1; gx++) {
        for (int64_t gz = w->cz[i] - 1; gz <= w->cz[i] + 1; gz++) {
            size_t b = cell_hash(gx, gz, w->mask);
            for (int e = w->start[b]; e < w->start[b + 1]; e++) {
                int j = w->order[e];
                if (j <= i || w->cx[j] != gx || w->cz[j] != gz) continue;
                if (dist2(w->pos, i, j) < range2) cand[m++] = j;
            }
        }
    }
    if (m > 1) qsort(cand, (size_t)m, sizeof *cand, cmp_int);
    return m;
}

static void clamp_speed(double *q, const float *pos, int i, double vmax, double dt)
{
    double vx = (q[2 * i] - pos[2 * i]) / dt, vz = (q[2 * i + 1] - pos[2 * i + 1]) / dt;
    double sp = sqrt(vx * vx + vz * vz);
    if (sp > vmax) {
        q[2 * i] = pos[2 * i] + vx * (vmax / sp) * dt;
        q[2 * i + 1] = pos[2 * i + 1] + vz * (vmax / sp) * dt;
    }
}

/* Where two agents would overlap after the step, move their end points apart
 * (Gauss-Seidel over the pairs in index order, `iterations` sweeps), each by its
 * share, within its max speed; out_vel is updated from the end points. */
static void contact_pass(orca_ws *w, const float *radius, const float *max_speed, const float *resp,
                         const ls_orca_params *p, float *out_vel)
{
    const float *pos = w->pos;
    int n = w->n;
    double dt = p->dt, rmax = 0.0, vmaxmax = 0.0;
    double *q = w->pred;
    unsigned char *touched = w->stuck; /* the dense pass is over: reuse its flags */
    memset(touched, 0, (size_t)n);
    for (int i = 0; i < n; i++) {
        q[2 * i] = pos[2 * i] + (double)out_vel[2 * i] * dt;
        q[2 * i + 1] = pos[2 * i + 1] + (double)out_vel[2 * i + 1] * dt;
        if (radius[i] > rmax) rmax = radius[i];
        if (max_speed[i] > vmaxmax) vmaxmax = max_speed[i];
    }
    double reach = 2.0 * rmax + 2.0 * vmaxmax * dt; /* farther pairs cannot touch after dt */
    if (w->cx) build_grid(w, reach);
    double range2 = reach * reach;
    for (int it = 0; it < p->contact_iterations; it++) {
        int moved = 0;
        for (int i = 0; i < n; i++) {
            double wi = max_speed[i] > 0 ? (resp ? resp[i] : 1.0) : 0.0;
            int m = contact_candidates(w, i, range2, w->cand);
            for (int c = 0; c < m; c++) {
                int j = w->cand[c];
                double wj = max_speed[j] > 0 ? (resp ? resp[j] : 1.0) : 0.0;
                if (wi + wj <= 0.0) continue;
                double R = (double)radius[i] + (double)radius[j];
                double dx = q[2 * j] - q[2 * i], dz = q[2 * j + 1] - q[2 * i + 1];
                double d2 = dx * dx + dz * dz;
                if (d2 >= R * R) continue;
                double dl = sqrt(d2), nx, nz;
                if (dl > 0.0) {
                    nx = dx / dl;
                    nz = dz / dl;
                } else { /* same end point: apart along their current offset, else along x */
                    double ox = (double)pos[2 * j] - pos[2 * i], oz = (double)pos[2 * j + 1] - pos[2 * i + 1];
                    double ol = sqrt(ox * ox + oz * oz);
                    nx = ol > 0.0 ? ox / ol : 1.0;
                    nz = ol > 0.0 ? oz / ol : 0.0;
                }
                double over = R - dl, si = wi / (wi + wj), sj = wj / (wi + wj);
                q[2 * i] -= si * over * nx;
                q[2 * i + 1] -= si * over * nz;
                q[2 * j] += sj * over * nx;
                q[2 * j + 1] += sj * over * nz;
                if (si > 0.0) clamp_speed(q, pos, i, max_speed[i], dt);
                if (sj > 0.0) clamp_speed(q, pos, j, max_speed[j], dt);
                touched[i] = touched[j] = 1;
                moved = 1;
            }
        }
        if (!moved) break;
    }
    for (int i = 0; i < n; i++) {
        if (!touched[i]) continue; /* untouched velocities stay exactly as ORCA chose them */
        out_vel[2 * i] = (float)((q[2 * i] - pos[2 * i]) / dt);
        out_vel[2 * i + 1] = (float)((q[2 * i + 1] - pos[2 * i + 1]) / dt);
    }
}

/* ---- entry point ------------------------------------------------------------- */

static int store_velocity(float *out_vel, int i, double rx, double rz, ls_error *err)
{
    if (!isfinite(rx) || !isfinite(rz))
        return ls_error_set(err, LS_ERR_NUMERIC, "orca: agent %d: the new velocity is not finite (%g, %g)", i, rx,
                            rz);
    out_vel[2 * i] = (float)rx;
    out_vel[2 * i + 1] = (float)rz;
    return LS_OK;
}

static size_t align16(size_t s) { return (s + 15) & ~(size_t)15; }

int ls_orca_velocities(const float *pos, const float *vel, const float *pref, const float *radius,
                       const float *max_speed, const float *responsibility, int n,
                       const ls_orca_params *p, float *out_vel, ls_error *err)
{
    int st = check_input(pos, vel, pref, radius, max_speed, responsibility, n, p, out_vel, err);
    if (st) return st;
    if (n == 0) return LS_OK;
    if ((size_t)n > SIZE_MAX / 64)
        return ls_error_set(err, LS_ERR_LIMIT, "orca: %d agents exceed this machine's address space", n);

    orca_ws w;
    memset(&w, 0, sizeof w);
    w.pos = pos;
    w.n = n;
    w.k = p->max_neighbors < n - 1 ? p->max_neighbors : n - 1;
    w.range2 = (double)p->neighbor_dist * (double)p->neighbor_dist;
    int grid = p->search == LS_ORCA_GRID && n > 1;
    size_t n_buckets = 8;
    while (n_buckets < (size_t)n) n_buckets <<= 1;
    size_t kk = (size_t)(w.k > 0 ? w.k : 1);
    /* one allocation: [cx n][cz n][start n_buckets+1][order n][nb k][lines k][proj k] */
    size_t s_cell = grid ? align16((size_t)n * sizeof(int64_t)) : 0;
    size_t s_start = grid ? align16((n_buckets + 1) * sizeof(int)) : 0;
    size_t s_order = grid ? align16((size_t)n * sizeof(int)) : 0;
    size_t s_nb = align16(kk * sizeof(orca_nb));
    size_t s_lines = align16((kk + 1 + LS_ORCA_MAX_FORWARD) * sizeof(orca_line)); /* + forward-only lines */
    size_t s_stuck = align16((size_t)n);
    int contact = p->contact_iterations > 0 && n > 1;
    size_t s_pred = contact ? align16(2 * (size_t)n * sizeof(double)) : 0;
    size_t s_cand = contact ? align16((size_t)n * sizeof(int)) : 0;
    size_t total = 2 * s_cell + s_start + s_order + s_nb + 2 * s_lines + s_stuck + s_pred + s_cand;
    char *mem = malloc(total);
    if (!mem) return ls_error_set(err, LS_ERR_NOMEM, "orca: cannot allocate %zu bytes of workspace for %d agents",
                                  total, n);
    char *cur = mem;
    if (grid) {
        w.cx = (int64_t *)cur; cur += s_cell;
        w.cz = (int64_t *)cur; cur += s_cell;
        w.start = (int *)cur; cur += s_start;
        w.order = (int *)cur; cur += s_order;
        w.mask = n_buckets - 1;
        build_grid(&w, (double)p->neighbor_dist);
    }
    w.nb = (orca_nb *)cur; cur += s_nb;
    w.lines = (orca_line *)cur; cur += s_lines;
    w.proj = (orca_line *)cur; cur += s_lines;
    w.stuck = (unsigned char *)cur; cur += s_stuck;
    if (contact) {
        w.pred = (double *)cur; cur += s_pred;
        w.cand = (int *)cur;
    }

    st = LS_OK;
    int n_stuck = 0;
    for (int i = 0; i < n && !st; i++) {
        double rx, rz;
        w.stuck[i] = (unsigned char)agent_velocity(&w, i, vel, pref, radius, max_speed, responsibility, p, NULL,
                                                   NULL, &rx, &rz);
        n_stuck += w.stuck[i];
        st = store_velocity(out_vel, i, rx, rz, err);
    }
    /* dense crowds: agents that could not meet their half-planes move as pass 1 chose;
     * their neighbours re-plan, taking the full avoidance of that motion */
    if (!st && n_stuck && p->dense_pass) {
        for (int i = 0; i < n && !st; i++) {
            if (w.stuck[i]) continue;
            double rx, rz;
            int r = agent_velocity(&w, i, vel, pref, radius, max_speed, responsibility, p, w.stuck, out_vel,
                                   &rx, &rz);
            if (r >= 0) st = store_velocity(out_vel, i, rx, rz, err);
        }
    }
    if (!st && contact) contact_pass(&w, radius, max_speed, responsibility, p, out_vel);
    free(mem);
    return st;
}
