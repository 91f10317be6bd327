/* uavmpc fuzz targets: reading the fuzzer's bytes (fuzz_agent.c, fuzz_solvers.c).
 *
 * The input is consumed front to back; every number is little-endian; past the end every
 * read returns zero bytes, so any input, of any length, decodes to something. "f64" is an
 * IEEE-754 binary64, converted to uavmpc_real by a cast where it meets one (so one corpus
 * feeds both the double and the float builds: a double beyond float's range becomes inf).
 *
 * On a failed check a target prints what failed and calls abort(), which libFuzzer reports
 * as a crash (with the input saved as crash-<sha1>).
 */
#ifndef UAVMPC_FUZZ_BYTES_H
#define UAVMPC_FUZZ_BYTES_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    const uint8_t *p;
    size_t n;
} fuzz_bytes;

static inline uint8_t fuzz_u8(fuzz_bytes *r) {
    if (r->n == 0) return 0;
    --r->n;
    return *r->p++;
}

static inline uint64_t fuzz_le(fuzz_bytes *r, int bytes) {
    uint64_t v = 0;
    for (int k = 0; k < bytes; ++k) v |= (uint64_t)fuzz_u8(r) << (8 * k);
    return v;
}

static inline int8_t fuzz_i8(fuzz_bytes *r) { return (int8_t)fuzz_u8(r); }
static inline int16_t fuzz_i16(fuzz_bytes *r) { return (int16_t)(uint16_t)fuzz_le(r, 2); }
static inline int32_t fuzz_i32(fuzz_bytes *r) { return (int32_t)(uint32_t)fuzz_le(r, 4); }

static inline double fuzz_f64(fuzz_bytes *r) {
    uint64_t bits = fuzz_le(r, 8);
    double v;
    memcpy(&v, &bits, sizeof(v));
    return v;
}

/* A check of a target: on failure, says which and aborts (libFuzzer saves the input). */
#define FUZZ_CHECK(cond, ...)                                                                      \
    do {                                                                                           \
        if (!(cond)) {                                                                             \
            fprintf(stderr, "uavmpc fuzz check failed: %s (%s:%d): ", #cond, __FILE__, __LINE__);  \
            fprintf(stderr, __VA_ARGS__);                                                          \
            fputc('\n', stderr);                                                                   \
            abort();                                                                               \
        }                                                                                          \
    } while (0)

#endif
