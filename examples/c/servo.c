/* A servo loop on an exported differential-IK tick (optarm codegen --controller): each line
 * of stdin holds a target pose (16 numbers, column-major 4x4) and a tick count; the program
 * runs that many ticks from the current q towards it (q += qd dt, the ideal velocity-controlled
 * arm) and prints the last status, the number of clamped ticks and q.
 *
 * Build (servo.h and servo.c from `codegen.generate(robot, controller, out, prefix="servo")`):
 *   cc -std=c99 -O2 -Wall -Wextra -Werror -I out examples/c/servo.c out/servo.c -lm
 */
#include <stdio.h>
#include <string.h>

#include "servo.h"

int main(void) {
  servo_params params = servo_default_params();   /* the tasks as exported */
  servo_options options = servo_default_options();
  servo_info info = {0};
  double q[SERVO_NQ], qd[SERVO_NQ], qd_prev[SERVO_NQ];
  int j, k, ticks, status = SERVO_OK;
  for (j = 0; j < SERVO_NQ; ++j) {   /* start in the middle of the joint range */
    q[j] = 0.5 * (options.lower[j] + options.upper[j]);
    qd_prev[j] = 0.0;
  }
  for (;;) {
    int clamped = 0;
    for (k = 0; k < 16; ++k)
      if (scanf("%lf", &params.ee_link_pose[k]) != 1) return 0;
    if (scanf("%d", &ticks) != 1) return 0;
    for (k = 0; k < ticks; ++k) {
      status = servo_step(&params, q, qd_prev, &options, NULL, qd, &info);
      if (status < 0) return 1;   /* bad input: qd untouched */
      clamped += status == SERVO_CLAMPED;
      for (j = 0; j < SERVO_NQ; ++j) q[j] += qd[j] * options.dt;
      memcpy(qd_prev, qd, sizeof qd);
    }
    printf("%d %d", status, clamped);
    for (j = 0; j < SERVO_NQ; ++j) printf(" %.17g", q[j]);
    printf("\n");
  }
}
