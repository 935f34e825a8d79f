#!/usr/bin/env python3
"""Theorem 2's reformulated LMI design (sensor faults, gamma minimised) in cvxpy + Clarabel,
against wncs's `estimate::design::design` on the same model.

The problem data come from the Rust side:

    cargo bench --bench design_compare -- --out target/design_compare.json
    python benches/compare/lmi_cvxpy.py target/design_compare.json

(`design_compare` writes A_e0, A_e1, B_e0, B_e1 of (5.22), the gain patterns and the slack
pattern per step j, the LMI settings and wncs's result and times.) This script writes the
LMI of `src/estimate/design.rs` ("The reformulation") as a user would from those matrices:
for every step j = 0..theta-1, with Q(j) = G(j)^-1 Z(j),

    [P(j+1) - G - G^T   G A_e0 + Z A_e1   G B_e0 + Z B_e1   0   ]
    [*                  -P(j)             0                 I   ]
    [*                  *                 -gamma I          0   ]
    [*                  *                 *                -gamma I] << 0,   P(j) >> 0,

G(j) and Z(j) = [Z_L; Z_V] with the patterns of the data (a structured variable is a
linear map of its free entries), strict inequalities as `<< -eps I` with wncs's eps, gamma
minimised, clarabel with wncs's tolerances. It checks that gamma equals wncs's to 1e-6
(relative), evaluates every LMI at cvxpy's point (largest eigenvalue; wncs certifies its
gains by the exact l2 gain instead), and reports end-to-end times: cvxpy = problem
construction + canonicalisation + solve (a fresh cp.Problem per run), wncs = `design()`
end to end (build, solve, exact verification), the minimum over the runs of each. The
target: "Theorem 2 design for the three-tank at least 3x faster than cvxpy + Clarabel end
to end, at an equal or better gamma".

Output: a markdown table, then one line `RESULT <json>` for a driver (and --json-out FILE).
"""

import argparse
import json
import sys
import time

import clarabel
import cvxpy as cp
import numpy as np
import scipy.sparse as sp

TARGET_RATIO = 3.0
GAMMA_RTOL = 1e-6


def masked_variable(mask, name):
    """A matrix variable whose entries outside `mask` are fixed zeros: M @ x, x the free entries."""
    mask = np.asarray(mask, dtype=bool)
    rows, cols = np.nonzero(mask)
    if len(rows) == 0:
        return cp.Constant(np.zeros(mask.shape)), None
    x = cp.Variable(len(rows), name=name)
    # column-major position of each free entry in vec(X)
    m = sp.csc_matrix((np.ones(len(rows)), (cols * mask.shape[0] + rows, np.arange(len(rows)))),
                      shape=(mask.size, len(rows)))
    return cp.reshape(m @ x, mask.shape, order="F"), x


def build(scenario):
    """The cvxpy problem of one scenario: (problem, gamma, [(P, G, Z)] per j)."""
    units = scenario["units"]
    theta = len(units)
    eps = scenario["eps"]
    a0 = [np.array(u["a_e0"]) for u in units]
    ne = [a.shape[1] for a in a0]  # n_e(j)
    p = [cp.Variable((ne[j], ne[j]), symmetric=True, name=f"P{j}") for j in range(theta)]
    gamma = cp.Variable(name="gamma")
    constraints, blocks = [], []
    for j, u in enumerate(units):
        a1, b0, b1 = (np.array(u[k]) for k in ("a_e1", "b_e0", "b_e1"))
        ne1, nw = a0[j].shape[0], b0.shape[1]
        g, _ = masked_variable(u["g_mask"], f"G{j}")
        zl, _ = masked_variable(u["l_mask"], f"ZL{j}")
        zv, _ = masked_variable(u["v_mask"], f"ZV{j}")
        z = cp.vstack([zl, zv])
        pn = p[(j + 1) % theta]
        top = pn - g - g.T
        ga = g @ a0[j] + z @ a1
        gb = g @ b0 + z @ b1
        zero = np.zeros
        lmi = cp.bmat([
            [top, ga, gb, zero((ne1, ne[j]))],
            [ga.T, -p[j], zero((ne[j], nw)), np.eye(ne[j])],
            [gb.T, zero((nw, ne[j])), -gamma * np.eye(nw), zero((nw, ne[j]))],
            [zero((ne[j], ne1)), np.eye(ne[j]), zero((ne[j], nw)), -gamma * np.eye(ne[j])],
        ])
        size = ne1 + 2 * ne[j] + nw
        constraints += [p[j] >> eps * np.eye(ne[j]), lmi << -eps * np.eye(size)]
        blocks.append((lmi, g, z))
    return cp.Problem(cp.Minimize(gamma), constraints), gamma, blocks


