"""An independent event loop for plants with a compressor rack, for the cross-checks of
tests/test_rack_kernel.py. It shares no code with refsync.kernels: each mode's affine flow
x' = M x + v is advanced with the matrix exponential of the augmented system (scipy expm, so
alpha(0) = 0 needs no special case), event functions are scanned on a grid of ``h`` seconds
and their first sign change is refined with scipy's brentq.

Events: valve i opens when T_i reaches T_u,i (closed) and closes at T_l,i (open), without
noise; the rack starts a stage when P >= p_on and s < K, stops one when P <= p_off and s >= 1,
at the first instant the change is due and at least min_step_s have passed since the last
change (at once at t0). At one instant the rack changes first.
"""
import numpy as np
from scipy.linalg import expm
from scipy.optimize import brentq


def _matrix(plant, valves, s):
    rack = plant.compressor
    N = plant.n_cases
    M = np.zeros((N + 2, N + 2))
    for i, c in enumerate(plant.cases):
        if valves[i]:
            M[i, i] = -(c.a + c.c)
            M[i, N] = c.d
            M[i, N + 1] = c.b + c.e
        else:
            M[i, i] = -c.a
            M[i, N + 1] = c.b
    M[N, N] = -s * rack.alpha_stage
    M[N, N + 1] = rack.beta_0 + s * rack.beta_stage + sum(c.m for c, d in zip(plant.cases, valves)
                                                          if d)
    return M


def reference_events(plant, x0, t_end, h=0.5):
    """List of (t, case (0 = rack), valve (rack: 1 start, 0 stop), stages after) events."""
    rack = plant.compressor
    N = plant.n_cases
    K = rack.stages
    x = np.append(np.asarray(x0, dtype=float), 1.0)
    valves = [0] * N
    s = rack.start_stages
    t = 0.0
    t_last = -np.inf
    events = []
    while t < t_end:
        M = _matrix(plant, valves, s)

        def state(dt):
            return expm(M * dt) @ x

        def gfuns():
            fs = []
            for i, c in enumerate(plant.cases):
                if valves[i]:
                    fs.append(("valve", i, lambda y, c=c, i=i: c.T_l - y[i]))
                else:
                    fs.append(("valve", i, lambda y, c=c, i=i: y[i] - c.T_u))
            if s < K:
                fs.append(("start", -1, lambda y: y[N] - rack.p_on))
            if s >= 1:
                fs.append(("stop", -1, lambda y: rack.p_off - y[N]))
            return fs

        fs = gfuns()
        wait = max(0.0, t_last + rack.min_step_s - t)
        horizon = t_end - t
        best = (np.inf, None)
        # The rack may fire right at its timer's expiry.
        if wait <= horizon:
            yw = state(wait)
            for kind, i, g in fs:
                if kind != "valve" and g(yw) >= 0:
                    best = (wait, (kind, i))
        grid = np.unique(np.concatenate([np.arange(0.0, horizon, h), [wait, horizon]]))
        grid = grid[grid <= horizon]
        y_prev = x.copy()
        for n in range(1, len(grid)):
            if grid[n - 1] >= best[0]:
                break
            lo, hi = grid[n - 1], grid[n]
            y_hi = state(hi)
            for kind, i, g in fs:
                if kind != "valve" and lo < wait:
                    continue
                if g(y_prev) < 0 <= g(y_hi):
                    root = brentq(lambda u: g(state(u)), lo, hi, xtol=1e-13, rtol=1e-15)
                    if root < best[0]:
                        best = (root, (kind, i))
            y_prev = y_hi
        if best[1] is None:
            break
        dt, (kind, i) = best
        x = state(dt)
        t += dt
        if kind == "valve":
            valves[i] = 1 - valves[i]
            events.append((t, i + 1, valves[i], s))
        else:
            s += 1 if kind == "start" else -1
            t_last = t
            events.append((t, 0, 1 if kind == "start" else 0, s))
    return events
