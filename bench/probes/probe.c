/* Small probes of the machine, to tell its state from the engine's: the clock, the FP
 * units, the divider and the caches, alone and as two copies at once (bench/probes/run.sh).
 *
 *   probe lat-mul N    N x 10 dependent vmulpd ymm: the clock, as vmulpd's latency is 3 cycles
 *   probe tput-mul N   N x 10 independent vmulpd ymm (ten chains): 2 per cycle on Zen 3
 *   probe lat-sqrt N, tput-sqrt N, lat-div N, tput-div N   the same for vsqrtpd / vdivpd ymm
 *   probe chase KB N   N dependent loads through a random cycle of KB kilobytes (one per line)
 *   probe stream KB N  N passes reading (and touching) KB kilobytes in order
 *
 * Each prints one line: the probe, seconds, and the rate (operations or loads per ns). */
#include <immintrin.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + t.tv_nsec * 1e-9;
}

#define OP_MUL(a) _mm256_mul_pd(a, m)
#define OP_SQRT(a) _mm256_sqrt_pd(a)
#define OP_DIV(a) _mm256_div_pd(m, a)

/* Ten chains (independent) or one chain (dependent) of OP, n iterations of ten operations. */
#define CHAINS(OP)                                                                          \
    static double tput_##OP(long n, double b) {                                            \
        __m256d m = _mm256_set1_pd(0.9999999);                                              \
        __m256d a0 = _mm256_set1_pd(b), a1 = _mm256_set1_pd(b + 1),                        \
                a2 = _mm256_set1_pd(b + 2), a3 = _mm256_set1_pd(b + 3),                    \
                a4 = _mm256_set1_pd(b + 4), a5 = _mm256_set1_pd(b + 5),                    \
                a6 = _mm256_set1_pd(b + 6), a7 = _mm256_set1_pd(b + 7),                    \
                a8 = _mm256_set1_pd(b + 8), a9 = _mm256_set1_pd(b + 9);                    \
        for (long i = 0; i < n; i++) {                                                      \
            a0 = OP(a0); a1 = OP(a1); a2 = OP(a2); a3 = OP(a3); a4 = OP(a4);               \
            a5 = OP(a5); a6 = OP(a6); a7 = OP(a7); a8 = OP(a8); a9 = OP(a9);               \
        }                                                                                   \
        __m256d s = _mm256_add_pd(_mm256_add_pd(_mm256_add_pd(a0, a1), _mm256_add_pd(a2, a3)), \
                                  _mm256_add_pd(_mm256_add_pd(a4, a5),                     \
                                                _mm256_add_pd(_mm256_add_pd(a6, a7),       \
                                                              _mm256_add_pd(a8, a9))));    \
        double o[4];                                                                        \
        _mm256_storeu_pd(o, s);                                                             \
        return o[0];                                                                        \
    }                                                                                       \
    static double lat_##OP(long n, double b) {                                             \
        __m256d m = _mm256_set1_pd(0.9999999), a = _mm256_set1_pd(b);                      \
        for (long i = 0; i < n; i++) {                                                      \
            a = OP(a); a = OP(a); a = OP(a); a = OP(a); a = OP(a);                         \
            a = OP(a); a = OP(a); a = OP(a); a = OP(a); a = OP(a);                         \
        }                                                                                   \
        double o[4];                                                                        \
        _mm256_storeu_pd(o, a);                                                             \
        return o[0];                                                                        \
    }

CHAINS(OP_MUL)
CHAINS(OP_SQRT)
CHAINS(OP_DIV)

int main(int argc, char **argv) {
    if (argc < 3) {
        fprintf(stderr, "usage: probe lat-mul|tput-mul|lat-sqrt|tput-sqrt|lat-div|tput-div N\n"
                        "       probe chase|stream KB N\n");
        return 2;
    }
    const char *what = argv[1];
    double b = 1.0 + (argc > 9) * 1e-3; /* a value the compiler cannot fold */
    if (!strcmp(what, "chase") || !strcmp(what, "stream")) {
        if (argc < 4) {
            fprintf(stderr, "probe %s KB N: give the size in KB and the count\n", what);
            return 2;
        }
        size_t kb = atol(argv[2]);
        long reps = atol(argv[3]);
        size_t lines = kb * 1024 / 64;
        size_t *a = malloc(lines * 64);
        if (!a || lines < 2) {
            fprintf(stderr, "probe %s: cannot allocate %zu KB\n", what, kb);
            return 2;
        }
        for (size_t i = 0; i < lines * 8; i++) a[i] = i;
        double t0, t;
        size_t sink = 0;
        if (!strcmp(what, "chase")) {
            size_t *perm = malloc(lines * sizeof(size_t));
            for (size_t i = 0; i < lines; i++) perm[i] = i;
            srand(1);
            for (size_t i = lines - 1; i > 0; i--) {
                size_t j = (size_t)rand() % (i + 1), x = perm[i];
                perm[i] = perm[j];
                perm[j] = x;
            }
            for (size_t i = 0; i < lines; i++) a[perm[i] * 8] = perm[(i + 1) % lines] * 8;
            t0 = now();
            size_t p = 0;
            for (long s = 0; s < reps; s++) p = a[p];
            t = now() - t0;
            sink = p;
            printf("chase %zu KB: %.3f s, %.1f ns per load (%zu)\n", kb, t, t / reps * 1e9, sink);
        } else {
            t0 = now();
            for (long r = 0; r < reps; r++)
                for (size_t i = 0; i < lines * 8; i += 8) {
                    sink += a[i];
                    a[i + 1] += 1;
                }
            t = now() - t0;
            printf("stream %zu KB: %.3f s, %.2f GB/s (%zu)\n", kb, t,
                   (double)lines * 64 * reps / t / 1e9, sink);
        }
        return 0;
    }
    long n = atol(argv[2]);
    double t0 = now(), r;
    if (!strcmp(what, "lat-mul")) r = lat_OP_MUL(n, b);
    else if (!strcmp(what, "tput-mul")) r = tput_OP_MUL(n, b);
    else if (!strcmp(what, "lat-sqrt")) r = lat_OP_SQRT(n, b);
    else if (!strcmp(what, "tput-sqrt")) r = tput_OP_SQRT(n, b);
    else if (!strcmp(what, "lat-div")) r = lat_OP_DIV(n, b);
    else if (!strcmp(what, "tput-div")) r = tput_OP_DIV(n, b);
    else {
        fprintf(stderr, "probe: unknown probe %s\n", what);
        return 2;
    }
    double t = now() - t0;
    printf("%s: %.3f s, %.3f per ns (%g)\n", what, t, 10.0 * n / t / 1e9, r);
    return 0;
}
