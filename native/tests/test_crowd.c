/* test_crowd.c - ORCA reciprocal collision avoidance (ls_crowd.h): hand-computed
 * cases, grid against all pairs, bad input, and crossing crowds simulated step by step. */
#include "ls_crowd.h"
#include "test.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

static uint64_t crowd_rng;
static void crowd_seed(uint64_t s) { crowd_rng = s ? s : 0x9E3779B97F4A7C15ull; }
static double crowd_uniform(void) /* xorshift64, [0, 1) */
{
    crowd_rng ^= crowd_rng << 13;
    crowd_rng ^= crowd_rng >> 7;
    crowd_rng ^= crowd_rng << 17;
    return (double)(crowd_rng >> 11) / 9007199254740992.0;
}

static ls_orca_params plain_params(float time_horizon)
{
    ls_orca_params p = ls_orca_default_params();
    p.time_horizon = time_horizon;
    p.dense_pass = 0;
    p.contact_iterations = 0;
    return p;
}

static void test_orca_defaults(void)
{
    ls_orca_params p = ls_orca_default_params();
    CHECK_NEAR(p.time_horizon, 2.0, 0);
    CHECK_NEAR(p.neighbor_dist, 5.0, 0);
    CHECK(p.max_neighbors == 10);
    CHECK_NEAR(p.dt, 0.1, 1e-7);
    CHECK(p.search == LS_ORCA_GRID && p.dense_pass == 1 && p.contact_iterations == 4 && p.forward_only == 0);
}

static void test_orca_lone_agent_keeps_pref_or_clips_it(void)
{
    ls_orca_params p = ls_orca_default_params();
    ls_error err = {0};
    float pos[2] = {1, 2}, vel[2] = {0, 0}, pref[2] = {0.8f, 0.6f}, rad[1] = {0.25f}, vmax[1] = {1.3f}, out[2];
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, NULL, 1, &p, out, &err) == LS_OK);
    CHECK(out[0] == 0.8f && out[1] == 0.6f); /* exactly: speed 1 < 1.3 */
    float fast[2] = {3, 4};                   /* 5 m/s: clipped to 1.3 along (0.6, 0.8) */
    CHECK(ls_orca_velocities(pos, vel, fast, rad, vmax, NULL, 1, &p, out, &err) == LS_OK);
    CHECK_NEAR(out[0], 0.78, 1e-6);
    CHECK_NEAR(out[1], 1.04, 1e-6);
    /* a neighbour beyond neighbor_dist is ignored, even on a collision course */
    float pos2[4] = {0, 0, 6, 0}, vel2[4] = {1, 0, -1, 0}, rad2[2] = {0.25f, 0.25f}, vmax2[2] = {1.3f, 1.3f}, out2[4];
    CHECK(ls_orca_velocities(pos2, vel2, vel2, rad2, vmax2, NULL, 2, &p, out2, &err) == LS_OK);
    CHECK(out2[0] == 1.0f && out2[1] == 0.0f && out2[2] == -1.0f && out2[3] == 0.0f);
}

/* Head-on at 1 m/s each, 4 m apart, radii 0.25, time horizon 4 s: relative position
 * (4, 0), relative velocity (2, 0), w = (2, 0) - (4, 0) / 4 = (1, 0) points at the
 * other agent, so the closest boundary of the velocity obstacle is a leg: with
 * leg = sqrt(16 - 0.25) and, w being on the centre line, the right leg
 * d = (-leg / 4, 1 / 8), u = (relv . d) d - relv = (leg^2 / 8 - 2, -leg / 16), and
 * each agent takes half: v = (1, 0) + u / 2 = (1 - 1/64, -sqrt(15.75) / 32). */
static void test_orca_head_on_hand_computed(void)
{
    ls_orca_params p = plain_params(4.0f);
    ls_error err = {0};
    float pos[4] = {-2, 0, 2, 0}, vel[4] = {1, 0, -1, 0}, rad[2] = {0.25f, 0.25f}, vmax[2] = {1.3f, 1.3f}, out[4];
    CHECK(ls_orca_velocities(pos, vel, vel, rad, vmax, NULL, 2, &p, out, &err) == LS_OK);
    CHECK_NEAR(out[0], 1.0 - 1.0 / 64.0, 1e-6);
    CHECK_NEAR(out[1], -sqrt(15.75) / 32.0, 1e-6);
    /* the other one deviates to the opposite side by the same amount */
    CHECK(out[2] == -out[0] && out[3] == -out[1]);
    /* the default passes change nothing here (no agent is stuck, nothing overlaps) */
    ls_orca_params d = ls_orca_default_params();
    d.time_horizon = 4.0f;
    float out2[4];
    CHECK(ls_orca_velocities(pos, vel, vel, rad, vmax, NULL, 2, &d, out2, &err) == LS_OK);
    CHECK(memcmp(out, out2, sizeof out) == 0);
    /* with a 1 s horizon the collision (in 1.75 s) is beyond it: no change */
    ls_orca_params q = plain_params(1.0f);
    CHECK(ls_orca_velocities(pos, vel, vel, rad, vmax, NULL, 2, &q, out, &err) == LS_OK);
    CHECK(out[0] == 1.0f && out[1] == 0.0f && out[2] == -1.0f && out[3] == 0.0f);
}

