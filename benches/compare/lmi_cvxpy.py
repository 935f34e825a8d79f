#!/usr/bin/env python3
"""Theorem 2's decentralized observer design (Chapter 5, the reformulated LMIs of
src/estimate/design/ with a block-diagonal slack G(j), gamma minimised) in cvxpy + Clarabel,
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
problem; wncs solves a smaller equivalent one (docs/design-reformulation.md:
the output block removed by a Schur complement, inputs and states that reach nothing and the
rows of copied samples dropped), so the optimal gamma is the same. Strict inequalities are
`<< -eps I` with `--eps` (default 0, non-strict, as a cvxpy user writes `<< 0`, and as
`compare lmi --eps 0` solves ours: the margin acts on different matrices in the two forms
and moves gamma by about 3e-6 at eps = 1e-6). The check compares what each side certifies:
wncs's gamma (its exact l2 gain check, which numpy recomputes from wncs's gains to L2_RTOL)
against the exact l2 gain of cvxpy's gains Q(j) = G(j)^-1 Z(j) (numpy: period lifting and a
frequency sweep), to GAMMA_RTOL (relative); cvxpy's own mu^(1/2) is printed beside it (at the
optimum Clarabel meets the active LMIs only to its tolerances, and on the shared case its
mu^(1/2) is 4e-6 below the l2 gain its gains achieve). Times: cvxpy = problem construction + canonicalisation + solve (a fresh
cp.Problem per run), wncs = `design()` end to end (build, solve, exact l2 check), medians.

Exit status: 0 gamma and the l2 gains agree in every scenario, 1 it does not, 2 the data cannot be used.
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
from scipy import optimize

# Issue 8's target: at least this many times faster end to end, at an equal or better gamma.
TARGET_RATIO = 3.0
# Largest relative difference of the two certified gammas accepted.
GAMMA_RTOL = 1e-6
# Largest relative difference of wncs's exact l2 gain and numpy's of the same gains.
L2_RTOL = 1e-9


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
    constraints, rows, slack = [], [], []
    for j, u in enumerate(units):
        a0, a1, b0, b1 = u["a_e0"], u["a_e1"], u["b_e0"], u["b_e1"]
        ne1, nw = a0.shape[0], b0.shape[1]
        g, ng = masked_variable(u["g_mask"], f"G{j}")
        zl, nl = masked_variable(u["l_mask"], f"ZL{j}")
        zv, nv = masked_variable(u["v_mask"], f"ZV{j}")
        decisions += ng + nl + nv
        z = cp.vstack([zl, zv])
        slack.append((g, z))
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
    return cp.Problem(cp.Minimize(mu), constraints), mu, decisions, rows, slack


def solve_once(case, eps):
    t0 = time.perf_counter()
    prob, mu, decisions, rows, slack = build(case, eps)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=case["tol_gap"], tol_gap_rel=case["tol_gap"],
               tol_feas=case["tol_feas"], max_iter=case["max_iter"])
    seconds = time.perf_counter() - t0
    gains = None if mu.value is None else [np.linalg.solve(g.value, z.value) for g, z in slack]
    return {
        "gains": gains,
        "status": prob.status,
        "gamma": float(np.sqrt(max(mu.value, 0.0))) if mu.value is not None else None,
        "seconds": seconds,
        "compilation": prob.compilation_time,
        "clarabel": prob.solver_stats.solve_time,
        "iterations": prob.solver_stats.num_iters,
        "decisions": decisions,
        "lmi_rows": rows,
    }


def lifted(units, q):
    """The error system (5.22) with the gains Q(j) = [L(j); V(j)], A_e = A_e0 + Q A_e1,
    B_e = B_e0 + Q B_e1, output e (the performance index (5.23)), lifted over one period
    from unit 0: (Phi, B_L, C_L, D_L)."""
    a = [u["a_e0"] + qj @ u["a_e1"] for u, qj in zip(units, q)]
    b = [u["b_e0"] + qj @ u["b_e1"] for u, qj in zip(units, q)]
    theta, n0 = len(units), a[0].shape[1]
    phis = [np.eye(n0)]  # Phi(j, 0)
    for aj in a:
        phis.append(aj @ phis[-1])
    c_l = np.vstack(phis[:theta])
    rows = np.cumsum([0] + [p.shape[0] for p in phis[:theta]])
    b_cols, d_cols = [], []
    for i in range(theta):
        x, col = b[i], np.zeros((rows[-1], b[i].shape[1]))
        for j in range(i + 1, theta):
            col[rows[j]:rows[j + 1]] = x  # Phi(j, i+1) B(i); D(j) = 0 on the diagonal
            x = a[j] @ x
        b_cols.append(x)  # Phi(theta, i+1) B(i)
        d_cols.append(col)
    return phis[theta], np.hstack(b_cols), c_l, np.hstack(d_cols)


def l2_gain(units, q, grid=2048):
    """The exact l2 gain of the error system with gains q: the H-infinity norm of the lifted
    system, largest singular value over a uniform grid of [0, pi] and the angles of Phi's
    eigenvalues, refined by scipy's bounded scalar search around every local maximum."""
    phi, b, c, d = lifted(units, q)
    if max(abs(np.linalg.eigvals(phi))) >= 1:
        return float("inf")
    eye = np.eye(phi.shape[0])
    gain = lambda w: np.linalg.svd(c @ np.linalg.solve(np.exp(1j * w) * eye - phi, b) + d, compute_uv=False)[0]
    omegas = np.unique(np.concatenate([np.linspace(0, np.pi, grid + 1), np.abs(np.angle(np.linalg.eigvals(phi)))]))
    values = [gain(w) for w in omegas]
    best = max(values)
    last = len(omegas) - 1
    for k in range(len(omegas)):  # every local maximum of the grid, refined in its bracket
        if values[k] < values[max(k - 1, 0)] or values[k] < values[min(k + 1, last)]:
            continue
        lo, hi = omegas[max(k - 1, 0)], omegas[min(k + 1, last)]
        if hi > lo:
            found = optimize.minimize_scalar(lambda w: -gain(w), bounds=(lo, hi), method="bounded",
                                             options={"xatol": 1e-12})
            best = max(best, -found.fun)
    return best


