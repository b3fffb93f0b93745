/* optarm: time-optimal path parameterization by reachability analysis (TOPP-RA).
 *
 * The path is sampled on grid points s_0 < ... < s_n; x_i = sdot_i^2 and u_i = sddot on
 * [s_i, s_{i+1}], so x_{i+1} = x_i + 2 ds_i u_i. At each grid point the constraints are rows
 * alpha u + beta x <= gamma (rows with gamma = +inf are ignored) and 0 <= x <= xmax.
 * The backward pass computes the controllable sets [lo_i, hi_i] (lo_n = hi_n = 0: the path
 * ends at rest); each is a two-variable LP, solved exactly by eliminating u (Fourier-Motzkin:
 * every pair of an upper and a lower bound on u gives one bound on x). The forward pass starts
 * at rest and takes the largest u that stays in the next controllable set.
 *
 * Only the C standard library and libm; no global state.
 * Returns 0, or 1 when some controllable set is empty (*where: its index), or -1 on bad sizes.
 */
#include <math.h>

static int topp_interval(int m, const double *a, const double *b, const double *c,
                         double xmax, double ds, double next_lo, double next_hi,
                         double *lo_out, double *hi_out) {
  double lo = 0.0, hi = xmax;
  /* The rows of the next set: 2 ds u + x <= next_hi, -2 ds u - x <= -next_lo. */
  double ea[2] = {2.0 * ds, -2.0 * ds}, eb[2] = {1.0, -1.0}, ec[2] = {next_hi, -next_lo};
  int total = m + 2;
  for (int p = 0; p < total; ++p) {
    double ap = p < m ? a[p] : ea[p - m], bp = p < m ? b[p] : eb[p - m];
    double cp = p < m ? c[p] : ec[p - m];
    if (isinf(cp)) continue;
    if (ap == 0.0) {              /* a bound on x alone */
      if (bp > 0.0) { if (cp / bp < hi) hi = cp / bp; }
      else if (bp < 0.0) { if (cp / bp > lo) lo = cp / bp; }
      else if (cp < -1e-12) return 1;
      continue;
    }
    if (ap < 0.0) continue;       /* pairs are formed from the upper bounds on u */
    for (int n = 0; n < total; ++n) {
      double an = n < m ? a[n] : ea[n - m], bn = n < m ? b[n] : eb[n - m];
      double cn = n < m ? c[n] : ec[n - m];
      if (an >= 0.0 || isinf(cn)) continue;
      /* (-an) (ap u + bp x <= cp) + ap (an u + bn x <= cn): e x <= f */
      double e = -an * bp + ap * bn, f = -an * cp + ap * cn;
      if (e > 0.0) { if (f / e < hi) hi = f / e; }
      else if (e < 0.0) { if (f / e > lo) lo = f / e; }
      else if (f < -1e-12 * (fabs(an * cp) + fabs(ap * cn) + 1.0)) return 1;
    }
  }
  if (lo < 0.0) lo = 0.0;
  if (lo > hi) {
    if (lo - hi > 1e-12 * (1.0 + hi)) return 1;
    lo = hi;
  }
  *lo_out = lo;
  *hi_out = hi;
  return 0;
}

int optarm_topp(int n, int m, const double *ds, const double *alpha, const double *beta,
                const double *gamma, const double *xmax, double *lo, double *hi, double *x,
                double *u, int *where) {
  if (n < 1 || m < 0) return -1;
  lo[n] = 0.0;
  hi[n] = 0.0;
  for (int i = n - 1; i >= 0; --i) {
    if (topp_interval(m, alpha + i * m, beta + i * m, gamma + i * m, xmax[i], ds[i],
                      lo[i + 1], hi[i + 1], lo + i, hi + i)) {
      *where = i;
      return 1;
    }
  }
  if (lo[0] > 0.0) { *where = 0; return 1; }
  x[0] = 0.0;
  for (int i = 0; i < n; ++i) {
    const double *a = alpha + i * m, *b = beta + i * m, *c = gamma + i * m;
    double xi = x[i];
    double up = (hi[i + 1] - xi) / (2.0 * ds[i]), down = (lo[i + 1] - xi) / (2.0 * ds[i]);
    for (int r = 0; r < m; ++r) {
      if (isinf(c[r]) || a[r] == 0.0) continue;
      double bound = (c[r] - b[r] * xi) / a[r];
      if (a[r] > 0.0) { if (bound < up) up = bound; }
      else if (bound > down) down = bound;
    }
    if (up < down) up = down;  /* rounding: the set is not empty, by the backward pass */
    u[i] = up;
    double next = xi + 2.0 * ds[i] * up;
    if (next > hi[i + 1]) next = hi[i + 1];
    if (next < lo[i + 1]) next = lo[i + 1];
    x[i + 1] = next;
  }
  u[n] = u[n - 1];
  return 0;
}
