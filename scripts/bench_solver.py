#!/usr/bin/env python3
"""jpp's solver against scipy on the same test problems.

Bound-only problems (bounded extended Rosenbrock, n = 2, 10, 30) go to
L-BFGS-B; constrained ones (Hock-Schittkowski 6, 7, 21, 35, 71, 76) to
SLSQP. Each solver gets the analytic gradients (and Jacobians) and its
default tolerances, except that L-BFGS-B stops as jpp's solver does: on the
projected gradient at 1e-8 (gtol) and not on the relative decrease of f
(ftol = 0, as jpp's default inner_ftol). L-BFGS-B with its own default
ftol (2.2e-9, which stops earlier and less accurately) is listed as well. Evaluations count calls of the objective
(jpp evaluates the objective, gradient, constraints and Jacobian together).
Times are medians of repeated solves, scipy's including its Python
overhead. Prints a Markdown table.

    pip install numpy scipy
    python3 scripts/bench_solver.py
"""
import json
import math
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

ROOT = Path(__file__).resolve().parent.parent
INF = math.inf


def rosenbrock(n):
    lower, upper, f_star = [-2.0] * n, [2.0] * n, 0.0
    for k in range(n // 2):
        a = 2.0 if k % 3 == 2 else 0.3 + 0.1 * (k % 5)
        upper[2 * k] = a
        f_star += (1 - min(a, 1.0)) ** 2

    def f(x):
        a, b = x[0::2], x[1::2]
        g = np.zeros_like(x)
        g[0::2] = -400 * a * (b - a * a) - 2 * (1 - a)
        g[1::2] = 200 * (b - a * a)
        return float(np.sum(100 * (b - a * a) ** 2 + (1 - a) ** 2)), g

    x0 = np.array([-1.2 if i % 2 == 0 else 1.0 for i in range(n)])
    return dict(name=f"Rosenbrock-{n}", f=f, cons=[], bounds=list(zip(lower, upper)), x0=x0, f_star=f_star)


def hs():
    P = []
    P.append(dict(
        name="HS6", x0=np.array([-1.2, 1.0]), f_star=0.0, bounds=None,
        f=lambda x: ((1 - x[0]) ** 2, np.array([-2 * (1 - x[0]), 0.0])),
        cons=[dict(type="eq", fun=lambda x: [10 * (x[1] - x[0] ** 2)], jac=lambda x: [[-20 * x[0], 10.0]])]))
    P.append(dict(
        name="HS7", x0=np.array([2.0, 2.0]), f_star=-math.sqrt(3), bounds=None,
        f=lambda x: (math.log(1 + x[0] ** 2) - x[1], np.array([2 * x[0] / (1 + x[0] ** 2), -1.0])),
        cons=[dict(type="eq", fun=lambda x: [(1 + x[0] ** 2) ** 2 + x[1] ** 2 - 4],
                   jac=lambda x: [[4 * x[0] * (1 + x[0] ** 2), 2 * x[1]]])]))
    P.append(dict(
        name="HS21", x0=np.array([-1.0, -1.0]), f_star=-99.96, bounds=[(2, 50), (-50, 50)],
        f=lambda x: (0.01 * x[0] ** 2 + x[1] ** 2 - 100, np.array([0.02 * x[0], 2 * x[1]])),
        cons=[dict(type="ineq", fun=lambda x: [10 * x[0] - x[1] - 10], jac=lambda x: [[10.0, -1.0]])]))

    def f35(x):
        v = 9 - 8 * x[0] - 6 * x[1] - 4 * x[2] + 2 * x[0] ** 2 + 2 * x[1] ** 2 + x[2] ** 2 + 2 * x[0] * x[1] + 2 * x[0] * x[2]
        g = [-8 + 4 * x[0] + 2 * x[1] + 2 * x[2], -6 + 4 * x[1] + 2 * x[0], -4 + 2 * x[2] + 2 * x[0]]
        return v, np.array(g)
    P.append(dict(
        name="HS35", x0=np.array([0.5] * 3), f_star=1 / 9, bounds=[(0, None)] * 3, f=f35,
        cons=[dict(type="ineq", fun=lambda x: [3 - x[0] - x[1] - 2 * x[2]], jac=lambda x: [[-1.0, -1.0, -2.0]])]))

    def f71(x):
        s = x[0] + x[1] + x[2]
        return x[0] * x[3] * s + x[2], np.array([x[3] * (2 * x[0] + x[1] + x[2]), x[0] * x[3], x[0] * x[3] + 1, x[0] * s])
    P.append(dict(
        name="HS71", x0=np.array([1.0, 5.0, 5.0, 1.0]), f_star=17.0140173, bounds=[(1, 5)] * 4, f=f71,
        cons=[dict(type="ineq", fun=lambda x: [x[0] * x[1] * x[2] * x[3] - 25],
                   jac=lambda x: [[x[1] * x[2] * x[3], x[0] * x[2] * x[3], x[0] * x[1] * x[3], x[0] * x[1] * x[2]]]),
              dict(type="eq", fun=lambda x: [float(np.dot(x, x)) - 40], jac=lambda x: [list(2 * x)])]))

    def f76(x):
        v = x[0] ** 2 + 0.5 * x[1] ** 2 + x[2] ** 2 + 0.5 * x[3] ** 2 - x[0] * x[2] + x[2] * x[3] - x[0] - 3 * x[1] + x[2] - x[3]
        g = [2 * x[0] - x[2] - 1, x[1] - 3, 2 * x[2] - x[0] + x[3] + 1, x[3] + x[2] - 1]
        return v, np.array(g)
    A = np.array([[-1.0, -2, -1, -1], [-3, -1, -2, 1], [0, 1, 4, 0]])
    c = np.array([5.0, 4, -1.5])
    P.append(dict(
        name="HS76", x0=np.array([0.5] * 4), f_star=-103 / 22, bounds=[(0, None)] * 4, f=f76,
        cons=[dict(type="ineq", fun=lambda x: A @ x + c, jac=lambda x: A)]))
    return P


def run_scipy(p, default_ftol=False):
    calls = [0]

    def fun(x):
        calls[0] += 1
        return p["f"](x)

    if p["cons"]:
        method, opts = "SLSQP", dict(maxiter=1000)
    else:
        method, opts = "L-BFGS-B", dict(gtol=1e-8, maxiter=15000)
        if not default_ftol:
            opts["ftol"] = 0.0

    def once():
        return minimize(fun, p["x0"], jac=True, method=method, bounds=p["bounds"], constraints=p["cons"], options=opts)

    res = once()
    nfev = calls[0]
    reps = max(5, min(2000, int(0.2 / max(1e-6, timed(once)))))
    t = statistics.median(timed(once) for _ in range(reps))
    name = method + (" (default ftol)" if default_ftol else "")
    return dict(problem=p["name"], solver=name, status=str(res.message), objective=float(res.fun),
                f_star=p["f_star"], evaluations=nfev, iterations=int(res.nit), median_us=t * 1e6)


def timed(fn):
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def main():
    out = subprocess.run(["cargo", "run", "--release", "--quiet", "-p", "jpp-core", "--example", "solver_report"],
                         cwd=ROOT, check=True, capture_output=True, text=True).stdout
    jpp = {r["problem"]: r for r in map(json.loads, out.splitlines())}
    print("| problem | solver | evaluations | relative error of f | median time | time ratio (scipy / jpp) |")
    print("|---|---|---|---|---|---|")
    for p in [rosenbrock(2), rosenbrock(10), rosenbrock(30)] + hs():
        s, j = run_scipy(p), jpp[p["name"]]
        rows = [j, s] + ([run_scipy(p, default_ftol=True)] if not p["cons"] else [])
        for r in rows:
            err = abs(r["objective"] - r["f_star"]) / max(1.0, abs(r["f_star"]))
            ratio = f"{r['median_us'] / j['median_us']:.1f}" if r is not j else ""
            print(f"| {p['name']} | {r['solver']} | {r['evaluations']} | {err:.1e} | {r['median_us']:.0f} µs | {ratio} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