/* Smallest distance between two points moving linearly from a0->a1 and b0->b1. */
static double segment_min_dist(const float *a0, const float *a1, const float *b0, const float *b1)
{
    double px = (double)b0[0] - a0[0], pz = (double)b0[1] - a0[1];
    double vx = ((double)b1[0] - a1[0]) - px, vz = ((double)b1[1] - a1[1]) - pz;
    double vv = vx * vx + vz * vz, s = vv > 0 ? -(px * vx + pz * vz) / vv : 0.0;
    s = s < 0 ? 0 : s > 1 ? 1 : s;
    return hypot(px + s * vx, pz + s * vz);
}

typedef struct {
    double min_dist;      /* walkers with walkers and with static agents, along the motion */
    double max_goal_err;  /* at the end */
    double worst_arrival; /* max over walkers of arrival time / free walking time */
    double max_abs_z;     /* walkers' centres */
} sim_result;

/* Walk agents 0..n_walk-1 towards their goals at `speed` (slowing on the last step),
 * agents n_walk..n-1 static; returns the figures above.  perturb > 0: each step every
 * walker's preferred velocity gets a random offset of up to that many m/s, as RVO2's
 * examples do against the stalls of perfect symmetry (see ls_crowd.h). */
static int simulate(int n, int n_walk, float *pos, const float *goal, float radius, float speed, int steps,
                    double perturb, const ls_orca_params *p, sim_result *res)
{
    size_t b = (size_t)n * 2 * sizeof(float);
    float *vel = calloc(1, b), *pref = calloc(1, b), *out = calloc(1, b), *prev = calloc(1, b);
    float *rad = malloc((size_t)n * sizeof(float)), *vmax = malloc((size_t)n * sizeof(float));
    double *free_time = malloc((size_t)n * sizeof(double)), *arrival = malloc((size_t)n * sizeof(double));
    int st = LS_OK;
    ls_error err = {0};
    double dt = p->dt;
    res->min_dist = 1e30;
    res->max_abs_z = 0;
    for (int i = 0; i < n; i++) {
        rad[i] = radius;
        vmax[i] = i < n_walk ? speed : 0.0f;
        free_time[i] = i < n_walk ? hypot(goal[2 * i] - pos[2 * i], goal[2 * i + 1] - pos[2 * i + 1]) / speed : 0;
        arrival[i] = -1;
    }
    for (int s = 0; s < steps && !st; s++) {
        for (int i = 0; i < n_walk; i++) {
            double dx = goal[2 * i] - pos[2 * i], dz = goal[2 * i + 1] - pos[2 * i + 1], d = hypot(dx, dz);
            double sp = d / dt < speed ? d / dt : speed;
            pref[2 * i] = d > 0 ? (float)(dx / d * sp) : 0.0f;
            pref[2 * i + 1] = d > 0 ? (float)(dz / d * sp) : 0.0f;
            if (perturb > 0 && d > 0.1) {
                double ang = crowd_uniform() * 6.283185307179586, m = perturb * crowd_uniform();
                pref[2 * i] += (float)(m * cos(ang));
                pref[2 * i + 1] += (float)(m * sin(ang));
            }
        }
        st = ls_orca_velocities(pos, vel, pref, rad, vmax, NULL, n, p, out, &err);
        if (st) {
            printf("  simulate: %s\n", err.message);
            break;
        }
        memcpy(prev, pos, b);
        memcpy(vel, out, b);
        for (int i = 0; i < 2 * n; i++) pos[i] = (float)(pos[i] + vel[i] * dt);
        for (int i = 0; i < n_walk; i++) {
            for (int j = i + 1; j < n; j++) {
                double d = segment_min_dist(prev + 2 * i, pos + 2 * i, prev + 2 * j, pos + 2 * j);
                if (d < res->min_dist) res->min_dist = d;
            }
            if (fabs(pos[2 * i + 1]) > res->max_abs_z) res->max_abs_z = fabs(pos[2 * i + 1]);
            double e = hypot(goal[2 * i] - pos[2 * i], goal[2 * i + 1] - pos[2 * i + 1]);
            if (e < 0.05 && arrival[i] < 0) arrival[i] = (s + 1) * dt;
        }
    }
    res->max_goal_err = 0;
    res->worst_arrival = 0;
    for (int i = 0; i < n_walk; i++) {
        double e = hypot(goal[2 * i] - pos[2 * i], goal[2 * i + 1] - pos[2 * i + 1]);
        if (e > res->max_goal_err) res->max_goal_err = e;
        double r = arrival[i] < 0 ? 1e30 : arrival[i] / free_time[i];
        if (r > res->worst_arrival) res->worst_arrival = r;
    }
    free(vel); free(pref); free(out); free(prev); free(rad); free(vmax); free(free_time); free(arrival);
    return st;
}

