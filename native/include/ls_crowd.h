/* ls_crowd.h - reciprocal collision avoidance for crowds: ORCA (Optimal
 * Reciprocal Collision Avoidance, van den Berg, Guy, Lin and Manocha 2011, as
 * in the RVO2 library) for disc-shaped agents on the ground plane.
 *
 * Agents are discs on the ground plane (x, z) in metres.  All arrays are flat
 * float32, C order:
 *   pos, vel, pref, out_vel   [n, 2]   (x, z) per agent: position, current
 *                                      velocity, preferred velocity, result
 *   radius, max_speed         [n]
 *   responsibility            [n] or NULL (all 1)
 *
 * One call computes one step for all agents (the caller integrates
 * pos += out_vel * dt and passes out_vel back as vel next step):
 *
 * 1. ORCA.  For each agent, the ORCA half-planes of its neighbours (the
 *    max_neighbors nearest agents closer than neighbor_dist, nearest first) are
 *    built for the time horizon, and 2D linear programming finds the velocity
 *    closest to its preferred velocity within its max speed that satisfies them
 *    all (linearProgram1/2).  Where they cannot all be met (dense crowds) the
 *    velocity that least violates the most violated one is taken
 *    (linearProgram3).  Overlapping agents get a half-plane that separates them
 *    within one dt (RVO2's collision case).
 * 2. Dense pass (dense_pass = 1).  An agent whose program was infeasible
 *    ("stuck") cannot do its share of the avoidance; each other agent with a
 *    stuck neighbour plans again, avoiding that neighbour's chosen (step 1)
 *    velocity fully instead of half of its current one.
 * 3. Contact pass (contact_iterations > 0).  Where two discs would still
 *    overlap at the end of the step (pos + velocity * dt), both end points are
 *    moved apart along the line between them, each by its share, in that many
 *    Gauss-Seidel sweeps over the pairs in index order, every velocity staying
 *    within its max speed.  Measured with discs of radius 0.25: in the tests'
 *    4 x 10 crossing plain ORCA lets two discs overlap by 0.08-0.11 m, with both
 *    passes by at most 0.025 m; in a 4 x 250 crossing 0.19 m against 0.045 m
 *    (native/tests/test_crowd.c, tests/test_avoidance.py, bench/RESULTS.md).
 * ORCA plans no routes: an agent heading exactly at the centre of one standing
 * still slows down and stops in front of it (perfect symmetry, as in RVO2); a
 * random offset of about 1 mm/s in the preferred velocities breaks such ties.
 * dense_pass = 0 and contact_iterations = 0 give plain ORCA as in RVO2.
 *
 * Walking forward (forward_only = 1).  Each agent with a preferred velocity gets
 * one more half-plane, v . pref >= 0, kept exactly even where the others cannot
 * all be met (as RVO2 keeps its obstacle lines): it may slow down, stop or side-
 * step, but never back away from where it is going.  Discs pushed backwards make
 * tracks that a walk cannot follow (people waiting for others stop; they do not
 * walk backwards).  The contact pass may still move it back by a few cm.
 * Where the caller gives `forward` (more directions per agent, for example its
 * route's tangent or the way it has been walking), v . forward >= 0 is kept for
 * each as well: a disc pushed off its route comes back to it without walking
 * back along it, and turns no sharper than a right angle on the spot.  These
 * half-planes all pass through v = 0, so standing still always meets them.
 *
 * Sharing the avoidance: agent i takes the share w_i / (w_i + w_j) of the
 * velocity change that resolves its conflict with neighbour j (and of a contact
 * push), where w is the agent's responsibility (default 1: the classic half and
 * half), and w = 0 for an agent with max_speed 0, which cannot move.  So:
 *   - max_speed 0: a static agent (a post, a wall of discs, a standing
 *     character); its new velocity is (0, 0) and every neighbour takes the full
 *     velocity obstacle;
 *   - responsibility 0: the agent does not avoid (its new velocity is its
 *     preferred velocity clipped to max_speed), and its neighbours avoid it
 *     fully (a scripted character whose `vel` is its real motion).
 * A neighbour's current velocity `vel` is used as given (pass 0 for agents that
 * stand still).
 *
 * Neighbours are found through a uniform grid with cells of neighbor_dist,
 * hashed, so the cost is linear in n for a bounded density and independent of
 * the scene's extent.  The result does not depend on the search method: it is
 * bit for bit the same as the all-pairs search (LS_ORCA_ALL_PAIRS, kept as the
 * reference), since neighbours are ordered by (distance, index) and contact
 * pairs by index.
 *
 * Memory: each call allocates its workspace in ONE allocation (about
 * 45 * n + 80 * min(max_neighbors, n) bytes) and frees it before returning;
 * there is no global state, so concurrent calls on different buffers are safe.
 * out_vel must not overlap any input array. */
#ifndef LS_CROWD_H
#define LS_CROWD_H
#include "ls_common.h"

#ifdef __cplusplus
extern "C" {
#endif

enum ls_orca_search {
    LS_ORCA_GRID = 0,     /* hashed uniform grid, linear in n (default) */
    LS_ORCA_ALL_PAIRS = 1 /* every pair, O(n^2): the reference for tests */
};

#define LS_ORCA_MAX_CONTACT_ITERATIONS 1000
#define LS_ORCA_MAX_FORWARD 4

typedef struct ls_orca_params {
    float time_horizon;     /* s, > 0: conflicts sooner than this are avoided */
    float neighbor_dist;    /* m, > 0: neighbours closer than this are considered */
    int max_neighbors;      /* >= 1: at most this many (the nearest) per agent */
    float dt;               /* s, > 0: the simulation step (overlap resolution, contact pass) */
    int search;             /* enum ls_orca_search */
    int dense_pass;         /* 0 or 1: step 2 above */
    int contact_iterations; /* 0..LS_ORCA_MAX_CONTACT_ITERATIONS: sweeps of step 3 (0: none) */
    int forward_only;       /* 0 or 1: no velocity against the preferred one (see above) */
    const float *forward;   /* [n, forward_count, 2] or NULL: with forward_only, also
                             * v . forward >= 0 for each of an agent's directions that is
                             * not (0, 0) */
    int forward_count;      /* 0..LS_ORCA_MAX_FORWARD: directions per agent in forward */
} ls_orca_params;

/* Default parameters for walking people (radius ~0.25 m, ~1.3 m/s):
 * time_horizon 2 s, neighbor_dist 5 m, max_neighbors 10, dt 0.1 s, grid,
 * dense pass on, 4 contact iterations, forward_only off, no forward directions. */
ls_orca_params ls_orca_default_params(void);

/* New velocities (out_vel, [n, 2]) for every agent.  Returns LS_OK, or
 * LS_ERR_VALUE for bad input (n < 0, a NULL array, a non-finite value,
 * radius <= 0, max_speed < 0, responsibility < 0, bad params, out_vel
 * overlapping an input; the message names the agent index and the field),
 * LS_ERR_NOMEM, or LS_ERR_NUMERIC if a velocity came out non-finite.  On error
 * out_vel is left unspecified.  Arrays may be NULL when n == 0. */
int ls_orca_velocities(const float *pos, const float *vel, const float *pref, const float *radius,
                       const float *max_speed, const float *responsibility, int n,
                       const ls_orca_params *p, float *out_vel, ls_error *err);

#ifdef __cplusplus
}
#endif
#endif /* LS_CROWD_H */
