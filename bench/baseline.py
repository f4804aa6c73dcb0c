#!/usr/bin/env python3
"""The CCK pipeline as a researcher would write it with numpy, scipy and scikit-learn.

Same settings and same stages as cck-lab's `benches/pipeline.rs`: passive one-step pairs of the
walls-spring cart-pole (T = 2, N = 50 000), k-means++ centres on the next states (M = 9,
scikit-learn KMeans, one init, Lloyd iterations until no assignment changes, at most 100: the
stopping rule of MATLAB's kmeans, which the authors used, and of cck-lab), the authors' lift
exp(-||v - c|| / eps^2), least squares for A (numpy lstsq), B analytic, the DARE by
scipy.linalg.solve_discrete_are, and 100 closed-loop trials of 12 s vectorised over trials.

Prints one JSON object with the median time (ms) of each stage over --repeat runs, and the
fraction of trials whose full-state MSE over the last second ends below 1 (a correctness check
that the baseline is a working pipeline, not only a timing loop).

    python3 bench/baseline.py [--samples 50000] [--observables 9] [--repeat 5] [--kmeans-tol 0] [--retrain-only]

scikit-learn's own default tolerance (--kmeans-tol 1e-4) also stops once the centres move little:
at the paper's settings after about 21 iterations instead of 100, less work than the method asks
for, so it is not the default here. `cargo xtask bench-baseline` installs numpy, scipy and
scikit-learn in a virtual environment and runs this beside cck-lab's criterion benches.
"""

import argparse
import json
import time

import numpy as np
import scipy.linalg
import sklearn
from sklearn.cluster import KMeans

DT = 0.01
MP, MC, L, G, KW, XL, XR, KT, BT = 0.1, 1.0, 0.5, 9.81, 10.0, -0.2, 0.2, 2.0, 0.05


def vector_field(z, u, tau):
    """f(z, u) for rows of z (docs/method.md §2): tip contact with the walls, spring-damper, pre-filter."""
    x, th, xd, thd, f = z.T
    s, c = np.sin(th), np.cos(th)
    xt = x - L * s
    fw = np.where(xt < XL, KW * (XL - xt), 0.0) - np.where(xt > XR, KW * (xt - XR), 0.0)
    h11, h12, h22 = MC + MP, -MP * L * c, MP * L * L
    r1 = -MP * L * s * thd**2 + fw + f
    r2 = MP * G * L * s - KT * th - BT * thd - L * c * fw
    det = h11 * h22 - h12**2
    return np.stack([xd, thd, (h22 * r1 - h12 * r2) / det, (h11 * r2 - h12 * r1) / det, (u - f) / tau], axis=1)


def data(n, tau, rng):
    lo = np.array([XL, -np.pi / 3, -1, -1, -10])
    hi = np.array([XR, np.pi / 3, 1, 1, 10])
    z0 = lo + (hi - lo) * rng.random((n, 5))
    return z0, z0 + DT * vector_field(z0, 0.0, tau)


def lift(z, centers, eps):
    d = np.sqrt(((z[:, None, :] - centers[None, :, :]) ** 2).sum(axis=2))
    return np.hstack([z, np.exp(-d / eps**2)])


def pipeline(n, m, eps, tau, seed, tol):
    t = {}
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    x_t, x_tp1 = data(n, tau, rng)
    t1 = time.perf_counter()
    km = KMeans(n_clusters=m, init="k-means++", n_init=1, max_iter=100, algorithm="lloyd", random_state=seed, tol=tol).fit(x_tp1)
    centers = km.cluster_centers_
    t2 = time.perf_counter()
    y0, y1 = lift(x_t, centers, eps), lift(x_tp1, centers, eps)
    a = np.linalg.lstsq(y0, y1, rcond=None)[0].T
    b = np.zeros((5 + m, 1))
    b[4, 0] = DT / tau
    t3 = time.perf_counter()
    q = np.diag([100.0] * 4 + [0.0] * (1 + m))
    r = np.eye(1)
    s = scipy.linalg.solve_discrete_are(a, b, q, r)
    k = np.linalg.solve(r + b.T @ s @ b, b.T @ s @ a)
    t4 = time.perf_counter()
    t.update(data_ms=1e3 * (t1 - t0), kmeans_ms=1e3 * (t2 - t1), fit_ms=1e3 * (t3 - t2), dare_ms=1e3 * (t4 - t3), retrain_ms=1e3 * (t4 - t0), kmeans_iterations=km.n_iter_)
    return t, centers, k


def closed_loop(centers, k, eps, tau, trials, steps, seed):
    rng = np.random.default_rng(seed)
    r = rng.random((trials, 5))
    z = np.stack([0.2 * (r[:, 0] - 0.5), np.pi / 2 * (r[:, 1] - 0.5), 2 * (r[:, 2] - 0.5), 2 * (r[:, 3] - 0.5), r[:, 4]], axis=1)
    hist = np.empty((steps, trials, 5))
    for i in range(steps):
        hist[i] = z
        u = -(lift(z, centers, eps) @ k.T)[:, 0]
        z = z + DT * vector_field(z, u, tau)
    tail = hist[-100:, :, :4]
    mse = (tail**2).sum(axis=2).mean(axis=0) / 4
    return float(np.mean(np.isfinite(mse) & (mse < 1)))


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--samples", type=int, default=50_000)
    p.add_argument("--observables", type=int, default=9)
    p.add_argument("--dilation", type=float, default=1.1)
    p.add_argument("--tau", type=float, default=2.0)
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--trials", type=int, default=100)
    p.add_argument("--kmeans-tol", type=float, default=0.0, help="KMeans tol: 0 = until no assignment changes (the method's rule); scikit-learn's default is 1e-4")
    p.add_argument("--retrain-only", action="store_true", help="time the retrain's stages only, not the closed loop (the interleaved rounds of `cargo xtask bench-baseline`)")
    a = p.parse_args()
    if a.repeat < 1:
        p.error(f"--repeat must be at least 1 (got {a.repeat})")
    runs = []
    for rep in range(a.repeat):
        t, centers, k = pipeline(a.samples, a.observables, a.dilation, a.tau, seed=rep + 1, tol=a.kmeans_tol)
        if not a.retrain_only:
            t0 = time.perf_counter()
            ok = closed_loop(centers, k, a.dilation, a.tau, a.trials, 1200, seed=rep)
            t["closed_loop_ms"] = 1e3 * (time.perf_counter() - t0)
            t["success"] = ok
        runs.append(t)
    med = {key: float(np.median([r[key] for r in runs])) for key in runs[0]}
    med.update(samples=a.samples, observables=a.observables, repeat=a.repeat, kmeans_tol=a.kmeans_tol, numpy=np.__version__, scipy=scipy.__version__, sklearn=sklearn.__version__)
    print(json.dumps(med, indent=1))


if __name__ == "__main__":
    main()
