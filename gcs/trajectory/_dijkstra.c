/* Dijkstra's shortest paths on a CSR graph (gcs.graph), for one source at a time.
 *
 * The semantics of scipy.sparse.csgraph.dijkstra (limit = inf, min_only = False): every stored
 * entry is an edge of its weight; a node's distance is fixed when it leaves the queue; a
 * predecessor is set on the first strictly shorter distance, so the distances are the same
 * bit for bit (each is the minimum of dist[u] + w over the nodes u fixed before it) and the
 * predecessors too unless two neighbours reach a node at exactly the same distance from
 * exactly the same distance.  Undirected: each node's row of the CSR, then its row of the
 * transpose (csrT_*), as SciPy scans them.  The queue is a binary heap ordered by (distance,
 * node), with decrease-key.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>

typedef struct { double *key; int32_t *heap; int32_t *pos; int32_t size; } Heap;

static int lt(const Heap *h, int32_t a, int32_t b) {
    return h->key[a] < h->key[b] || (h->key[a] == h->key[b] && a < b);
}

static void sift_up(Heap *h, int32_t i) {
    int32_t v = h->heap[i];
    while (i > 0) {
        int32_t p = (i - 1) / 2;
        if (!lt(h, v, h->heap[p])) break;
        h->heap[i] = h->heap[p];
        h->pos[h->heap[i]] = i;
        i = p;
    }
    h->heap[i] = v;
    h->pos[v] = i;
}

static void sift_down(Heap *h, int32_t i) {
    int32_t v = h->heap[i];
    for (;;) {
        int32_t c = 2 * i + 1;
        if (c >= h->size) break;
        if (c + 1 < h->size && lt(h, h->heap[c + 1], h->heap[c])) c++;
        if (!lt(h, h->heap[c], v)) break;
        h->heap[i] = h->heap[c];
        h->pos[h->heap[i]] = i;
        i = c;
    }
    h->heap[i] = v;
    h->pos[v] = i;
}

static void relax(Heap *h, const int8_t *done, int32_t u, const double *w, const int32_t *idx, const int32_t *ptr,
                  int32_t *pred) {
    double du = h->key[u];
    for (int32_t e = ptr[u]; e < ptr[u + 1]; e++) {
        int32_t v = idx[e];
        if (done[v]) continue;
        double nv = du + w[e];
        if (h->pos[v] == -1) {                      /* not yet queued */
            h->key[v] = nv;
            h->heap[h->size] = v;
            h->pos[v] = h->size++;
            sift_up(h, h->pos[v]);
            if (pred) pred[v] = u;
        } else if (h->key[v] > nv) {
            h->key[v] = nv;
            sift_up(h, h->pos[v]);
            if (pred) pred[v] = u;
        }
    }
}

/* dist (n_src, n) and pred (n_src, n) or NULL; returns 0, or -1 when out of memory. */
int gcs_dijkstra(int32_t n, const int32_t *indptr, const int32_t *indices, const double *data,
                 const int32_t *t_indptr, const int32_t *t_indices, const double *t_data,
                 int32_t n_src, const int32_t *sources, double *dist, int32_t *pred) {
    Heap h;
    int8_t *done = malloc((size_t)n);
    h.key = malloc(sizeof(double) * (size_t)n);
    h.heap = malloc(sizeof(int32_t) * (size_t)n);
    h.pos = malloc(sizeof(int32_t) * (size_t)n);
    if (!done || !h.key || !h.heap || !h.pos) { free(done); free(h.key); free(h.heap); free(h.pos); return -1; }
    for (int32_t s = 0; s < n_src; s++) {
        double *d = dist + (size_t)s * n;
        int32_t *p = pred ? pred + (size_t)s * n : NULL;
        for (int32_t v = 0; v < n; v++) { done[v] = 0; h.pos[v] = -1; d[v] = INFINITY; if (p) p[v] = -9999; }
        h.size = 0;
        int32_t src = sources[s];
        h.key[src] = 0.0;
        h.heap[h.size] = src;
        h.pos[src] = h.size++;
        while (h.size > 0) {
            int32_t u = h.heap[0];
            h.size--;
            if (h.size > 0) { h.heap[0] = h.heap[h.size]; h.pos[h.heap[0]] = 0; sift_down(&h, 0); }
            h.pos[u] = -2;
            done[u] = 1;
            relax(&h, done, u, data, indices, indptr, p);
            if (t_indptr) relax(&h, done, u, t_data, t_indices, t_indptr, p);
            d[u] = h.key[u];
        }
    }
    free(done); free(h.key); free(h.heap); free(h.pos);
    return 0;
}
