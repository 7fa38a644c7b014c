/* QLUTP*'s kernels in C99: a line-by-line port of gcs/trajectory/_dyna.py (read its docstrings).
 *
 * Loaded with ctypes by gcs/trajectory/_native.py, which compiles it on first use.  The results
 * are bit-identical to the numba kernels: same operation order, no fast-math, no contraction of
 * a*b+c into an FMA (built with -fno-fast-math -ffp-contract=off), pow/sqrt/rint from libm, and
 * numba's own Mersenne Twister (numba/_random.c; np.random.seed, random() and randint(0, n) as
 * numba's numpy-compatible implementations draw them).
 *
 * Conventions: states and indices are int64_t; numpy bool arrays are uint8_t (0/1); the
 * tuple p of _dyna.py is passed as (goal, nx, ny, nz, pot) and (gamma, step_r, goal_r, coll_r).
 */

#include <math.h>
#include <stdint.h>
#include <stdlib.h>

#define LINE_SCALE ((int64_t)1 << 20)
#define ABI_VERSION 1

/* ---- numba's Mersenne Twister (MT19937), numba/_random.c and cpython/randomimpl.py ---- */

#define MT_N 624
#define MT_M 397
#define MT_MATRIX_A 0x9908b0dfU
#define MT_UPPER_MASK 0x80000000U
#define MT_LOWER_MASK 0x7fffffffU

typedef struct {
    int index;
    uint32_t mt[MT_N];
} rnd_t;

static void rnd_init(rnd_t *st, uint32_t seed)
{
    uint32_t pos;
    for (pos = 0; pos < MT_N; pos++) {
        st->mt[pos] = seed;
        seed = (uint32_t)(1812433253U * (seed ^ (seed >> 30)) + pos + 1);
    }
    st->index = MT_N;
}

static void rnd_shuffle(rnd_t *st)
{
    int i;
    uint32_t y;
    for (i = 0; i < MT_N - MT_M; i++) {
        y = (st->mt[i] & MT_UPPER_MASK) | (st->mt[i + 1] & MT_LOWER_MASK);
        st->mt[i] = st->mt[i + MT_M] ^ (y >> 1) ^ ((uint32_t)(-(int32_t)(y & 1)) & MT_MATRIX_A);
    }
    for (; i < MT_N - 1; i++) {
        y = (st->mt[i] & MT_UPPER_MASK) | (st->mt[i + 1] & MT_LOWER_MASK);
        st->mt[i] = st->mt[i + (MT_M - MT_N)] ^ (y >> 1) ^ ((uint32_t)(-(int32_t)(y & 1)) & MT_MATRIX_A);
    }
    y = (st->mt[MT_N - 1] & MT_UPPER_MASK) | (st->mt[0] & MT_LOWER_MASK);
    st->mt[MT_N - 1] = st->mt[MT_M - 1] ^ (y >> 1) ^ ((uint32_t)(-(int32_t)(y & 1)) & MT_MATRIX_A);
}

static uint32_t rnd_next32(rnd_t *st)
{
    uint32_t y;
    if (st->index >= MT_N) {
        rnd_shuffle(st);
        st->index = 0;
    }
    y = st->mt[st->index++];
    y ^= y >> 11;
    y ^= (y << 7) & 0x9d2c5680U;
    y ^= (y << 15) & 0xefc60000U;
    y ^= y >> 18;
    return y;
}

/* np.random.random(): get_next_double */
static double rnd_double(rnd_t *st)
{
    uint32_t a = rnd_next32(st) >> 5;
    uint32_t b = rnd_next32(st) >> 6;
    return ((double)b + (double)a * 67108864.0) / 9007199254740992.0;
}

