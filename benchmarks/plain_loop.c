/* A plain C loop of refsync's exact distance-clock algorithm for two display cases: the
 * baseline of benchmarks/bench_plain_loop.py (issue 12, item 4). Not part of the package.
 *
 * Per switching: closed-form flows in the current mode; a closed valve's crossing of its level
 * in closed form (computed once, when it closes); the open valve's crossing by a safeguarded
 * Newton iteration on the closed-form open flow, bracketed by the crossings of the flows with P
 * frozen at P(0) and at Pinf (comparison principle), started from the crossing with the
 * pressure transient dropped, stopped when Newton's predicted error (|T''/T'| step^2 / 2) is
 * below 1e-13 (1 + s) s; one uniform draw per switching, offset
 * U = eps (2 V - 1); no recording (events are counted).
 *
 * Usage: plain_loop N_TRAJ T_END EPS SEED   -> prints one JSON line
 *        (events, seconds, per-trajectory mean and sd of the event count)
 * Build: gcc -O3 -march=native -o plain_loop plain_loop.c -lm   (-DXOSHIRO_PLUS for xoshiro256+)
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

/* The paper preset (Appendix A): closed dT/dt = -a T + b; open dT/dt = -k T + g P + f;
 * dP/dt = -alpha P + beta + m * (open valves). */
static const double A = 0.0019, B = 0.0244, K = 0.0007, G = -0.0506, F = 0.0244 - 0.1065;
static const double ALPHA = 0.056, BETA = 0.0038, M = 1.0, TL = 0.0, TU = 5.0;

static inline uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

static inline uint64_t next_u64(uint64_t *s) {
#ifdef XOSHIRO_PLUS
    const uint64_t result = s[0] + s[3];
#else
    const uint64_t result = rotl(s[1] * 5, 7) * 9; /* xoshiro256**, as refsync's kernels/rng.py */
#endif
    const uint64_t t = s[1] << 17;
    s[2] ^= s[0]; s[3] ^= s[1]; s[1] ^= s[2]; s[0] ^= s[3]; s[2] ^= t; s[3] = rotl(s[3], 45);
    return result;
}

static inline double uniform01(uint64_t *s) { return (double)(next_u64(s) >> 11) * 0x1.0p-53; }

