/* Solves IK with optarm's exported whole solver: reads targets, prints solutions.
 *
 * Build and run (examples/06_ik_in_c.py does exactly this):
 *   optarm codegen ur5 --functions ik_pose --out build/ik
 *   cc -std=c99 -O2 -Wall -Wextra -Werror -I build/ik examples/c/ik.c build/ik/ur5.c -lm -o ik
 *   ./ik < targets.txt
 * Each input line holds a 4x4 pose, column-major (16 numbers); each output line the status,
 * the iterations, the restarts, the error and the solution q (6 numbers).
 */
#include <stdio.h>

#include "ur5.h"

int main(void) {
  ur5_ik_options options = ur5_ik_default_options();
  double T[16], q_init[UR5_IK_NQ], q[UR5_IK_NQ];
  int j;
  options.time_budget = 0.005; /* seconds: a controller's cycle */
  for (j = 0; j < UR5_IK_NQ; ++j) /* start from the middle of the joint range */
    q_init[j] = 0.5 * (options.lower[j] + options.upper[j]);
  for (;;) {
    ur5_ik_info info;
    int status, k;
    for (k = 0; k < 16; ++k)
      if (scanf("%lf", &T[k]) != 1) return 0;
    status = ur5_ik_pose(T, q_init, &options, q, &info);
    printf("%d %d %d %.3e", status, info.iterations, info.restarts, info.error);
    if (status >= 0)
      for (j = 0; j < UR5_IK_NQ; ++j) printf(" %.17g", q[j]);
    printf("\n");
  }
}
