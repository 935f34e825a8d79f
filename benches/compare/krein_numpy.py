"""The centralized Krein-space fault estimators in numpy/scipy, written from the thesis as a
user would write them, run against wncs on the same model and data (issue 8).

Reads the cases that `cargo bench --bench compare -- krein --out DIR` wrote
(DIR/krein.json: Algorithm 1 on the integrated model (3.26); DIR/krein_augmented.json: the
fault-augmented estimator, DESIGN.md section 8 reading 8), runs the recursion below on each
case's model and record, checks that wncs's fault estimates agree with it to TOLERANCE at
every step, times itself (median over runs of the whole record) and prints the section of
the `scripts/compare` table. Usage: krein_numpy.py DIR [--repeats N].

For the theta-periodic model of a case (unit j = step mod theta, period k = step div theta)

    z(k, j+1) = A z + B u + g + G eta,   y(k, j) = H z + J eta,   s(k, j) = L z + T eta,

with the known input by superposition (4.10)-(4.11) (x_u carries the response to u and g,
x_d is estimated from y - H x_u), one step is (4.15)-(4.25):

    Theta = H P H' + J J',   S = H P L' + J T',   Xi = L P L' + T T' - gamma^2 I - S' Theta^-1 S
    s_hat = L (x_u + x_d) + S' Theta^-1 e,            e = y - H x_u - H x_d    (4.17), (4.19)
    N = A P H' + G J',   K = N Theta^-1,   W = A P L' + G T' - K S             (4.25)
    x_d+ = A x_d + K e,   x_u+ = A x_u + B u + g                               (4.23)
    P+ = A P A' + G G' - K N' + W (-Xi)^-1 W'                                  (4.24)

on the rows of y delivered at the step (lost rows are dropped for the step, reading 6). The
conditions (4.26) are handled as src/estimate/krein/mod.rs documents: Theta not positive
definite drops the rows with a non-positive pivot for the step; Xi not negative definite
raises gamma to sqrt(gamma^2 + lambda_max(Xi) + delta), delta = 1e-9 max(1, gamma^2).
P(k, 0) = Pi0 at every period start with the reset_per_period horizon (reading 7).

Exit status: 0 the estimates agree, 1 they do not, 2 a case file cannot be used.
"""

import argparse
import json
import math
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.linalg as sla

# Largest |f_hat(wncs) - f_hat(numpy)| (model units) accepted at any step and channel.
TOLERANCE = 1e-9
# Issue 8's targets for one step of Algorithm 1 (the `krein` case).
TARGET_ESTIMATOR = "krein"
TARGET_RATIO = 50.0
TARGET_US = 5.0
# A pivot of Theta counts as positive above this times max(1, largest diagonal entry).
PIVOT_TOL = 1e-12
CASES = ("krein", "krein_augmented")


class InputError(Exception):
    """A case file that cannot be used; the message names the file and the field."""


@dataclass
class Unit:
    """Unit j of the estimation model: A(j), B(j), g(j), G(j), H(j), J(j), L(j), T(j) and
    the fault channel of each row of L(j)."""

    a: np.ndarray
    b: np.ndarray
    g: np.ndarray
    gw: np.ndarray
    h: np.ndarray
    j: np.ndarray
    l: np.ndarray
    t: np.ndarray
    targets: list


@dataclass
class Case:
    """One estimator on one record, with wncs's estimates and time."""

    path: Path
    estimator: str
    scenario: str
    channels: list
    units: list
    gamma: float
    pi0: np.ndarray
    z0: np.ndarray
    reset_per_period: bool
    y: list
    u: list
    ours_f_hat: np.ndarray
    ours_us: float
    ours_repeats: int
    ours_violations: tuple


def field(obj, name, where):
    if not isinstance(obj, dict) or name not in obj:
        raise InputError(f"{where}: missing field {name!r}")
    return obj[name]