static void test_orca_head_on_simulation_never_overlaps(void)
{
    for (int variant = 0; variant < 2; variant++) { /* plain ORCA, then with the default passes */
        ls_orca_params p = variant ? ls_orca_default_params() : plain_params(2.0f);
        float pos[4] = {-4, 0, 4, 0}, goal[4] = {4, 0, -4, 0};
        sim_result r;
        CHECK(simulate(2, 2, pos, goal, 0.25f, 1.3f, 150, 0.0, &p, &r) == LS_OK);
        CHECK(r.min_dist >= 0.5 - 1e-4);
        CHECK(r.min_dist < 0.55); /* they did meet: the check above is not empty */
        CHECK(r.max_goal_err < 1e-3);
        CHECK(r.worst_arrival < 1.2);
        CHECK(r.max_abs_z > 0.2); /* both stepped aside ... */
        CHECK(pos[0] == -pos[2] && pos[1] == -pos[3]); /* ... symmetrically, all the way */
    }
    /* step by step: opposite sides, equal amounts */
    ls_orca_params p = plain_params(2.0f);
    float pos[4] = {-4, 0, 4, 0}, vel[4] = {0, 0, 0, 0}, out[4];
    float rad[2] = {0.25f, 0.25f}, vmax[2] = {1.3f, 1.3f}, pref[4] = {1.3f, 0, -1.3f, 0};
    ls_error err = {0};
    double max_dev = 0;
    for (int s = 0; s < 40; s++) {
        CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, NULL, 2, &p, out, &err) == LS_OK);
        CHECK(out[2] == -out[0] && out[3] == -out[1]);
        if (fabs(out[1]) > max_dev) max_dev = fabs(out[1]);
        memcpy(vel, out, sizeof vel);
        for (int i = 0; i < 4; i++) pos[i] = (float)(pos[i] + vel[i] * 0.1);
    }
    CHECK(max_dev > 0.1);
}

/* Towards a static agent (max_speed 0), 3 m ahead, at 1 m/s, horizon 4 s: as above
 * with relative position (3, 0), relative velocity (1, 0), w = (0.25, 0), leg =
 * sqrt(8.75): d = (-leg / 3, 1 / 6), u = (8.75 / 9 - 1, -leg / 18), all of it taken
 * by the walker (the static agent cannot move): v = (1, 0) + u. */
static void test_orca_static_agent_takes_no_share(void)
{
    ls_orca_params p = plain_params(4.0f);
    ls_error err = {0};
    float pos[4] = {-3, 0, 0, 0}, vel[4] = {1, 0, 0, 0}, pref[4] = {1, 0, 0, 0};
    float rad[2] = {0.25f, 0.25f}, vmax[2] = {1.3f, 0.0f}, out[4];
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, NULL, 2, &p, out, &err) == LS_OK);
    CHECK_NEAR(out[0], 8.75 / 9.0, 1e-6);
    CHECK_NEAR(out[1], -sqrt(8.75) / 18.0, 1e-6);
    CHECK(out[2] == 0.0f && out[3] == 0.0f);
    /* the same neighbour able to move (standing, max_speed 1.3): half of it */
    float vmax2[2] = {1.3f, 1.3f};
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax2, NULL, 2, &p, out, &err) == LS_OK);
    CHECK_NEAR(out[0], 1.0 + 0.5 * (8.75 / 9.0 - 1.0), 1e-6);
    CHECK_NEAR(out[1], -0.5 * sqrt(8.75) / 18.0, 1e-6);
    /* responsibility 0 on the neighbour: it keeps its preferred velocity and the
     * walker takes the whole avoidance, as for a static agent */
    float resp[2] = {1.0f, 0.0f}, pref2[4] = {1, 0, 0.3f, 0};
    CHECK(ls_orca_velocities(pos, vel, pref2, rad, vmax2, resp, 2, &p, out, &err) == LS_OK);
    CHECK_NEAR(out[0], 8.75 / 9.0, 1e-6);
    CHECK_NEAR(out[1], -sqrt(8.75) / 18.0, 1e-6);
    CHECK(out[2] == 0.3f && out[3] == 0.0f);
    /* weights 3 : 1 -> the walker takes 3/4 */
    float resp31[2] = {3.0f, 1.0f};
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax2, resp31, 2, &p, out, &err) == LS_OK);
    CHECK_NEAR(out[1], -0.75 * sqrt(8.75) / 18.0, 1e-6);

    crowd_seed(3);
    /* walking from (-3, 0) to (3, 0) past a static agent 1 cm off its line: around it */
    for (int variant = 0; variant < 2; variant++) {
        ls_orca_params q = variant ? ls_orca_default_params() : plain_params(2.0f);
        float sp[4] = {-3, 0, 0, 0.01f}, goal[4] = {3, 0, 0, 0.01f};
        sim_result r;
        CHECK(simulate(2, 1, sp, goal, 0.25f, 1.3f, 100, 0.0, &q, &r) == LS_OK);
        CHECK(r.min_dist >= 0.5 - 1e-4);
        CHECK(r.max_goal_err < 1e-3);
        CHECK(r.worst_arrival < 1.1); /* 4.6 s free, 4.9 s with the detour */
        CHECK(r.max_abs_z > 0.4);     /* it went around, not through */
        CHECK(sp[2] == 0.0f && sp[3] == 0.01f); /* the static agent never moved */
    }
    /* exactly on its line: perfect symmetry, ORCA's known stall (as in RVO2): the walker
     * slows down and stops in front of it, never touching */
    {
        ls_orca_params q = ls_orca_default_params();
        float sp[4] = {-3, 0, 0, 0}, goal[4] = {3, 0, 0, 0};
        sim_result r;
        CHECK(simulate(2, 1, sp, goal, 0.25f, 1.3f, 100, 0.0, &q, &r) == LS_OK);
        CHECK(r.min_dist >= 0.5 - 1e-4);
        CHECK(sp[1] == 0.0f && sp[0] < -0.5f && sp[0] > -0.55f);
        /* a random 1 mm/s in its preferred velocity (RVO2's examples do the same) frees it */
        float sp2[4] = {-3, 0, 0, 0};
        CHECK(simulate(2, 1, sp2, goal, 0.25f, 1.3f, 100, 1e-3, &q, &r) == LS_OK);
        CHECK(r.min_dist >= 0.5 - 1e-4);
        CHECK(r.max_goal_err < 0.01);
    }
}

