/* Times the generated Chebyshev LP inside C, one LP at a time (bench/test_bench_lp.py).
 * Built at benchmark time (bench/peers.py); the function comes as a pointer from the
 * loaded library, so this file links against nothing but libc. */
#define _POSIX_C_SOURCE 199309L
#include <time.h>

typedef int (*lp_fn)(const double *, const double *, int, double *, double *, int *);

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Solves polygon i = rows [0, nfaces[i]) of H + 2 max_faces i, theta + max_faces i, for
 * i < n, writing the time of each call [s] to t and its radius to radius. Returns how
 * many were not optimal. */
int time_lps(void *fn, int n, int max_faces, const double *H, const double *theta,
             const int *nfaces, double *t, double *radius) {
    lp_fn f = (lp_fn)fn;
    double center[2];
    int iterations, failed = 0;
    for (int i = 0; i < n; ++i) {
        double t0 = now_s();
        int status = f(H + 2 * max_faces * i, theta + max_faces * i, nfaces[i], center,
                       radius + i, &iterations);
        t[i] = now_s() - t0;
        failed += status != 0;
    }
    return failed;
}