def solve_once(scenario):
    t0 = time.perf_counter()
    prob, gamma, blocks = build(scenario)
    t_built = time.perf_counter()
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=scenario["tol_gap"], tol_gap_rel=scenario["tol_gap"],
               tol_feas=scenario["tol_feas"], max_iter=200)
    t_end = time.perf_counter()
    margins = [float(np.linalg.eigvalsh((lmi.value + lmi.value.T) / 2).max()) for lmi, _, _ in blocks] \
        if prob.status in ("optimal", "optimal_inaccurate") else []
    return {
        "status": prob.status,
        "gamma": float(gamma.value) if gamma.value is not None else None,
        "seconds": t_end - t0,
        "construction": t_built - t0,
        "compilation": prob.compilation_time,
        "clarabel": prob.solver_stats.solve_time,
        "iterations": prob.solver_stats.num_iters,
        "variables": sum(v.size for v in prob.variables()),
        "worst_margin": max(margins) if margins else None,
    }


def compare(scenario, runs):
    results = [solve_once(scenario) for _ in range(runs)]
    best = min(results, key=lambda r: r["seconds"])
    ours = scenario["ours"]
    g_c, g_o = best["gamma"], ours.get("gamma")
    rel = abs(g_c - g_o) / g_o if g_c is not None and g_o is not None else None
    ratio = best["seconds"] / ours["seconds_min"] if ours["seconds_min"] > 0 else None
    gamma_ok = g_o is not None and g_c is not None and (rel <= GAMMA_RTOL or g_o <= g_c)
    return {
        "scenario": scenario["name"],
        "cvxpy": {**best, "seconds_all": [r["seconds"] for r in results]},
        "wncs": {k: ours[k] for k in ("status", "gamma", "search", "l2_gain", "worst_margin", "solves",
                                      "seconds_min", "seconds_median", "phases")},
        "gamma_rel_diff": rel,
        "gamma_equal": rel is not None and rel <= GAMMA_RTOL,
        "ratio": ratio,
        "target": "pass" if ratio is not None and ratio >= TARGET_RATIO and gamma_ok else "miss",
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("data", help="JSON written by `cargo bench --bench design_compare`")
    ap.add_argument("--runs", type=int, default=3, help="cvxpy runs per scenario (min is reported)")
    ap.add_argument("--all", action="store_true", help="every scenario of the file, not only sensor faults")
    ap.add_argument("--eps", type=float, help="margin of the strict LMIs (default: wncs's eps from the data)")
    ap.add_argument("--json-out", help="write the results here too")
    args = ap.parse_args()
    with open(args.data) as f:
        data = json.load(f)
    chosen = [s for s in data["scenarios"] if args.all or (s.get("case") or "").startswith("Sensor")]
    if args.eps is not None:
        chosen = [{**s, "eps": args.eps} for s in chosen]
    if not chosen:
        sys.exit(f"{args.data}: no sensor-fault scenario (use --all)")
    rows = [compare(s, args.runs) for s in chosen]
    print(f"cvxpy {cp.__version__}, clarabel {clarabel.__version__}, numpy {np.__version__}; "
          f"wncs runs {data['runs']}, cvxpy runs {args.runs} (min times)")
    print()
    print("| scenario | gamma wncs | gamma cvxpy | rel. diff | wncs s | cvxpy s (build / compile / clarabel) "
          "| ratio | target |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    fmt = lambda v, f: "-" if v is None else format(v, f)
    for r in rows:
        c, w = r["cvxpy"], r["wncs"]
        print(f"| {r['scenario']} | {fmt(w['gamma'], '.6f')} ({w['search']}) | {fmt(c['gamma'], '.6f')} ({c['status']}) "
              f"| {fmt(r['gamma_rel_diff'], '.1e')} | {w['seconds_min']:.3f} "
              f"| {c['seconds']:.3f} ({c['construction']:.3f} / {c['compilation']:.3f} / {c['clarabel']:.3f}) "
              f"| {fmt(r['ratio'], '.2f')}x | {r['target']} |")
    print()
    print(f"target: Theorem 2 design for the three-tank at least {TARGET_RATIO:g}x faster than cvxpy + Clarabel "
          f"end to end, at an equal or better gamma: "
          f"{'pass' if all(r['target'] == 'pass' for r in rows) else 'miss'}")
    summary = {"benchmark": "lmi_cvxpy", "target_ratio": TARGET_RATIO, "gamma_rtol": GAMMA_RTOL,
               "versions": {"cvxpy": cp.__version__, "clarabel": clarabel.__version__, "numpy": np.__version__},
               "results": rows}
    if args.json_out:
        with open(args.json_out, "w") as f:
            json.dump(summary, f, indent=1)
    print("RESULT " + json.dumps(summary))


if __name__ == "__main__":
    main()