/* Already overlapping, standing: relative position (0.3, 0) < 0.5; with dt = 0.1 the
 * cut-off centre is (3, 0), w = (-3, 0), u = (0.5 / 0.1 - 3) (-1, 0) = (-2, 0), half each:
 * they separate at 1 m/s each, touching after one step.  With max speed 0.5 the
 * program is infeasible and linearProgram3 gives the least violation: 0.5 m/s apart. */
static void test_orca_overlapping_agents_pushed_apart(void)
{
    ls_orca_params p = plain_params(2.0f);
    ls_error err = {0};
    float pos[4] = {0, 0, 0.3f, 0}, zero[4] = {0, 0, 0, 0}, rad[2] = {0.25f, 0.25f}, vmax[2] = {1.3f, 1.3f}, out[4];
    CHECK(ls_orca_velocities(pos, zero, zero, rad, vmax, NULL, 2, &p, out, &err) == LS_OK);
    CHECK_NEAR(out[0], -1.0, 1e-6);
    CHECK_NEAR(out[1], 0.0, 1e-9);
    CHECK_NEAR(out[2], 1.0, 1e-6);
    CHECK_NEAR(out[3], 0.0, 1e-9);
    float slow[2] = {0.5f, 0.5f};
    CHECK(ls_orca_velocities(pos, zero, zero, rad, slow, NULL, 2, &p, out, &err) == LS_OK);
    CHECK_NEAR(out[0], -0.5, 1e-6);
    CHECK_NEAR(out[2], 0.5, 1e-6);
    CHECK_NEAR(out[1], 0.0, 1e-9);
    /* the same two at the same point: pushed apart along x (lower index +x),
     * (R / dt) / 2 = 2.5 m/s each */
    float same[4] = {1, 1, 1, 1}, fast[2] = {5, 5};
    CHECK(ls_orca_velocities(same, zero, zero, rad, fast, NULL, 2, &p, out, &err) == LS_OK);
    CHECK_NEAR(out[0], 2.5, 1e-6);
    CHECK_NEAR(out[2], -2.5, 1e-6);
    /* the contact pass cannot beat the speed limit either, and changes nothing here */
    ls_orca_params d = ls_orca_default_params();
    CHECK(ls_orca_velocities(pos, zero, zero, rad, slow, NULL, 2, &d, out, &err) == LS_OK);
    CHECK_NEAR(out[0], -0.5, 1e-6);
    CHECK_NEAR(out[2], 0.5, 1e-6);
    /* a walker pushing into a standing agent it already overlaps: plain ORCA lets it
     * keep part of the overlap after the step, the contact pass removes it */
    float pos3[4] = {0, 0, 0.45f, 0}, vel3[4] = {1.3f, 0, 0, 0}, pref3[4] = {1.3f, 0, 0, 0};
    float still[2] = {1.3f, 0.0f};
    CHECK(ls_orca_velocities(pos3, vel3, pref3, rad, still, NULL, 2, &d, out, &err) == LS_OK);
    double gap = hypot(0.45 + out[2] * 0.1 - out[0] * 0.1, (out[3] - out[1]) * 0.1);
    CHECK(gap >= 0.5 - 1e-6);
}

static void random_scene(int n, float extent, float *pos, float *vel, float *pref, float *rad, float *vmax,
                         float *resp)
{
    for (int i = 0; i < n; i++) {
        pos[2 * i] = (float)(crowd_uniform() * extent);
        pos[2 * i + 1] = (float)(crowd_uniform() * extent);
        vel[2 * i] = (float)(crowd_uniform() * 3 - 1.5);
        vel[2 * i + 1] = (float)(crowd_uniform() * 3 - 1.5);
        pref[2 * i] = (float)(crowd_uniform() * 3 - 1.5);
        pref[2 * i + 1] = (float)(crowd_uniform() * 3 - 1.5);
        rad[i] = (float)(0.2 + crowd_uniform() * 0.15);
        vmax[i] = crowd_uniform() < 0.1 ? 0.0f : (float)(0.5 + crowd_uniform() * 1.5);
        resp[i] = crowd_uniform() < 0.1 ? 0.0f : (float)(0.5 + crowd_uniform());
    }
}

