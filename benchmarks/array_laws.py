"""The control laws on arrays: NumPy versions (robofish_mj.control.arrays) against the scalar cores
applied element by element (``np.vectorize``, what the array calls did before).

For each law, ``--n`` random elements, both ways alternated ``--repeats`` times in one process, best
of each; prints ms per call and the ratio (element-by-element / NumPy). Also checks that the two
agree (to 1e-15), so the ratio compares the same numbers.

    .venv/bin/python benchmarks/array_laws.py [--n 200000] [--repeats 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from robofish_mj.control import arrays, core

GAINS = (0.8, 0.3, 0.2, 1.5, 0.7, 0.01, -1.0, 1.0, 0.05, -1.0, True)


def _cases(n: int, rng):
    a = rng.uniform(-20.0, 20.0, n)
    d = rng.normal(size=(n, 3))
    p, q = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    u, e, r, y = (rng.uniform(-2.0, 2.0, n) for _ in range(4))
    return {
        "wrap_angle": (lambda: arrays.wrap_array(a), lambda: np.vectorize(core.wrap_scalar, otypes=[float])(a)),
        "tangent_angles": (lambda: arrays.tangent_array(d[:, 0], d[:, 1], d[:, 2]),
                           lambda: np.vectorize(core.tangent_core, otypes=[float] * 2)(d[:, 0], d[:, 1], d[:, 2])),
        "guidance": (lambda: arrays.pursuit_array(p, q, 4.0, 0.45, False, 0.0, 0.0, 1e-9),
                     lambda: np.vectorize(lambda *x: core.pursuit_core(*x, 4.0, 0.45, False, 0.0, 0.0, 1e-9),
                                          otypes=[float] * 4)(p[:, 0], p[:, 1], p[:, 2], q[:, 0], q[:, 1], q[:, 2])),
        "rlc_step": (lambda: arrays.rlc_array(u, e, r, y, *GAINS),
                     lambda: np.vectorize(lambda *x: core.rlc_core(*x, *GAINS), otypes=[float] * 3 + [bool])(u, e, r, y)),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=200_000)
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    cases = _cases(a.n, np.random.default_rng(0))
    print(f"{a.n} elements, best of {a.repeats} alternated calls")
    print(f"{'law':16s} {'NumPy ms':>10s} {'element-wise ms':>16s} {'ratio':>7s}")
    for name, (fast, slow) in cases.items():
        for x, z in zip(fast(), slow()):
            np.testing.assert_allclose(np.asarray(x, dtype=float), np.asarray(z, dtype=float), rtol=0, atol=1e-15)
        best = [np.inf, np.inf]
        for _ in range(a.repeats):
            for k, f in enumerate((fast, slow)):
                t0 = time.perf_counter()
                f()
                best[k] = min(best[k], time.perf_counter() - t0)
        print(f"{name:16s} {1e3 * best[0]:10.2f} {1e3 * best[1]:16.2f} {best[1] / best[0]:6.0f}x")


if __name__ == "__main__":
    main()
