/* gcs.footprint.served_matrix and gcs.route._transits_clear in C.
 *
 * served_matrix: which GUs each HP's stations serve (slant distance within d_jm).
 *
 * out[p, m] = 1 when some station s of HP p has (x - ux)^2 + (y - uy)^2 + (z - up)^2 <= d2max, the
 * same sums in the same order as the numpy expression (no FMA contraction: -ffp-contract=off), so
 * the same answers bit for bit; a NaN station serves nobody (the comparison is false).
 */
#include <math.h>
#include <stdint.h>

int gcs_served_matrix(int64_t n_hp, int64_t n_st, int64_t n_gu, const double *st, const double *ux,
                      const double *uy, const double *up, double d2max, uint8_t *out) {
    for (int64_t p = 0; p < n_hp; p++) {
        const double *hp = st + p * n_st * 3;
        uint8_t *row = out + p * n_gu;
        for (int64_t m = 0; m < n_gu; m++) {
            uint8_t hit = 0;
            for (int64_t s = 0; s < n_st && !hit; s++) {
                const double *c = hp + s * 3;
                double dx = c[0] - ux[m], dy = c[1] - uy[m], dz = c[2] - up[m];
                double d2 = dx * dx + dy * dy;
                d2 = d2 + dz * dz;
                hit = d2 <= d2max;
            }
            row[m] = hit;
        }
    }
    return 0;
}

/* gcs.route._transits_clear in C: for each of m cuts (their tracks' first and last points), whether every
 * lower UAV's transits (its spot to the first point shifted by its slot, the last point back) keep
 * need - 1e-5 m from every higher UAV's spot; the same operations in the same order as the numpy code. */
int gcs_transits_clear(int64_t m, int64_t n, const double *firsts, const double *lasts, const double *spots,
                       const double *slots, const double *up, double need, uint8_t *ok) {
    double lim = need - 1e-5;
    for (int64_t c = 0; c < m; c++) {
        double fx = firsts[2 * c], fy = firsts[2 * c + 1], lx = lasts[2 * c], ly = lasts[2 * c + 1];
        uint8_t keep = 1;
        for (int64_t k = 0; k < 2 * n && keep; k++) {
            int64_t u = k % n;
            double px, py, dx, dy;
            if (k < n) {
                px = spots[2 * u]; py = spots[2 * u + 1];
                dx = (fx + slots[2 * u]) - spots[2 * u]; dy = (fy + slots[2 * u + 1]) - spots[2 * u + 1];
            } else {
                px = lx + slots[2 * u]; py = ly + slots[2 * u + 1];
                dx = (spots[2 * u] - lx) - slots[2 * u]; dy = (spots[2 * u + 1] - ly) - slots[2 * u + 1];
            }
            double dd = dx * dx + dy * dy;
            double den = dd >= 1e-12 ? dd : 1e-12;
            for (int64_t j = 0; j < n; j++) {
                if (!(up[j] > up[u] + 1e-9)) continue;
                double rx = spots[2 * j] - px, ry = spots[2 * j + 1] - py;
                double t = (rx * dx + ry * dy) / den;
                t = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
                double gx = rx - t * dx, gy = ry - t * dy;
                if (hypot(gx, gy) < lim) { keep = 0; break; }
            }
        }
        ok[c] = keep;
    }
    return 0;
}