static void test_orca_grid_equals_all_pairs(void)
{
    enum { N = 200 };
    static float pos[2 * N], vel[2 * N], pref[2 * N], rad[N], vmax[N], resp[N], a[2 * N], b[2 * N];
    ls_error err = {0};
    const float extents[3] = {12.0f, 40.0f, 2e6f}; /* dense (overlaps), sparse, huge */
    crowd_seed(1);
    for (int e = 0; e < 3; e++) {
        random_scene(N, extents[e], pos, vel, pref, rad, vmax, resp);
        if (e == 2) /* a dense cluster far from the rest */
            for (int i = 0; i < N / 2; i++) {
                pos[2 * i] = (float)(1e6 + crowd_uniform() * 8);
                pos[2 * i + 1] = (float)(-1e6 + crowd_uniform() * 8);
            }
        for (int cfg = 0; cfg < 4; cfg++) {
            ls_orca_params p = ls_orca_default_params();
            p.neighbor_dist = cfg & 1 ? 3.0f : 1.2f;
            p.max_neighbors = cfg & 2 ? 8 : 500;
            p.contact_iterations = cfg == 3 ? 0 : 4;
            const float *r = cfg == 1 ? NULL : resp;
            p.search = LS_ORCA_GRID;
            CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, r, N, &p, a, &err) == LS_OK);
            p.search = LS_ORCA_ALL_PAIRS;
            CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, r, N, &p, b, &err) == LS_OK);
            CHECK(memcmp(a, b, sizeof a) == 0);
            int moved = 0; /* and avoidance happened at all */
            for (int i = 0; i < N; i++) {
                double vx = pref[2 * i], vz = pref[2 * i + 1], s = hypot(vx, vz);
                if (s > vmax[i]) { vx *= vmax[i] / s; vz *= vmax[i] / s; }
                if (fabs(a[2 * i] - vx) > 1e-4 || fabs(a[2 * i + 1] - vz) > 1e-4) moved++;
                double sp = hypot(a[2 * i], a[2 * i + 1]);
                CHECK(sp <= vmax[i] * (1 + 1e-5) + 1e-6); /* never above max speed */
            }
            CHECK(moved > (e == 1 ? 10 : 50));
        }
    }
}

static int msg_has(const ls_error *err, const char *a, const char *b)
{
    return strstr(err->message, a) != NULL && (!b || strstr(err->message, b) != NULL);
}

