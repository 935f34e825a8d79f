#!/usr/bin/env python3
"""Theorem 2's decentralized observer design (Chapter 5, the reformulated LMIs of
src/estimate/design.rs with a block-diagonal slack G(j), gamma minimised) in cvxpy + Clarabel,
written as a user would write it, against wncs on the same model (issue 8).

Reads DIR/lmi.json from `cargo bench --bench compare -- lmi --out DIR`: per scenario the error
model (5.22) per step j (A_e0, A_e1, B_e0, B_e1), the patterns of L(j), V(j) and G(j), the LMI
settings and wncs's result and times. For every step j = 0..theta-1, with Q(j) = G(j)^-1 Z(j),
the bounded-real LMI (5.25) with the slack G(j) of the reformulation,

    [P(j+1) - G - G^T   G A_e0 + Z A_e1   G B_e0 + Z B_e1   0   ]
    [*                  -P(j)             0                 I   ]
    [*                  *                 -gamma I          0   ]
    [*                  *                 *                -gamma I] << 0,   P(j) >> 0,

written as a careful user would: multiplied by gamma with P, G, Z renamed gamma P, gamma G,
gamma Z (Q unchanged) and the congruence diag(I, I, I, I/gamma), so that it is linear in
mu = gamma^2 and P is of order 1 (as printed, P ~ I/gamma ~ 1e-3 and Clarabel stops at
"optimal_inaccurate" 1e-2 off on the non-shared case):

    [P(j+1) - G - G^T   G A_e0 + Z A_e1   G B_e0 + Z B_e1   0 ]
    [*                  -P(j)             0                 I ]
    [*                  *                 -mu I             0 ]
    [*                  *                 *                 -I] << 0,   P(j) >> 0,

G(j) and Z(j) = [Z_L; Z_V] with the patterns of the data (a structured variable is a linear
map of its free entries), mu minimised, Clarabel with wncs's tolerances. This is the full
problem; wncs solves a smaller equivalent one (the module docs of src/estimate/design.rs:
the output block removed by a Schur complement, inputs and states that reach nothing and the
rows of copied samples dropped), so the optimal gamma is the same. Strict inequalities are
`<< -eps I` with `--eps` (default 0, non-strict, as a cvxpy user writes `<< 0`, and as
`compare lmi --eps 0` solves ours: the margin acts on different matrices in the two forms
and moves gamma by about 3e-6 at eps = 1e-6). The check: gamma equal to wncs's to GAMMA_RTOL
(relative). Times: cvxpy = problem construction + canonicalisation + solve (a fresh
cp.Problem per run), wncs = `design()` end to end (build, solve, exact l2 check), medians.

Exit status: 0 gamma agrees in every scenario, 1 it does not, 2 the data cannot be used.
"""

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import clarabel
import cvxpy as cp
import numpy as np
import scipy.sparse as sp

# Issue 8's target: at least this many times faster end to end, at an equal or better gamma.
TARGET_RATIO = 3.0
# Largest relative difference of the two gammas accepted.
GAMMA_RTOL = 1e-6


class InputError(Exception):
    """Data that cannot be used; the message names the file and the field."""


def matrix(obj, where):
    """A {rows, cols, data} matrix of the file (row-major) as an array."""
    try:
        return np.array(obj["data"], dtype=float).reshape(obj["rows"], obj["cols"])
    except (KeyError, TypeError, ValueError) as e:
        raise InputError(f"{where}: not a matrix ({e})") from e


def masked_variable(mask, name):
    """A matrix variable whose entries outside `mask` are fixed zeros (M @ x, x the free
    entries) and its number of free entries."""
    mask = np.asarray(mask, dtype=bool)
    rows, cols = np.nonzero(mask)
    if len(rows) == 0:
        return cp.Constant(np.zeros(mask.shape)), 0
    x = cp.Variable(len(rows), name=name)
    # column-major position of each free entry in vec(X)
    m = sp.csc_matrix((np.ones(len(rows)), (cols * mask.shape[0] + rows, np.arange(len(rows)))),
                      shape=(mask.size, len(rows)))
    return cp.reshape(m @ x, mask.shape, order="F"), len(rows)


def load(path):
    """The scenarios of DIR/lmi.json with their matrices as arrays."""
    try:
        cases = json.loads(path.read_text())
        out = []
        for c in cases:
            units = []
            for j, u in enumerate(c["units"]):
                where = f"{path}: {c['scenario']} unit {j}"
                units.append({k: matrix(u[k], f"{where} {k}") for k in
                              ("a_e0", "a_e1", "b_e0", "b_e1", "l_mask", "v_mask", "g_mask")})
            out.append({**c, "units": units})
        return out
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise InputError(f"{path}: {e}") from e


