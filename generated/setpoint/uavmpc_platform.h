/* Copied from codegen/csrc/uavmpc_platform.h by uavmpc-codegen: edit it there. */
/* uavmpc: the precision and the time source of the onboard code.
 *
 * -DUAVMPC_SINGLE_PRECISION builds every onboard source in float (for an FPU such as the
 * Cortex-M4F's, which has no double); the default is double. Arrays passed to the API are
 * uavmpc_real. Math goes through <tgmath.h>, so sqrt(x) is sqrtf for a float x; constants
 * are written with UAVMPC_R() where they meet a uavmpc_real, so that a float build does no
 * double arithmetic.
 *
 * The only other things the onboard code needs are memcpy/memset/memmove and libm, plus
 * one hook: uavmpc_clock_s(), seconds from any fixed origin, used to time a solve and to
 * enforce its time budget. The host build gets it from clock_host.c (clock_gettime); a
 * flight computer defines it from its own counter (e.g. DWT->CYCCNT / f_cpu).
 */
#ifndef UAVMPC_PLATFORM_H
#define UAVMPC_PLATFORM_H

#include <float.h>
#include <tgmath.h>

#ifdef UAVMPC_SINGLE_PRECISION
typedef float uavmpc_real;
#define UAVMPC_R(x) ((float)(x))
#define UAVMPC_EPS FLT_EPSILON
#define UAVMPC_HUGE HUGE_VALF
#else
typedef double uavmpc_real;
#define UAVMPC_R(x) (x)
#define UAVMPC_EPS DBL_EPSILON
#define UAVMPC_HUGE HUGE_VAL
#endif

/* Picks a tolerance by precision: UAVMPC_TOL(1e-12, 1e-5) is 1e-12 in double. */
#ifdef UAVMPC_SINGLE_PRECISION
#define UAVMPC_TOL(dbl, flt) UAVMPC_R(flt)
#else
#define UAVMPC_TOL(dbl, flt) (dbl)
#endif

#ifdef __cplusplus
extern "C" {
#endif

/* Seconds since a fixed origin, monotonic; provided by the platform (clock_host.c here). */
double uavmpc_clock_s(void);

#ifdef __cplusplus
}
#endif

#endif