static void test_orca_bad_input(void)
{
    enum { N = 5 };
    float pos[2 * N], vel[2 * N], pref[2 * N], rad[N], vmax[N], resp[N], out[2 * N];
    for (int i = 0; i < N; i++) {
        pos[2 * i] = (float)i;
        pos[2 * i + 1] = 0;
        vel[2 * i] = vel[2 * i + 1] = pref[2 * i] = pref[2 * i + 1] = 0;
        rad[i] = 0.25f;
        vmax[i] = 1.3f;
        resp[i] = 1;
    }
    ls_orca_params p = ls_orca_default_params();
    ls_error err = {0};
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, resp, N, &p, out, &err) == LS_OK);
    CHECK(ls_orca_velocities(NULL, NULL, NULL, NULL, NULL, NULL, 0, &p, NULL, &err) == LS_OK);
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, resp, -1, &p, out, &err) == LS_ERR_VALUE);
    CHECK(msg_has(&err, "n is -1", NULL));
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, resp, N, NULL, out, &err) == LS_ERR_VALUE);
    CHECK(ls_orca_velocities(NULL, vel, pref, rad, vmax, resp, N, &p, out, &err) == LS_ERR_VALUE);
    CHECK(msg_has(&err, "pos is NULL", NULL));
    CHECK(ls_orca_velocities(pos, vel, pref, rad, NULL, resp, N, &p, out, &err) == LS_ERR_VALUE);
    CHECK(msg_has(&err, "max_speed is NULL", NULL));
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, resp, N, &p, NULL, &err) == LS_ERR_VALUE);
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, resp, N, &p, vel, &err) == LS_ERR_VALUE);
    CHECK(msg_has(&err, "out_vel overlaps vel", NULL));
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, out, N, &p, out, &err) == LS_ERR_VALUE);
    CHECK(msg_has(&err, "overlaps responsibility", NULL));

    struct { float *arr; int idx; float bad; const char *field; } cases[] = {
        {pos, 2 * 3, NAN, "agent 3: position x is nan"},
        {pos, 2 * 3 + 1, INFINITY, "agent 3: position z is inf"},
        {vel, 2 * 3 + 1, NAN, "agent 3: velocity z"},
        {pref, 2 * 3, -INFINITY, "agent 3: preferred velocity x is -inf"},
        {rad, 3, 0.0f, "agent 3: radius is 0; expected a finite value > 0"},
        {rad, 3, -0.1f, "agent 3: radius is -0.1"},
        {rad, 3, NAN, "agent 3: radius is nan"},
        {vmax, 3, -1.0f, "agent 3: max_speed is -1; expected a finite value >= 0"},
        {vmax, 3, INFINITY, "agent 3: max_speed is inf"},
        {resp, 3, -0.5f, "agent 3: responsibility is -0.5"},
    };
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        float keep = cases[c].arr[cases[c].idx];
        cases[c].arr[cases[c].idx] = cases[c].bad;
        ls_error_clear(&err);
        CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, resp, N, &p, out, &err) == LS_ERR_VALUE);
        if (!msg_has(&err, cases[c].field, NULL)) {
            printf("  message: %s (expected '%s')\n", err.message, cases[c].field);
            CHECK(0);
        }
        cases[c].arr[cases[c].idx] = keep;
    }
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, resp, N, &p, out, &err) == LS_OK);

    ls_orca_params q;
    q = p; q.time_horizon = 0;
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, resp, N, &q, out, &err) == LS_ERR_VALUE);
    CHECK(msg_has(&err, "time_horizon is 0", NULL));
    q = p; q.neighbor_dist = NAN;
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, resp, N, &q, out, &err) == LS_ERR_VALUE);
    CHECK(msg_has(&err, "neighbor_dist is nan", NULL));
    q = p; q.max_neighbors = 0;
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, resp, N, &q, out, &err) == LS_ERR_VALUE);
    CHECK(msg_has(&err, "max_neighbors is 0; expected >= 1", NULL));
    q = p; q.dt = -0.1f;
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, resp, N, &q, out, &err) == LS_ERR_VALUE);
    CHECK(msg_has(&err, "dt is -0.1", NULL));
    q = p; q.search = 7;
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, resp, N, &q, out, &err) == LS_ERR_VALUE);
    CHECK(msg_has(&err, "search is 7", NULL));
    q = p; q.dense_pass = 2;
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, resp, N, &q, out, &err) == LS_ERR_VALUE);
    q = p; q.contact_iterations = -1;
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, resp, N, &q, out, &err) == LS_ERR_VALUE);
    CHECK(msg_has(&err, "contact_iterations is -1", NULL));
    q = p; q.forward_only = 2;
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, resp, N, &q, out, &err) == LS_ERR_VALUE);
    CHECK(msg_has(&err, "forward_only is 2; expected 0 or 1", NULL));
    float bad_fwd[4 * N]; /* room for two directions each */
    for (int i = 0; i < 4 * N; i++) bad_fwd[i] = 1.0f;
    bad_fwd[3] = NAN;
    q = p; q.forward_only = 1; q.forward = bad_fwd; q.forward_count = 1;
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, resp, N, &q, out, &err) == LS_ERR_VALUE);
    CHECK(msg_has(&err, "agent 1: forward direction 0 z is nan", NULL));
    q.forward_count = 2; /* agent 0's second direction now */
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, resp, N, &q, out, &err) == LS_ERR_VALUE);
    CHECK(msg_has(&err, "agent 0: forward direction 1 z is nan", NULL));
    q.forward_count = LS_ORCA_MAX_FORWARD + 1;
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, resp, N, &q, out, &err) == LS_ERR_VALUE);
    CHECK(msg_has(&err, "forward_count is 5; expected 0..4", NULL));
    q.forward_count = 1; q.forward = NULL;
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, resp, N, &q, out, &err) == LS_ERR_VALUE);
    CHECK(msg_has(&err, "forward is NULL with forward_count 1", NULL));
    q.forward = out; q.forward_count = 1;
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, resp, N, &q, out, &err) == LS_ERR_VALUE);
    CHECK(msg_has(&err, "out_vel overlaps forward", NULL));
    /* NULL err is fine */
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, resp, -1, &p, out, NULL) == LS_ERR_VALUE);
}

/* 2 x 25 agents head-on in a 6 m corridor (walls: static discs), 5 x 5 blocks
 * 1 m x 1.2 m, 14 m to walk; radius 0.25, 1.3 m/s, dt 0.1 s. */
static int corridor_scene(float *pos, float *goal, double jitter)
{
    int a = 0;
    for (int side = 0; side < 2; side++)
        for (int r = 0; r < 5; r++)
            for (int c = 0; c < 5; c++) {
                double x = -9.0 + r, z = -2.4 + 1.2 * c, sx = side ? -1 : 1;
                pos[2 * a] = (float)(sx * x + jitter * (2 * crowd_uniform() - 1));
                pos[2 * a + 1] = (float)(z + jitter * (2 * crowd_uniform() - 1));
                goal[2 * a] = (float)(sx * (x + 14));
                goal[2 * a + 1] = (float)z;
                a++;
            }
    for (int k = 0; k <= 60; k++) /* walls at z = +-3.25: discs of 0.25 every 0.4 m, x -12..12 */
        for (int side = 0; side < 2; side++) {
            pos[2 * a] = goal[2 * a] = (float)(-12 + 0.4 * k);
            pos[2 * a + 1] = goal[2 * a + 1] = side ? 3.25f : -3.25f;
            a++;
        }
    return a;
}