def matrix(obj, where, shape=None):
    """A {rows, cols, data (row-major)} matrix of finite numbers, of `shape` if given."""
    rows, cols, data = (field(obj, k, where) for k in ("rows", "cols", "data"))
    try:
        m = np.array(data, dtype=float).reshape(rows, cols)
    except (TypeError, ValueError) as e:
        raise InputError(f"{where}: not a {rows}x{cols} matrix of numbers ({e})") from None
    if not np.isfinite(m).all():
        raise InputError(f"{where}: entries not finite")
    if shape is not None and m.shape != shape:
        raise InputError(f"{where}: {m.shape[0]}x{m.shape[1]}, expected {shape[0]}x{shape[1]}")
    return m


def vector(obj, where, size, allow_null=False):
    """A list of `size` finite numbers (or nulls where allowed)."""
    if not isinstance(obj, list) or len(obj) != size:
        raise InputError(f"{where}: expected a list of {size} numbers")
    for v in obj:
        ok = (v is None and allow_null) or (isinstance(v, (int, float)) and math.isfinite(v))
        if not ok:
            raise InputError(f"{where}: {v!r} is not a finite number")
    return obj if allow_null else np.array(obj, dtype=float)


def load_case(path):
    """Reads and checks DIR/<estimator>.json as `compare krein` writes it."""
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise InputError(f"{path}: {e}") from None
    p = str(path)
    units = []
    for j, obj in enumerate(field(doc, "units", p)):
        w = f"{p}: units[{j}]"
        a, b, gw, h, j_, l, t = (matrix(field(obj, k, w), f"{w}.{k}") for k in ("a", "b", "gw", "h", "j", "l", "t"))
        targets = field(obj, "targets", w)
        n, rows, inputs, fault_rows = a.shape[0], h.shape[0], gw.shape[1], len(targets)
        for name, m, shape in [
            ("a", a, (n, n)),
            ("b", b, (n, b.shape[1])),
            ("gw", gw, (n, inputs)),
            ("h", h, (rows, n)),
            ("j", j_, (rows, inputs)),
            ("l", l, (fault_rows, n)),
            ("t", t, (fault_rows, inputs)),
        ]:
            if m.shape != shape:
                raise InputError(f"{w}.{name}: {m.shape[0]}x{m.shape[1]}, expected {shape[0]}x{shape[1]}")
        g = vector(field(obj, "g", w), f"{w}.g", n)
        units.append(Unit(a=a, b=b, g=g, gw=gw, h=h, j=j_, l=l, t=t, targets=targets))
    if not units:
        raise InputError(f"{p}: units: empty")
    n = units[0].a.shape[0]
    channels = field(doc, "channels", p)
    if any(not 0 <= c < len(channels) for u in units for c in u.targets):
        raise InputError(f"{p}: units: a target outside the {len(channels)} channels")
    settings = field(doc, "settings", p)
    horizon = field(settings, "horizon", f"{p}: settings")
    if horizon not in ("continuous", "reset_per_period"):
        raise InputError(f"{p}: settings.horizon: {horizon!r} is neither continuous nor reset_per_period")
    y, u = field(doc, "y", p), field(doc, "u", p)
    if not isinstance(y, list) or not isinstance(u, list) or len(y) != len(u):
        raise InputError(f"{p}: y and u: lists of one entry per step expected")
    theta = len(units)
    y = [vector(v, f"{p}: y[{i}]", units[i % theta].h.shape[0], allow_null=True) for i, v in enumerate(y)]
    u = [vector(v, f"{p}: u[{i}]", units[i % theta].b.shape[1]) for i, v in enumerate(u)]
    ours = field(doc, "ours", p)
    f_hat = field(ours, "f_hat", f"{p}: ours")
    if not isinstance(f_hat, list) or len(f_hat) != len(y):
        raise InputError(f"{p}: ours.f_hat: one entry per step expected")
    return Case(
        path=path,
        estimator=field(doc, "estimator", p),
        scenario=field(doc, "scenario", p),
        channels=channels,
        units=units,
        gamma=float(field(settings, "gamma", f"{p}: settings")),
        pi0=matrix(field(settings, "pi0", f"{p}: settings"), f"{p}: settings.pi0", (n, n)),
        z0=vector(field(settings, "z0", f"{p}: settings"), f"{p}: settings.z0", n),
        reset_per_period=horizon == "reset_per_period",
        y=y,
        u=u,
        ours_f_hat=np.array(
            [vector(f, f"{p}: ours.f_hat[{i}]", len(channels)) for i, f in enumerate(f_hat)]
        ).reshape(len(y), len(channels)),
        ours_us=float(field(ours, "us_per_step", f"{p}: ours")),
        ours_repeats=int(field(ours, "repeats", f"{p}: ours")),
        ours_violations=(
            int(field(ours, "theta_violations", f"{p}: ours")),
            int(field(ours, "xi_violations", f"{p}: ours")),
        ),
    )