/* np.random.randint(0, n) for 1 <= n <= 2^32: the low nbits of a draw, rejected while >= n */
static int64_t rnd_randint(rnd_t *st, int64_t n)
{
    uint64_t m = (uint64_t)(n - 1);
    int nbits = 0;
    uint32_t mask;
    int64_t r;
    if (n == 1)
        return 0;
    while (m) {
        nbits++;
        m >>= 1;
    }
    mask = 0xffffffffU >> (32 - nbits);
    do {
        r = (int64_t)(rnd_next32(st) & mask);
    } while (r >= n);
    return r;
}

/* ---- the grid, the environment, the optimistic values ---- */

typedef struct {
    int64_t goal, nx, ny, nz, pot;
    double gamma, step_r, goal_r, coll_r;
    int64_t na;
} params_t;

static int64_t nbr(int64_t s, int64_t a, int64_t nx, int64_t ny, int64_t nz)
{
    int64_t i = s / (ny * nz), j = (s / nz) % ny, k = s % nz;
    if (a == 0)
        return i + 1 < nx ? s + ny * nz : -1;
    if (a == 1)
        return i > 0 ? s - ny * nz : -1;
    if (a == 2)
        return j + 1 < ny ? s + nz : -1;
    if (a == 3)
        return j > 0 ? s - nz : -1;
    if (a == 4)
        return k + 1 < nz ? s + 1 : -1;
    return k > 0 ? s - 1 : -1;
}

static int64_t env_step(const uint8_t *blocked, int64_t s, int64_t a, int64_t nx, int64_t ny, int64_t nz)
{
    int64_t t = nbr(s, a, nx, ny, nz);
    if (t < 0 || blocked[t])
        return -1;
    return t;
}

static int64_t iabs(int64_t x) { return x < 0 ? -x : x; }
static double fmax_py(double a, double b) { return b > a ? b : a; }   /* Python's max(a, b) */
static double fmin_py(double a, double b) { return b < a ? b : a; }   /* Python's min(a, b) */

static double phi(int64_t s, const params_t *p)
{
    int64_t i, j, k, gi, gj, gk;
    double h, g_pow, run;
    if (p->pot == 0 || s == p->goal)
        return 0.0;
    i = s / (p->ny * p->nz), j = (s / p->nz) % p->ny, k = s % p->nz;
    gi = p->goal / (p->ny * p->nz), gj = (p->goal / p->nz) % p->ny, gk = p->goal % p->nz;
    if (p->pot == 1)
        h = (double)(iabs(i - gi) + iabs(j - gj) + iabs(k - gk));
    else
        h = sqrt((double)((i - gi) * (i - gi) + (j - gj) * (j - gj) + (k - gk) * (k - gk)));
    g_pow = pow(p->gamma, fmax_py(h - 1.0, 0.0));
    if (p->gamma < 1.0)
        run = p->step_r * (1.0 - g_pow) / (1.0 - p->gamma);
    else
        run = p->step_r * fmax_py(h - 1.0, 0.0);
    return run + p->goal_r * g_pow;
}

static void ensure(double *q, uint8_t *qinit, int64_t s, const params_t *p)
{
    int64_t a, t;
    double *row = q + s * p->na;
    if (qinit[s])
        return;
    qinit[s] = 1;
    for (a = 0; a < p->na; a++) {
        if (p->pot == 0) {
            row[a] = 0.0;
            continue;
        }
        t = nbr(s, a, p->nx, p->ny, p->nz);
        if (t < 0)
            row[a] = p->coll_r + p->gamma * phi(s, p);
        else if (t == p->goal)
            row[a] = p->goal_r;
        else
            row[a] = p->step_r + p->gamma * phi(t, p);
    }
}