/* 4 x 10 agents from the four sides crossing at a right angle in the middle: each
 * group 2 rows x 5 at 1 m, starting 8-9 m out, 16 m to walk. */
static void cross_scene(float *pos, float *goal, double jitter)
{
    int a = 0;
    for (int k = 0; k < 4; k++) {
        double c = k == 0 ? 1 : k == 2 ? -1 : 0, s = k == 1 ? 1 : k == 3 ? -1 : 0;
        for (int r = 0; r < 2; r++)
            for (int col = 0; col < 5; col++) {
                double x = -8.0 - r, z = col - 2.0, gx = x + 16;
                double jx = jitter * (2 * crowd_uniform() - 1), jz = jitter * (2 * crowd_uniform() - 1);
                pos[2 * a] = (float)(c * x - s * z + jx);
                pos[2 * a + 1] = (float)(s * x + c * z + jz);
                goal[2 * a] = (float)(c * gx - s * z);
                goal[2 * a + 1] = (float)(s * gx + c * z);
                a++;
            }
    }
}

/* forward_only: a velocity against the preferred one is never chosen.  Agent 0 heads +x;
 * a non-avoiding agent comes at it head-on (1.2 m/s) and static discs 0.6 m on either
 * side block the sidestep: plain ORCA backs away (vx < 0); with forward_only the extra
 * half-plane v . pref >= 0 is kept exactly even though the program is infeasible, so the
 * agent stops where it is (vx = 0 within rounding) instead.  Over random scenes no
 * velocity points against its preferred one (before the contact pass). */
static void test_orca_forward_only(void)
{
    ls_orca_params p = plain_params(2.0f);
    ls_error err = {0};
    float pos[8] = {0, 0, 0.8f, 0, 0, 0.6f, 0, -0.6f}, vel[8] = {1, 0, -1.2f, 0, 0, 0, 0, 0};
    float pref[8] = {1, 0, -1.2f, 0, 0, 0, 0, 0}, rad[4] = {0.25f, 0.25f, 0.25f, 0.25f};
    float vmax[4] = {1.3f, 1.3f, 0, 0}, resp[4] = {1, 0, 1, 1}, out[8], fwd[8];
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, resp, 4, &p, out, &err) == LS_OK);
    CHECK(out[0] < -0.1f); /* plain ORCA: backs away */
    p.forward_only = 1;
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, resp, 4, &p, fwd, &err) == LS_OK);
    CHECK(fwd[0] >= -1e-6f && fwd[0] < 0.2f);
    CHECK(fwd[2] == -1.2f && fwd[3] == 0.0f); /* the non-avoiding agent keeps its way */
    /* random scenes: never against pref */
    enum { N = 60 };
    float P[2 * N], V[2 * N], Q[2 * N], R[N], M[N], O[2 * N];
    int backs = 0;
    for (int trial = 0; trial < 20; trial++) {
        for (int i = 0; i < N; i++) {
            P[2 * i] = (float)(6 * crowd_uniform()); P[2 * i + 1] = (float)(6 * crowd_uniform());
            double a = 6.283185307179586 * crowd_uniform();
            Q[2 * i] = (float)(1.3 * cos(a)); Q[2 * i + 1] = (float)(1.3 * sin(a));
            V[2 * i] = Q[2 * i]; V[2 * i + 1] = Q[2 * i + 1];
            R[i] = 0.25f; M[i] = 1.5f;
        }
        for (int fo = 0; fo < 2; fo++) {
            p.forward_only = fo;
            CHECK(ls_orca_velocities(P, V, Q, R, M, NULL, N, &p, O, &err) == LS_OK);
            for (int i = 0; i < N; i++) {
                double dot = (double)O[2 * i] * Q[2 * i] + (double)O[2 * i + 1] * Q[2 * i + 1];
                if (fo) CHECK(dot >= -1e-5);
                else backs += dot < -1e-3;
            }
        }
    }
    CHECK(backs > 0); /* the scenes are dense enough for plain ORCA to back away */
}

/* forward: a second direction kept by forward_only.  One agent alone wants (-1, -0.2)
 * but keeps forward (0, 1): the nearest velocity with v_z >= 0 and v . pref >= 0 is
 * (-1, 0) (hand-computed); with a forward of (0, 0) only pref's half-plane is kept, so
 * pref is taken.  Over random scenes with random forward directions no velocity points
 * against its forward or its pref (before the contact pass). */