def compare(case, runs, eps):
    """Both designs of one scenario: times, and gamma compared as what each certifies for
    its gains. cvxpy's mu^(1/2) is only as good as Clarabel's point, which meets the active
    LMIs to its tolerances, so the reference gamma is the exact l2 gain of cvxpy's gains
    (numpy, `l2_gain`); wncs's gamma is certified by its own exact l2 gain, which numpy
    recomputes from wncs's gains to L2_RTOL."""
    results = [solve_once(case, eps) for _ in range(runs)]
    last, ours = results[-1], case["ours"]
    units = case["units"]
    where = f"{case['scenario']}: ours"
    q_ours = [np.vstack([matrix(l, f"{where} l"), matrix(v, f"{where} v")]) for l, v in zip(ours["l"], ours["v"])]
    l2_ours = l2_gain(units, q_ours)
    l2_cvxpy = l2_gain(units, last["gains"]) if last["gains"] is not None else None
    g_o = ours["gamma"]
    rel = abs(l2_cvxpy - g_o) / g_o if l2_cvxpy is not None else None
    l2_rel = abs(l2_ours - ours["l2_gain"]) / ours["l2_gain"]
    seconds = statistics.median(r["seconds"] for r in results)
    ratio = seconds / ours["seconds"]
    agrees = rel is not None and rel <= GAMMA_RTOL and l2_rel <= L2_RTOL
    target = ratio >= TARGET_RATIO and l2_cvxpy is not None and g_o <= l2_cvxpy * (1 + GAMMA_RTOL)
    last = {k: v for k, v in last.items() if k != "gains"}
    return {"scenario": case["scenario"], "cvxpy": {**last, "seconds": seconds, "l2_gain": l2_cvxpy}, "wncs": ours,
            "l2_numpy": l2_ours, "l2_rel_diff": l2_rel, "gamma_rel_diff": rel, "agrees": agrees, "ratio": ratio,
            "target": target}