def build(case, eps):
    """The cvxpy problem of one scenario: (problem, mu = gamma^2, scalar decisions, LMI rows)."""
    units = case["units"]
    theta = len(units)
    ne = [u["a_e0"].shape[1] for u in units]  # n_e(j)
    p = [cp.Variable((n, n), symmetric=True, name=f"P{j}") for j, n in enumerate(ne)]
    mu = cp.Variable(name="mu")
    decisions = 1 + sum(n * (n + 1) // 2 for n in ne)
    constraints, rows = [], []
    for j, u in enumerate(units):
        a0, a1, b0, b1 = u["a_e0"], u["a_e1"], u["b_e0"], u["b_e1"]
        ne1, nw = a0.shape[0], b0.shape[1]
        g, ng = masked_variable(u["g_mask"], f"G{j}")
        zl, nl = masked_variable(u["l_mask"], f"ZL{j}")
        zv, nv = masked_variable(u["v_mask"], f"ZV{j}")
        decisions += ng + nl + nv
        z = cp.vstack([zl, zv])
        ga = g @ a0 + z @ a1
        gb = g @ b0 + z @ b1
        zero = np.zeros
        lmi = cp.bmat([
            [p[(j + 1) % theta] - g - g.T, ga, gb, zero((ne1, ne[j]))],
            [ga.T, -p[j], zero((ne[j], nw)), np.eye(ne[j])],
            [gb.T, zero((nw, ne[j])), -mu * np.eye(nw), zero((nw, ne[j]))],
            [zero((ne[j], ne1)), np.eye(ne[j]), zero((ne[j], nw)), -np.eye(ne[j])],
        ])
        size = ne1 + 2 * ne[j] + nw
        constraints += [p[j] >> eps * np.eye(ne[j]), lmi << -eps * np.eye(size)]
        rows += [ne[j], size]
    return cp.Problem(cp.Minimize(mu), constraints), mu, decisions, rows


def solve_once(case, eps):
    t0 = time.perf_counter()
    prob, mu, decisions, rows = build(case, eps)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=case["tol_gap"], tol_gap_rel=case["tol_gap"],
               tol_feas=case["tol_feas"], max_iter=case["max_iter"])
    return {
        "status": prob.status,
        "gamma": float(np.sqrt(max(mu.value, 0.0))) if mu.value is not None else None,
        "seconds": time.perf_counter() - t0,
        "compilation": prob.compilation_time,
        "clarabel": prob.solver_stats.solve_time,
        "iterations": prob.solver_stats.num_iters,
        "decisions": decisions,
        "lmi_rows": rows,
    }


def compare(case, runs, eps):
    results = [solve_once(case, eps) for _ in range(runs)]
    last, ours = results[-1], case["ours"]
    g_c, g_o = last["gamma"], ours["gamma"]
    rel = abs(g_c - g_o) / g_o if g_c is not None else None
    seconds = statistics.median(r["seconds"] for r in results)
    ratio = seconds / ours["seconds"]
    agrees = rel is not None and rel <= GAMMA_RTOL
    target = ratio >= TARGET_RATIO and (agrees or g_o <= g_c)
    return {"scenario": case["scenario"], "cvxpy": {**last, "seconds": seconds}, "wncs": ours,
            "gamma_rel_diff": rel, "agrees": agrees, "ratio": ratio, "target": target}


def verdict(ok):
    return "pass" if ok else "miss"


def print_table(rows, runs, eps):
    print(f"== Theorem 2 design (gamma minimised): wncs::estimate::design::design vs cvxpy {cp.__version__} "
          f"+ Clarabel {clarabel.__version__} (cvxpy margin {'non-strict' if eps == 0 else eps}; "
          f"medians, wncs {len(rows[0]['wncs']['seconds_all'])} runs, cvxpy {runs})")
    print("| scenario | gamma wncs | gamma cvxpy | rel. diff | decisions wncs / cvxpy | LMI rows wncs / cvxpy "
          "| iterations | clarabel s wncs / cvxpy | end to end s wncs / cvxpy | ratio |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    fmt = lambda v, f: "-" if v is None else format(v, f)
    for r in rows:
        c, w = r["cvxpy"], r["wncs"]
        print(f"| {r['scenario']} | {w['gamma']:.9f} ({w['search']}) | {fmt(c['gamma'], '.9f')} ({c['status']}) "
              f"| {fmt(r['gamma_rel_diff'], '.1e')} | {w['decisions']} / {c['decisions']} "
              f"| {sum(w['lmi_rows'])} / {sum(c['lmi_rows'])} | {w['iterations']} / {c['iterations']} "
              f"| {w['clarabel_seconds']:.3f} / {c['clarabel']:.3f} | {w['seconds']:.3f} / {c['seconds']:.3f} "
              f"| {r['ratio']:.2f}x |")
    worst = min(rows, key=lambda r: r["ratio"])
    print(f"target: Theorem 2 design at least {TARGET_RATIO:g}x faster than cvxpy + Clarabel end to end at an "
          f"equal or better gamma: {verdict(all(r['target'] for r in rows))} ({worst['ratio']:.2f}x)")
    for r in rows:
        if not r["agrees"]:
            print(f"lmi_cvxpy: {r['scenario']}: gamma {r['cvxpy']['gamma']} (cvxpy, {r['cvxpy']['status']}) against "
                  f"{r['wncs']['gamma']} (wncs): relative difference {r['gamma_rel_diff']} > {GAMMA_RTOL}",
                  file=sys.stderr)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dir", type=Path, help="directory `compare lmi --out` wrote")
    parser.add_argument("--repeats", type=int, default=3, help="timed cvxpy runs per scenario (default 3)")
    parser.add_argument("--eps", type=float, default=0.0,
                        help="margin of the strict LMIs, << -eps I (default 0: non-strict)")
    args = parser.parse_args()
    if args.repeats < 1 or args.eps < 0:
        parser.error("--repeats must be at least 1 and --eps at least 0")
    try:
        cases = load(args.dir / "lmi.json")
    except InputError as e:
        print(f"lmi_cvxpy: {e}", file=sys.stderr)
        return 2
    if not cases:
        print(f"lmi_cvxpy: {args.dir / 'lmi.json'}: no scenario", file=sys.stderr)
        return 2
    rows = [compare(c, args.repeats, args.eps) for c in cases]
    print_table(rows, args.repeats, args.eps)
    figures = [{"comparison": f"LMI design, {r['scenario'].removeprefix('decentralized_sensor_')}",
                "wncs_s": r["wncs"]["seconds"], "theirs_s": r["cvxpy"]["seconds"], "theirs": "cvxpy + Clarabel"}
               for r in rows]
    (args.dir / "figures_lmi.json").write_text(json.dumps(figures))
    return 0 if all(r["agrees"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