static void test_orca_forward_direction(void)
{
    ls_orca_params p = plain_params(2.0f);
    ls_error err = {0};
    p.forward_only = 1;
    float pos[4] = {0, 0, 10, 10}, vel[4] = {0}, pref[4] = {-1, -0.2f, -1, -0.2f};
    float rad[2] = {0.25f, 0.25f}, vmax[2] = {1.3f, 1.3f}, out[4], fwd[4] = {0, 1, 0, 0};
    p.forward = fwd;
    p.forward_count = 1;
    CHECK(ls_orca_velocities(pos, vel, pref, rad, vmax, NULL, 2, &p, out, &err) == LS_OK);
    CHECK(fabsf(out[0] + 1.0f) < 1e-6f && fabsf(out[1]) < 1e-6f);
    CHECK(out[2] == -1.0f && out[3] == -0.2f);
    enum { N = 60 };
    float P[2 * N], V[2 * N], Q[2 * N], F[2 * N], R[N], M[N], O[2 * N];
    int against = 0;
    for (int trial = 0; trial < 20; trial++) {
        for (int i = 0; i < N; i++) {
            P[2 * i] = (float)(6 * crowd_uniform()); P[2 * i + 1] = (float)(6 * crowd_uniform());
            double a = 6.283185307179586 * crowd_uniform(), b = a + 3.0 * (crowd_uniform() - 0.5);
            Q[2 * i] = (float)(1.3 * cos(a)); Q[2 * i + 1] = (float)(1.3 * sin(a));
            F[2 * i] = (float)cos(b); F[2 * i + 1] = (float)sin(b);
            V[2 * i] = Q[2 * i]; V[2 * i + 1] = Q[2 * i + 1];
            R[i] = 0.25f; M[i] = 1.5f;
        }
        for (int given = 0; given < 2; given++) {
            p.forward = given ? F : NULL;
            p.forward_count = given;
            CHECK(ls_orca_velocities(P, V, Q, R, M, NULL, N, &p, O, &err) == LS_OK);
            for (int i = 0; i < N; i++) {
                double dot = (double)O[2 * i] * F[2 * i] + (double)O[2 * i + 1] * F[2 * i + 1];
                double dot_pref = (double)O[2 * i] * Q[2 * i] + (double)O[2 * i + 1] * Q[2 * i + 1];
                CHECK(dot_pref >= -1e-5);
                if (given) CHECK(dot >= -1e-5);
                else against += dot < -1e-3;
            }
        }
    }
    CHECK(against > 0); /* without it, only pref's direction is kept, not F's */
}

static void test_orca_crossing_crowds(void)
{
    static float pos[2 * 200], goal[2 * 200];
    const double jitters[2] = {0.0, 0.1};
    crowd_seed(2);
    for (int v = 0; v < 2; v++) {
        ls_orca_params p = ls_orca_default_params();
        sim_result r;
        int n = corridor_scene(pos, goal, jitters[v]);
        CHECK(n == 50 + 122);
        CHECK(simulate(n, 50, pos, goal, 0.25f, 1.3f, 500, 1e-3, &p, &r) == LS_OK);
        printf("  corridor 2 x 25 (jitter %.1f): min distance %.3f m, arrival <= %.2f x free time, |z| <= %.2f\n",
               jitters[v], r.min_dist, r.worst_arrival, r.max_abs_z);
        CHECK(r.min_dist >= 0.45);
        CHECK(r.max_goal_err < 0.05); /* every agent reached its goal */
        /* ORCA plans no routes: an agent that fell behind its row may have to squeeze past
         * the ones already standing on their goals (up to ~3x its free time measured) */
        CHECK(r.worst_arrival < 3.5);
        CHECK(r.max_abs_z < 3.0 - 0.25 + 0.05); /* inside the walls */

        cross_scene(pos, goal, jitters[v]);
        CHECK(simulate(40, 40, pos, goal, 0.25f, 1.3f, 500, 1e-3, &p, &r) == LS_OK);
        printf("  crossing 4 x 10 (jitter %.1f): min distance %.3f m, arrival <= %.2f x free time\n", jitters[v],
               r.min_dist, r.worst_arrival);
        CHECK(r.min_dist >= 0.45);
        CHECK(r.max_goal_err < 0.05);
        CHECK(r.worst_arrival < 3.5);
        if (v == 0) { /* for the record: plain ORCA (RVO2) lets discs overlap here */
            ls_orca_params plain = plain_params(2.0f);
            cross_scene(pos, goal, 0.0);
            CHECK(simulate(40, 40, pos, goal, 0.25f, 1.3f, 500, 1e-3, &plain, &r) == LS_OK);
            printf("  crossing 4 x 10, plain ORCA: min distance %.3f m, arrival <= %.2f x free time\n", r.min_dist,
                   r.worst_arrival);
        }
    }
}

void tests_crowd(void)
{
    LS_TEST(test_orca_defaults);
    LS_TEST(test_orca_lone_agent_keeps_pref_or_clips_it);
    LS_TEST(test_orca_head_on_hand_computed);
    LS_TEST(test_orca_head_on_simulation_never_overlaps);
    LS_TEST(test_orca_static_agent_takes_no_share);
    LS_TEST(test_orca_overlapping_agents_pushed_apart);
    LS_TEST(test_orca_grid_equals_all_pairs);
    LS_TEST(test_orca_bad_input);
    LS_TEST(test_orca_forward_only);
    LS_TEST(test_orca_forward_direction);
    LS_TEST(test_orca_crossing_crowds);
}