def cholesky(m):
    """The Cholesky factor of m for cho_solve, or None if m is not positive definite."""
    try:
        return sla.cho_factor(m, lower=True)
    except np.linalg.LinAlgError:
        return None


def run(case):
    """The estimator over the case's record: f_hat per step (every channel; channels not
    estimated at a step keep their last value) and the number of steps at which Theta > 0
    and Xi < 0 failed."""
    theta = len(case.units)
    P = case.pi0.copy()
    x_d = case.z0.copy()
    x_u = np.zeros_like(case.z0)
    f_hat = np.zeros(len(case.channels))
    out = np.empty((len(case.y), f_hat.size))
    theta_violations = xi_violations = 0
    for step, (y, u) in enumerate(zip(case.y, case.u)):
        k, j = divmod(step, theta)
        if j == 0 and k > 0 and case.reset_per_period:
            P = case.pi0.copy()
        m = case.units[j]
        A, G, L, T = m.a, m.gw, m.l, m.t
        # The delivered rows; while Theta is not positive definite, drop those with a
        # non-positive pivot (all of them if none is).
        rows = [r for r, v in enumerate(y) if v is not None]
        dropped = False
        while True:
            H, J = m.h[rows], m.j[rows]
            Theta = H @ P @ H.T + J @ J.T
            c_theta = cholesky(Theta)
            if c_theta is not None:
                break
            scale = max(np.abs(np.diag(Theta)).max(), 1.0)
            keep = [r for i, r in enumerate(rows) if Theta[i, i] > PIVOT_TOL * scale]
            rows = keep if len(keep) < len(rows) else []
            dropped = True
        theta_violations += dropped
        e = np.array([y[r] for r in rows]) - H @ x_u - H @ x_d

        # Xi < 0, or the smallest gamma' > gamma with Xi(gamma') <= -delta I.
        S = H @ P @ L.T + J @ T.T
        gamma = case.gamma
        Xi = L @ P @ L.T + T @ T.T - gamma**2 * np.eye(L.shape[0]) - S.T @ sla.cho_solve(c_theta, S)
        if Xi.size:
            xi_max = np.linalg.eigvalsh(Xi)[-1]
            if not xi_max < 0:
                xi_violations += 1
                raised = math.sqrt(gamma**2 + xi_max + 1e-9 * max(gamma**2, 1.0))
                Xi -= (raised**2 - gamma**2) * np.eye(L.shape[0])

        s_hat = L @ (x_u + x_d) + S.T @ sla.cho_solve(c_theta, e)
        f_hat[m.targets] = s_hat
        out[step] = f_hat

        N = A @ P @ H.T + G @ J.T
        K = sla.cho_solve(c_theta, N.T).T
        W = A @ P @ L.T + G @ T.T - K @ S
        P_next = A @ P @ A.T + G @ G.T - K @ N.T
        c_xi = cholesky(-Xi)
        if c_xi is not None:
            P_next += W @ sla.cho_solve(c_xi, W.T)
        P = (P_next + P_next.T) / 2
        x_d = A @ x_d + K @ e
        x_u = A @ x_u + m.b @ u + m.g
    return out, (theta_violations, xi_violations)


