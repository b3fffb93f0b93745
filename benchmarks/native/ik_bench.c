/* Times optarm's exported whole IK solver (prefix "bench") on targets read from a file.
 *
 * Input (binary, doubles): count, then count 4x4 poses column-major (16 each). Output
 * (binary, doubles): per solve the status, the solve time [s] and q (BENCH_IK_NQ numbers).
 * Built and run by benchmarks/ik_native_c.py.
 */
#define _POSIX_C_SOURCE 199309L /* clock_gettime */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "bench.h"

static double now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

int main(int argc, char **argv) {
  FILE *in, *out;
  double count_d, budget = argc > 3 ? atof(argv[3]) : 0.005;
  long count, k;
  int j;
  bench_ik_options options = bench_ik_default_options();
  double q_init[BENCH_IK_NQ], q[BENCH_IK_NQ], *targets;
  if (argc < 3 || !(in = fopen(argv[1], "rb")) || !(out = fopen(argv[2], "wb"))) return 2;
  if (fread(&count_d, sizeof count_d, 1, in) != 1) return 2;
  count = (long)count_d;
  targets = malloc((size_t)count * 16 * sizeof *targets);
  if (targets == NULL || fread(targets, sizeof *targets, (size_t)count * 16, in) != (size_t)count * 16)
    return 2;
  options.time_budget = budget;
  for (j = 0; j < BENCH_IK_NQ; ++j) q_init[j] = 0.5 * (options.lower[j] + options.upper[j]);
  bench_ik_pose(targets, q_init, &options, q, NULL);  /* warm the caches */
  for (k = 0; k < count; ++k) {
    double start = now(), row[2 + BENCH_IK_NQ];
    int status = bench_ik_pose(targets + 16 * k, q_init, &options, q, NULL);
    row[1] = now() - start;
    row[0] = status;
    for (j = 0; j < BENCH_IK_NQ; ++j) row[2 + j] = q[j];
    fwrite(row, sizeof row[0], 2 + BENCH_IK_NQ, out);
  }
  fclose(out);
  free(targets);
  return 0;
}
