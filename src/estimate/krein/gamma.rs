//! The smallest `γ` for which (4.26) holds: over a finite run and at the stationary limit.

use super::{KreinFilter, KreinModel, KreinSettings, RiccatiOutcome, Violation};
/// Smallest `γ` (to `tol`) in `[lo, hi]` for which (4.26) holds over `periods` periods,
/// by bisection on [`KreinFilter::first_violation`] (feasibility is monotone in `γ`).
/// Returns `None` if even `hi` fails; also returns the violation just below the result.
pub fn gamma_min(
    model: &KreinModel,
    settings: &KreinSettings,
    periods: u64,
    lo: f64,
    hi: f64,
    tol: f64,
) -> Option<(f64, Option<Violation>)> {
    let fails = |g: f64| KreinFilter::first_violation(model, &KreinSettings { gamma: g, ..settings.clone() }, periods);
    let g = bisect(lo, hi, tol, |g| fails(g).is_none())?;
    Some((g, fails(g - tol)))
}

/// The infinite-horizon `γ` (to `tol`): the smallest `γ` in `[lo, hi]` at which the
/// periodic Riccati recursion reaches a stationary solution (relative change per period
/// below `stationary_tol`) within `max_periods` periods without violating (4.26).
/// Above it, the conditions hold for runs of any length.
pub fn gamma_stationary(
    model: &KreinModel,
    settings: &KreinSettings,
    max_periods: u64,
    stationary_tol: f64,
    lo: f64,
    hi: f64,
    tol: f64,
) -> Option<f64> {
    bisect(lo, hi, tol, |g| {
        let s = KreinSettings { gamma: g, ..settings.clone() };
        matches!(
            KreinFilter::run_riccati(model, &s, max_periods, Some(stationary_tol)),
            RiccatiOutcome::Stationary { .. }
        )
    })
}

/// Smallest `x` in `[lo, hi]` (to `tol`) with `ok(x)`, for a monotone `ok`; `None` if
/// `ok(hi)` is false.
fn bisect(lo: f64, hi: f64, tol: f64, ok: impl Fn(f64) -> bool) -> Option<f64> {
    if !ok(hi) {
        return None;
    }
    if ok(lo) {
        return Some(lo);
    }
    let (mut lo, mut hi) = (lo, hi);
    while hi - lo > tol {
        let mid = 0.5 * (lo + hi);
        if ok(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Some(hi)
}