static int64_t tie_key(int64_t t, int64_t start, int64_t goal, int64_t ny, int64_t nz)
{
    int64_t i = t / (ny * nz), j = (t / nz) % ny, k = t % nz;
    int64_t ai = start / (ny * nz), aj = (start / nz) % ny, ak = start % nz;
    int64_t bi = goal / (ny * nz), bj = (goal / nz) % ny, bk = goal % nz;
    double abx = (double)(bi - ai), aby = (double)(bj - aj), abz = (double)(bk - ak);
    double cx = (double)(i - ai), cy = (double)(j - aj), cz = (double)(k - ak);
    double u, dx, dy, dz, line, near;
    u = (cx * abx + cy * aby + cz * abz) / fmax_py(abx * abx + aby * aby + abz * abz, 1e-12);
    u = fmin_py(fmax_py(u, 0.0), 1.0);
    dx = cx - u * abx;
    dy = cy - u * aby;
    dz = cz - u * abz;
    line = sqrt(dx * dx + dy * dy + dz * dz);
    near = fmin_py(rint(line * 1000.0), (double)(LINE_SCALE - 1));
    return (iabs(i - bi) + iabs(j - bj) + iabs(k - bk)) * LINE_SCALE + (int64_t)near;
}

static double v_of(double *q, uint8_t *qinit, int64_t s, const params_t *p)
{
    int64_t b;
    const double *row;
    double m;
    ensure(q, qinit, s, p);
    row = q + s * p->na;
    m = row[0];
    for (b = 1; b < p->na; b++)
        if (row[b] > m)
            m = row[b];
    return m;
}

static double model_target(double *q, uint8_t *qinit, const uint8_t *known_blocked, int64_t s, int64_t a,
                           const params_t *p)
{
    int64_t t = nbr(s, a, p->nx, p->ny, p->nz);
    if (t < 0 || known_blocked[t])
        return p->coll_r + p->gamma * v_of(q, qinit, s, p);
    if (t == p->goal)
        return p->goal_r;
    return p->step_r + p->gamma * v_of(q, qinit, t, p);
}

static int64_t choose(double *q, uint8_t *qinit, int64_t s, int64_t start, const params_t *p, double tol,
                      int heuristic_ties, int randomise, rnd_t *rnd)
{
    double m = v_of(q, qinit, s, p);
    const double *row = q + s * p->na;
    int64_t best_h = (int64_t)1 << 62, n_tied = 0, chosen = 0, a, h, t;
    for (a = 0; a < p->na; a++) {
        if (row[a] >= m - tol) {
            h = 0;
            if (heuristic_ties) {
                t = nbr(s, a, p->nx, p->ny, p->nz);
                h = t >= 0 ? tie_key(t, start, p->goal, p->ny, p->nz)
                           : tie_key(s, start, p->goal, p->ny, p->nz) + 1;
            }
            if (h < best_h) {
                best_h = h;
                n_tied = 1;
                chosen = a;
            } else if (h == best_h) {
                n_tied += 1;
                if (randomise && rnd_double(rnd) * (double)n_tied < 1.0)
                    chosen = a;
            }
        }
    }
    return chosen;
}

/* ---- the indexed max-heap of prioritised sweeping ---- */

typedef struct {
    int64_t *heap, *hpos;
    double *hprio;
    int64_t size;
} queue_t;

static void heap_swap(queue_t *h, int64_t x, int64_t y)
{
    int64_t s = h->heap[x];
    double pr = h->hprio[x];
    h->heap[x] = h->heap[y];
    h->heap[y] = s;
    h->hprio[x] = h->hprio[y];
    h->hprio[y] = pr;
    h->hpos[h->heap[x]] = x;
    h->hpos[h->heap[y]] = y;
}

static void heap_push(queue_t *h, int64_t s, double prio)
{
    int64_t i = h->hpos[s], par;
    if (i >= 0) {
        if (prio <= h->hprio[i])
            return;
        h->hprio[i] = prio;
    } else {
        i = h->size++;
        h->heap[i] = s;
        h->hprio[i] = prio;
        h->hpos[s] = i;
    }
    while (i > 0) {
        par = (i - 1) / 2;
        if (h->hprio[par] >= h->hprio[i])
            break;
        heap_swap(h, par, i);
        i = par;
    }
}