static uint64_t splitmix64(uint64_t *x) {
    uint64_t z = (*x += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
}

/* Open flow from (T0, P0) with Pinf: T(s) = Teq + C e^{-alpha s} + (T0 - Teq - C) e^{-k s}. */
static inline double open_temp(double T0, double Teq, double C, double s, double *rate_out,
                               double *curv_out, double P0, double Pinf) {
    const double ea = exp(-ALPHA * s), ek = exp(-K * s);
    const double T = Teq + C * ea + (T0 - Teq - C) * ek;
    const double P = Pinf + (P0 - Pinf) * ea;
    const double rate = -K * T + G * P + F;
    *rate_out = rate;
    *curv_out = -K * rate - G * ALPHA * (P - Pinf); /* d2T/ds2 from the ODE */
    return T;
}

/* Seconds until the open case at T0 reaches L < T0, with P from P0 towards Pinf. */
static double open_crossing(double T0, double P0, double Pinf, double L) {
    const double Teq = (G * Pinf + F) / K;
    const double C = G * (P0 - Pinf) / (K - ALPHA);
    /* Frozen-P flows bracket the crossing: T_x(s) = Tx + (T0 - Tx) e^{-k s}, Tx = (g Px + f)/k. */
    const double Ta = (G * P0 + F) / K, Tb = Teq;
    double sa = log((T0 - Ta) / (L - Ta)) / K, sb = log((T0 - Tb) / (L - Tb)) / K;
    double lo = sa < sb ? sa : sb, hi = sa < sb ? sb : sa;
    /* Start: the crossing with the pressure transient dropped (the slow exponential part). */
    double s = log((T0 - Teq - C) / (L - Teq)) / K;
    if (!(s > lo && s < hi)) s = 0.5 * (lo + hi);
    for (int it = 0; it < 60; ++it) {
        double rate, curv;
        const double r = open_temp(T0, Teq, C, s, &rate, &curv, P0, Pinf) - L;
        if (r > 0) lo = s; else hi = s;
        const double step = -r / rate;
        double s_new = s + step;
        if (!(s_new > lo && s_new < hi)) {
            s_new = 0.5 * (lo + hi); /* safeguard: bisection */
        } else if (0.5 * fabs(curv / rate) * step * step <= 1e-13 * (1.0 + s_new)) {
            return s_new; /* Newton's predicted error of s_new is below the tolerance */
        }
        if (fabs(s_new - s) <= 1e-13 * (1.0 + s)) return s_new;
        s = s_new;
    }
    return s;
}

int main(int argc, char **argv) {
    if (argc < 5) { fprintf(stderr, "usage: plain_loop N_TRAJ T_END EPS SEED\n"); return 2; }
    const long n = atol(argv[1]);
    const double t_end = atof(argv[2]), eps = atof(argv[3]);
    uint64_t seed = strtoull(argv[4], NULL, 10);
    struct timespec t0c, t1c;
    clock_gettime(CLOCK_MONOTONIC, &t0c);
    long long total = 0;
    double sum = 0.0, sum2 = 0.0;
    const double Tinf_closed = B / A;
    for (long r = 0; r < n; ++r) {
        uint64_t st[4];
        for (int q = 0; q < 4; ++q) st[q] = splitmix64(&seed);
        /* refsync bench's start: temperatures spread over the band, valves closed, P = beta/alpha. */
        double T[2] = {1.25, 3.75}, P = BETA / ALPHA, t = 0.0;
        int valve[2] = {0, 0};
        double level[2], t_closed[2], t_ref[2];
        for (int q = 0; q < 2; ++q) {
            level[q] = TU + eps * (2.0 * uniform01(st) - 1.0);
            t_closed[q] = log((Tinf_closed - T[q]) / (Tinf_closed - level[q])) / A;
            t_ref[q] = 0.0;
        }
        long long events = 0;
        for (;;) {
            const int n_open = valve[0] + valve[1];
            const double Pinf = (BETA + M * n_open) / ALPHA;
            double wait[2];
            for (int q = 0; q < 2; ++q) {
                if (valve[q]) wait[q] = open_crossing(T[q], P, Pinf, level[q]);
                else wait[q] = t_closed[q] - t; /* absolute crossing time kept since the closing */
            }
            const int i = wait[1] < wait[0];
            const double s = wait[i];
            if (t + s > t_end) break;
            /* Advance the other case (the switching one is at its level by construction). */
            const int o = 1 - i;
            if (valve[o]) {
                double rate, curv;
                const double Teq = (G * Pinf + F) / K, C = G * (P - Pinf) / (K - ALPHA);
                T[o] = open_temp(T[o], Teq, C, s, &rate, &curv, P, Pinf);
            } else {
                T[o] = Tinf_closed + (T[o] - Tinf_closed) * exp(-A * (t + s - t_ref[o]));
                t_ref[o] = t + s;
            }
            P = Pinf + (P - Pinf) * exp(-ALPHA * s);
            t += s;
            T[i] = level[i];
            valve[i] = !valve[i];
            const double U = eps * (2.0 * uniform01(st) - 1.0);
            if (valve[i]) {
                level[i] = TL - U;
            } else {
                level[i] = TU + U;
                t_closed[i] = t + log((Tinf_closed - T[i]) / (Tinf_closed - level[i])) / A;
            }
            t_ref[i] = t;
            ++events;
        }
        total += events;
        sum += (double)events;
        sum2 += (double)events * (double)events;
    }
    clock_gettime(CLOCK_MONOTONIC, &t1c);
    const double secs = (t1c.tv_sec - t0c.tv_sec) + 1e-9 * (t1c.tv_nsec - t0c.tv_nsec);
    const double mean = sum / n, sd = n > 1 ? sqrt((sum2 - n * mean * mean) / (n - 1)) : 0.0;
    printf("{\"events\": %lld, \"seconds\": %.6f, \"events_per_second\": %.6g, "
           "\"mean_events_per_trajectory\": %.3f, \"sd_events_per_trajectory\": %.3f}\n",
           total, secs, total / secs, mean, sd);
    return 0;
}
