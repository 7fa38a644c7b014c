/* gcs.footprint.served_matrix in C: which GUs each HP's stations serve (slant distance within d_jm).
 *
 * out[p, m] = 1 when some station s of HP p has (x - ux)^2 + (y - uy)^2 + (z - up)^2 <= d2max, the
 * same sums in the same order as the numpy expression (no FMA contraction: -ffp-contract=off), so
 * the same answers bit for bit; a NaN station serves nobody (the comparison is false).
 */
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
