#!/usr/bin/env python3
"""Terzaghi's consolidation of a specimen whose ends are softer than its interior (docs/validation.md,
section 4): one-dimensional, drained at both ends, k / mu = 1, H = 1, K_f left out, the harmonic mean
of M equal to 1 (the whole specimen's measured compliance). Implicit finite differences.

  bench/layered_consolidation.py [h/H] [M_interior / M_whole]     # defaults 0.078 (one diameter), 1.144

Prints t50 and t90 of the uniform specimen (Terzaghi: 0.04925, 0.2120) and of the layered one.
"""
import sys


def solve(h, m_int, m_end, n=200, dt=2e-5, tmax=0.6):
    dz = 1.0 / n
    M = [m_end if ((i + 0.5) * dz < h or (i + 0.5) * dz > 1 - h) else m_int for i in range(n)]
    c = [1.0 / m for m in M]  # storage per cell
    u = [1.0] * n             # the step, carried by the water at first
    final = sum(dz / m for m in M)
    r = dt / dz ** 2
    a = [-r if i > 0 else 0.0 for i in range(n)]
    up = [-r if i < n - 1 else 0.0 for i in range(n)]
    b = [c[i] + r * ((2.0 if i == 0 else 1.0) + (2.0 if i == n - 1 else 1.0)) for i in range(n)]  # drains: u = 0 half a cell out
    t, out, targets = 0.0, {}, [0.5, 0.9]
    while t < tmax and targets:
        d = [c[i] * u[i] for i in range(n)]
        cp, dp = [0.0] * n, [0.0] * n
        cp[0], dp[0] = up[0] / b[0], d[0] / b[0]
        for i in range(1, n):
            m = b[i] - a[i] * cp[i - 1]
            cp[i], dp[i] = up[i] / m, (d[i] - a[i] * dp[i - 1]) / m
        u[n - 1] = dp[n - 1]
        for i in range(n - 2, -1, -1):
            u[i] = dp[i] - cp[i] * u[i + 1]
        t += dt
        degree = sum(dz * (1 - u[i]) / M[i] for i in range(n)) / final
        while targets and degree >= targets[0]:
            out[targets.pop(0)] = t
    return out


def main():
    h = float(sys.argv[1]) if len(sys.argv) > 1 else 0.078
    m_int = float(sys.argv[2]) if len(sys.argv) > 2 else 1.67 / 1.46
    m_end = 2 * h / (1 - (1 - 2 * h) / m_int)  # the whole compliance stays 1
    uniform, layered = solve(h, 1.0, 1.0), solve(h, m_int, m_end)
    print(f"end layers h/H {h}, M interior {m_int:.3f}, M ends {m_end:.3f} (whole 1)")
    print(f"uniform: t50 {uniform[0.5]:.5f}, t90 {uniform[0.9]:.5f} (Terzaghi 0.04925, 0.2120)")
    print(f"layered: t50 {layered[0.5]:.5f} ({100 * (layered[0.5] / uniform[0.5] - 1):+.1f}%), "
          f"t90 {layered[0.9]:.5f} ({100 * (layered[0.9] / uniform[0.9] - 1):+.1f}%)")


if __name__ == "__main__":
    main()
