/* Calls optarm's generated C for the UR5: forward kinematics and RNEA at one configuration.
 *
 * Build and run (see examples/04_generate_c.py, which does exactly this):
 *   optarm codegen ur5 --functions fk,rnea --out build/c
 *   cc -O3 -I build/c examples/c/main.c build/c/ur5.c -lm -o build/c/ur5_demo
 *   build/c/ur5_demo 0.1 -0.5 0.9 0.2 0.3 -0.4
 */
#include <stdio.h>
#include <stdlib.h>

#include "ur5.h"

static int call(int (*f)(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int),
                int (*work)(casadi_int *, casadi_int *, casadi_int *, casadi_int *),
                const casadi_real **inputs, int n_in, casadi_real *output) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  const casadi_real **arg = malloc(sz_arg * sizeof *arg);
  casadi_real **res = malloc(sz_res * sizeof *res);
  casadi_int *iw = malloc((sz_iw + 1) * sizeof *iw);
  casadi_real *w = malloc((sz_w + 1) * sizeof *w);
  for (int i = 0; i < n_in; ++i) arg[i] = inputs[i];
  res[0] = output;
  int status = f(arg, res, iw, w, 0);
  free(arg); free(res); free(iw); free(w);
  return status;
}

int main(int argc, char **argv) {
  casadi_real q[6] = {0}, zero[6] = {0}, gravity[3] = {0, 0, -9.81}, T[16], tau[6];
  for (int i = 0; i < 6 && i + 1 < argc; ++i) q[i] = atof(argv[i + 1]);

  const casadi_real *fk_in[1] = {q};
  if (call(ur5_fk, ur5_fk_work, fk_in, 1, T)) return 1;
  /* T is 4x4, column-major: the position is the last column */
  printf("position %.12f %.12f %.12f\n", T[12], T[13], T[14]);

  const casadi_real *rnea_in[5] = {q, zero, zero, gravity, zero};
  if (call(ur5_rnea, ur5_rnea_work, rnea_in, 5, tau)) return 1;
  printf("gravity torques");
  for (int i = 0; i < 6; ++i) printf(" %.12f", tau[i]);
  printf("\n");
  return 0;
}
