/* Places both of Baxter's hands with optarm's exported composed solver: reads two poses per
 * line, prints the solution.
 *
 * Build and run (examples/08_composed_ik_in_c.py does exactly this):
 *   optarm codegen baxter --problem problems/two_hands.toml --out build/two_hands
 *   cc -std=c99 -O2 -Wall -Wextra -Werror -I build/two_hands examples/c/two_hands.c \
 *      build/two_hands/two_hands.c -lm -o two_hands
 *   ./two_hands < targets.txt
 * Each input line holds the left and the right hand's 4x4 pose, column-major (32 numbers);
 * each output line the status, the iterations, the restarts, the error and q (17 numbers).
 */
#include <stdio.h>
#include <string.h>

#include "two_hands.h"

int main(void) {
  two_hands_params params = two_hands_default_params();  /* weights, tolerances as exported */
  two_hands_ik_options options = two_hands_ik_default_options();
  double q_init[TWO_HANDS_IK_NQ], q[TWO_HANDS_IK_NQ];
  int j;
  options.restarts = 10; /* no time budget: a count of restarts, the same on any machine */
  for (j = 0; j < TWO_HANDS_IK_NQ; ++j) /* the middle of the joint range */
    q_init[j] = 0.5 * (options.lower[j] + options.upper[j]);
  for (;;) {
    two_hands_ik_info info;
    int status, k;
    for (k = 0; k < 16; ++k)
      if (scanf("%lf", &params.left_gripper_pose[k]) != 1) return 0;
    for (k = 0; k < 16; ++k)
      if (scanf("%lf", &params.right_gripper_pose[k]) != 1) return 0;
    status = two_hands_solve(&params, q_init, &options, q, &info);
    printf("%d %d %d %.3e", status, info.iterations, info.restarts, info.error);
    if (status >= 0)
      for (j = 0; j < TWO_HANDS_IK_NQ; ++j) printf(" %.17g", q[j]);
    printf("\n");
  }
}