static int64_t heap_pop(queue_t *h)
{
    int64_t s = h->heap[0], i, left, right, m;
    h->hpos[s] = -1;
    h->size -= 1;
    if (h->size > 0) {
        h->heap[0] = h->heap[h->size];
        h->hprio[0] = h->hprio[h->size];
        h->hpos[h->heap[0]] = 0;
        i = 0;
        for (;;) {
            left = 2 * i + 1, right = 2 * i + 2, m = i;
            if (left < h->size && h->hprio[left] > h->hprio[m])
                m = left;
            if (right < h->size && h->hprio[right] > h->hprio[m])
                m = right;
            if (m == i)
                break;
            heap_swap(h, m, i);
            i = m;
        }
    }
    return s;
}

static void push_around(const uint8_t *known_blocked, int64_t u, double prio, double theta, const params_t *p,
                        queue_t *h)
{
    int64_t b, v;
    if (prio > theta) {
        for (b = 0; b < 6; b++) {
            v = nbr(u, b, p->nx, p->ny, p->nz);
            if (v >= 0 && v != p->goal && !known_blocked[v])
                heap_push(h, v, prio);
        }
    }
}

static int64_t sweep(double *q, uint8_t *qinit, const uint8_t *known_blocked, const params_t *p, double theta,
                     int64_t budget, queue_t *h)
{
    int64_t done = 0, u, b;
    double old;
    while (h->size > 0 && done < budget) {
        u = heap_pop(h);
        old = v_of(q, qinit, u, p);
        for (b = 0; b < p->na; b++)
            q[u * p->na + b] = model_target(q, qinit, known_blocked, u, b, p);
        done += p->na;
        push_around(known_blocked, u, fabs(v_of(q, qinit, u, p) - old), theta, p, h);
    }
    return done;
}

/* ---- the exported kernels ---- */

int64_t gcs_dyna_abi(void) { return ABI_VERSION; }

int64_t gcs_dyna_line_scale(void) { return LINE_SCALE; }

/* train_dyna of _dyna.py; returns the number of Q updates, or -1 if out of memory. */
int64_t gcs_train_dyna(double *q, int64_t na, uint8_t *qinit, const uint8_t *blocked, int64_t goal, int64_t nx,
                       int64_t ny, int64_t nz, int64_t pot, double gamma, double step_r, double goal_r,
                       double coll_r, int64_t start, double alpha, const double *eps, const int64_t *seeds,
                       int64_t ep0, int64_t ep1, int64_t max_steps, double tol, int64_t heuristic_ties,
                       int64_t budget, double theta, uint8_t *known_blocked, uint8_t *seen, int64_t *heap,
                       int64_t *hpos, double *hprio, int64_t *hsize, int32_t *buf_s, int64_t *steps_out)
{
    params_t p;
    queue_t h;
    rnd_t *rnd;
    int64_t updates = 0, ep, s, n, a, t, c;
    double e, target, old;
    int ties = heuristic_ties != 0;

    rnd = (rnd_t *)malloc(sizeof(rnd_t));
    if (rnd == NULL)
        return -1;
    p.goal = goal, p.nx = nx, p.ny = ny, p.nz = nz, p.pot = pot, p.na = na;
    p.gamma = gamma, p.step_r = step_r, p.goal_r = goal_r, p.coll_r = coll_r;
    h.heap = heap, h.hpos = hpos, h.hprio = hprio, h.size = hsize[0];
    for (ep = ep0; ep < ep1; ep++) {
        rnd_init(rnd, (uint32_t)seeds[ep]);
        e = eps[ep];
        s = start;
        seen[s] = 1;
        n = 0;
        while (n < max_steps) {
            if (e > 0.0 && rnd_double(rnd) < e)
                a = rnd_randint(rnd, na);
            else
                a = choose(q, qinit, s, start, &p, tol, ties, !ties, rnd);
            buf_s[n] = (int32_t)s;
            n += 1;
            t = env_step(blocked, s, a, nx, ny, nz);
            if (t < 0) {                                   /* a collision: the agent stays and learns */
                c = nbr(s, a, nx, ny, nz);
                if (c >= 0 && !known_blocked[c]) {
                    known_blocked[c] = 1;
                    push_around(known_blocked, c, 1e300, theta, &p, &h);
                }
                target = coll_r + gamma * v_of(q, qinit, s, &p);
                t = s;
            } else {
                seen[t] = 1;
                target = t == goal ? goal_r : step_r + gamma * v_of(q, qinit, t, &p);
            }
            old = v_of(q, qinit, s, &p);
            q[s * na + a] += alpha * (target - q[s * na + a]);
            updates += 1;
            push_around(known_blocked, s, fabs(v_of(q, qinit, s, &p) - old), theta, &p, &h);
            if (budget > 0)
                updates += sweep(q, qinit, known_blocked, &p, theta, budget, &h);
            s = t;
            if (s == goal)
                break;
        }
        steps_out[ep] = n;
    }
    hsize[0] = h.size;
    free(rnd);
    return updates;
}