@dataclass
class Result:
    """numpy against wncs on one case: numpy's median time per step, the largest difference
    of the fault estimates (and its step), numpy's counts of violated conditions."""

    case: Case
    numpy_us: float
    repeats: int
    max_diff: float
    worst_step: int
    violations: tuple

    @property
    def agrees(self):
        return self.max_diff <= TOLERANCE


def compare(case, repeats):
    """Runs the case `repeats` times: the estimates of the first run against wncs's, the
    median time per step over all runs."""
    times, f_hat, violations = [], None, None
    for _ in range(repeats):
        start = time.perf_counter()
        f_hat, violations = run(case)
        times.append((time.perf_counter() - start) * 1e6 / len(case.y))
    diff = np.abs(f_hat - case.ours_f_hat)
    # A NaN on either side is a disagreement, not a small difference.
    diff[np.isnan(diff)] = np.inf
    worst = int(np.argmax(diff.max(axis=1))) if diff.size else 0
    return Result(case, statistics.median(times), repeats, float(diff.max(initial=0.0)), worst, violations)


def print_table(results):
    first = results[0].case
    steps = len(first.y)
    rows = sum(len(y) for y in first.y)
    lost = sum(v is None for y in first.y for v in y)
    print(
        f"== Centralized estimators: wncs (Rust) vs numpy/scipy, {steps} steps "
        f"({steps // len(first.units)} periods) of {first.scenario}, same model and record"
    )
    print(
        f"{'estimator':<16}  {'states':>6}  {'ours us/step':>12}  {'numpy us/step':>13}  {'ratio':>6}  "
        f"{'max |f_hat diff|':>16}  {'at step':>7}  agree (<= {TOLERANCE:g})"
    )
    for r in results:
        print(
            f"{r.case.estimator:<16}  {r.case.z0.size:>6}  {r.case.ours_us:>12.2f}  {r.numpy_us:>13.2f}  "
            f"{r.numpy_us / r.case.ours_us:>5.1f}x  {r.max_diff:>16.2e}  {r.worst_step:>7}  "
            f"{'yes' if r.agrees else 'NO'}"
        )
    print(
        f"medians of {first.ours_repeats} runs (ours) and {results[0].repeats} runs (numpy) of the whole record; "
        f"{lost} of {rows} rows lost"
    )
    for r in results:
        print(
            f"steps with Theta > 0 / Xi < 0 violated, {r.case.estimator}: "
            f"numpy {r.violations[0]}/{r.violations[1]}, ours {r.case.ours_violations[0]}/{r.case.ours_violations[1]}"
        )
    for r in results:
        if r.case.estimator != TARGET_ESTIMATOR:
            continue
        ratio = r.numpy_us / r.case.ours_us
        name = f"centralized step (Algorithm 1, {r.case.z0.size} states)"
        fast, short = ratio >= TARGET_RATIO, r.case.ours_us < TARGET_US
        print(f"target: {name} at least {TARGET_RATIO:g}x faster than numpy: {verdict(fast)} ({ratio:.1f}x)")
        print(f"target: {name} under {TARGET_US:g} us: {verdict(short)} ({r.case.ours_us:.2f} us)")


def verdict(ok):
    return "pass" if ok else "miss"


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dir", type=Path, help="directory `compare krein --out` wrote")
    parser.add_argument("--repeats", type=int, default=5, help="timed runs of the whole record (default 5)")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error("--repeats must be at least 1")
    try:
        results = [compare(load_case(args.dir / f"{name}.json"), args.repeats) for name in CASES]
    except InputError as e:
        print(f"krein_numpy: {e}", file=sys.stderr)
        return 2
    print_table(results)
    figures = [{"comparison": f"{'Algorithm 1' if r.case.estimator == 'krein' else 'augmented'} step", "wncs_s": r.case.ours_us * 1e-6,
                "theirs_s": r.numpy_us * 1e-6, "theirs": "numpy"} for r in results]
    (args.dir / "figures_krein.json").write_text(json.dumps(figures))
    return 0 if all(r.agrees for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
