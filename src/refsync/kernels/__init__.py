"""Compiled kernels (numba) on plain arrays: closed-form flows, crossings, quadrature, the
ensemble simulation loop, and a counter-free per-trajectory random stream."""