/* rollout_dyna of _dyna.py: returns n_states_written * 4 + reached * 2 + collided, or -1 if out of memory. */
int64_t gcs_rollout_dyna(double *q, int64_t na, uint8_t *qinit, const uint8_t *blocked, int64_t n_states,
                         int64_t goal, int64_t nx, int64_t ny, int64_t nz, int64_t pot, double gamma, double step_r,
                         double goal_r, double coll_r, int64_t start, double tol, int64_t heuristic_ties,
                         int64_t cap, int64_t *path_out)
{
    params_t p;
    uint8_t *visited;
    int64_t s = start, n = 1, a, t, ret;

    visited = (uint8_t *)calloc((size_t)(n_states > 0 ? n_states : 1), 1);
    if (visited == NULL)
        return -1;
    p.goal = goal, p.nx = nx, p.ny = ny, p.nz = nz, p.pot = pot, p.na = na;
    p.gamma = gamma, p.step_r = step_r, p.goal_r = goal_r, p.coll_r = coll_r;
    path_out[0] = s;
    visited[s] = 1;
    ret = -2;
    while (n <= cap) {
        if (s == goal) {
            ret = n * 4 + 2;
            break;
        }
        a = choose(q, qinit, s, start, &p, tol, heuristic_ties != 0, 0, NULL);
        t = env_step(blocked, s, a, nx, ny, nz);
        if (t < 0) {
            ret = n * 4 + 1;
            break;
        }
        if (visited[t]) {
            ret = n * 4;
            break;
        }
        visited[t] = 1;
        path_out[n] = t;
        n += 1;
        s = t;
    }
    if (ret == -2)
        ret = n * 4 + (s == goal ? 2 : 0);
    free(visited);
    return ret;
}

/* bfs_steps of _dyna.py: the 6-connected distance source -> target on the free cubes, -1 if unreachable,
 * -2 if out of memory. */
int64_t gcs_bfs_steps(const uint8_t *blocked, int64_t n_states, int64_t nx, int64_t ny, int64_t nz,
                      int64_t source, int64_t target)
{
    int64_t *dist, *queue, head = 0, tail = 1, s, a, t, i, ret = -1;
    size_t n = (size_t)(n_states > 0 ? n_states : 1);

    dist = (int64_t *)malloc(n * sizeof(int64_t));
    queue = (int64_t *)malloc(n * sizeof(int64_t));
    if (dist == NULL || queue == NULL) {
        free(dist);
        free(queue);
        return -2;
    }
    for (i = 0; i < n_states; i++)
        dist[i] = -1;
    dist[source] = 0;
    queue[0] = source;
    while (head < tail) {
        s = queue[head++];
        if (s == target) {
            ret = dist[s];
            break;
        }
        for (a = 0; a < 6; a++) {
            t = env_step(blocked, s, a, nx, ny, nz);
            if (t >= 0 && dist[t] < 0) {
                dist[t] = dist[s] + 1;
                queue[tail++] = t;
            }
        }
    }
    free(dist);
    free(queue);
    return ret;
}