def verdict(ok):
    return "pass" if ok else "miss"


def print_table(rows, runs, eps):
    print(f"== Theorem 2 design (gamma minimised): wncs::estimate::design::design vs cvxpy {cp.__version__} "
          f"+ Clarabel {clarabel.__version__} (cvxpy margin {'non-strict' if eps == 0 else eps}; "
          f"medians, wncs {len(rows[0]['wncs']['seconds_all'])} runs, cvxpy {runs})")
    print("| scenario | gamma wncs (certified) | cvxpy: mu^(1/2) / l2 gain of its gains | rel. diff | "
          "wncs l2 gain: numpy's rel. diff | decisions wncs / cvxpy | LMI rows wncs / cvxpy | iterations "
          "| clarabel s wncs / cvxpy | end to end s wncs / cvxpy | ratio |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    fmt = lambda v, f: "-" if v is None else format(v, f)
    for r in rows:
        c, w = r["cvxpy"], r["wncs"]
        print(f"| {r['scenario']} | {w['gamma']:.9f} ({w['search']}) | {fmt(c['gamma'], '.9f')} ({c['status']}) / "
              f"{fmt(c['l2_gain'], '.9f')} | {fmt(r['gamma_rel_diff'], '.1e')} | {r['l2_rel_diff']:.1e} off "
              f"| {w['decisions']} / {c['decisions']} "
              f"| {sum(w['lmi_rows'])} / {sum(c['lmi_rows'])} | {w['iterations']} / {c['iterations']} "
              f"| {w['clarabel_seconds']:.3f} / {c['clarabel']:.3f} | {w['seconds']:.3f} / {c['seconds']:.3f} "
              f"| {r['ratio']:.2f}x |")
    worst = min(rows, key=lambda r: r["ratio"])
    print(f"target: Theorem 2 design at least {TARGET_RATIO:g}x faster than cvxpy + Clarabel end to end at an "
          f"equal or better gamma: {verdict(all(r['target'] for r in rows))} ({worst['ratio']:.2f}x)")
    for r in rows:
        if r["l2_rel_diff"] > L2_RTOL:
            print(f"lmi_cvxpy: {r['scenario']}: wncs's l2 gain {r['wncs']['l2_gain']} against numpy's "
                  f"{r['l2_numpy']} of the same gains: relative difference {r['l2_rel_diff']} > {L2_RTOL}",
                  file=sys.stderr)
        if r["gamma_rel_diff"] is None or r["gamma_rel_diff"] > GAMMA_RTOL:
            print(f"lmi_cvxpy: {r['scenario']}: gamma {r['wncs']['gamma']} (wncs) against {r['cvxpy']['l2_gain']} "
                  f"(the l2 gain of cvxpy's gains, {r['cvxpy']['status']}): relative difference "
                  f"{r['gamma_rel_diff']} > {GAMMA_RTOL}", file=sys.stderr)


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
    try:
        rows = [compare(c, args.repeats, args.eps) for c in cases]
    except (InputError, KeyError, TypeError, np.linalg.LinAlgError) as e:
        print(f"lmi_cvxpy: {args.dir / 'lmi.json'}: {type(e).__name__}: {e}", file=sys.stderr)
        return 2
    print_table(rows, args.repeats, args.eps)
    figures = [{"comparison": f"LMI design, {r['scenario'].removeprefix('decentralized_sensor_')}",
                "wncs_s": r["wncs"]["seconds"], "theirs_s": r["cvxpy"]["seconds"], "theirs": "cvxpy"}
               for r in rows]
    (args.dir / "figures_lmi.json").write_text(json.dumps(figures))
    return 0 if all(r["agrees"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
