//! Solving a problem with clarabel, and the check in `f64` of every LMI at the point.

use super::expr::{MatrixVar, ScalarVar, Term};
use super::problem::{offsets, Lmi, Problem, Sense};
use super::svec;
use super::{Certificate, LmiError, LmiSettings};
use crate::estimate::dense::symmetric_eigenvalues;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::DMatrix;
use std::time::Instant;

/// The result of checking one LMI at a solution, in the negative form `G(x) <= 0`.
#[derive(Debug, Clone, PartialEq)]
pub struct LmiCheck {
    /// The LMI's name.
    pub name: String,
    /// Its sense.
    pub sense: Sense,
    /// Its size `m` (`F(x)` is `m x m`).
    pub size: usize,
    /// `lambda_max(G(x))`, `G = F` for `<<`/`<=` and `G = -F` for `>>`/`>=`: below 0 by
    /// about `eps` for a strict LMI, about 0 for an active non-strict one.
    pub max_eigenvalue: f64,
    /// The limit it is held to: 0 (strictly) for a strict LMI, `check_tol max(1, ||G(x)||_2)`
    /// for a non-strict one; in feasp `t + check_tol max(1, ||G(x)||_2)` for a strict one.
    pub limit: f64,
    /// Whether `max_eigenvalue` meets `limit` (always, in a [`Problem::solve`] answer).
    pub holds: bool,
}

/// What a solve did: clarabel's status, effort and the checks of every LMI.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// clarabel's status (`Solved` or `AlmostSolved`).
    pub status: String,
    /// clarabel's interior-point iterations.
    pub iterations: u32,
    /// clarabel's own time, set-up (including chordal decomposition) and solve, seconds.
    pub solve_time: f64,
    /// Wall-clock time of the whole call: conic data, clarabel, check, seconds.
    pub total_time: f64,
    /// `c^T x` at the solution, in `f64` (`t` in feasp).
    pub objective: f64,
    /// The worst margin `max_k lambda_max(G_k(x))`, the most positive largest eigenvalue
    /// over all LMIs (negative form).
    pub worst_margin: f64,
    /// Number of scalar decisions of the problem ([`Problem::decisions`]; without feasp's `t`).
    pub decisions: usize,
    /// One check per LMI, in the order of [`Problem::constrain`].
    pub checks: Vec<LmiCheck>,
    /// The orders of the PSD cones clarabel solved, largest first: those of the LMIs
    /// (`m > 1`) where it kept them whole, the cliques of its chordal decomposition (after
    /// merging) where their aggregate sparsity let it split them.
    pub cones: Vec<usize>,
}

/// A verified solution: the value of every variable, the LMI multipliers and the
/// [`Report`].
#[derive(Debug, Clone)]
pub struct Solution {
    problem: u64,
    values: Vec<DMatrix<f64>>,
    x: Vec<f64>,
    multipliers: Vec<DMatrix<f64>>,
    /// The solve report.
    pub report: Report,
}

impl Solution {
    /// The value of a matrix variable; entries outside its mask are exactly 0.
    ///
    /// # Panics
    /// If `x` is not a variable of the solved problem.
    pub fn value(&self, x: MatrixVar) -> &DMatrix<f64> {
        let v = self.values.get(x.id).filter(|v| x.problem == self.problem && v.shape() == (x.rows, x.cols));
        v.unwrap_or_else(|| panic!("Solution::value: {x:?} is not a variable of this problem"))
    }

    /// The value of a scalar variable.
    ///
    /// # Panics
    /// If `s` is not a variable of the solved problem.
    pub fn scalar(&self, s: ScalarVar) -> f64 {
        let v = self.values.get(s.id).filter(|v| s.problem == self.problem && v.shape() == (1, 1));
        v.unwrap_or_else(|| panic!("Solution::scalar: {s:?} is not a variable of this problem"))[(0, 0)]
    }

    /// The decision vector `x` (every free entry of every variable, in order of creation;
    /// symmetric variables by their upper triangle column by column).
    pub fn x(&self) -> &[f64] {
        &self.x
    }

    /// The multiplier `Z_k >= 0` of LMI `k` (the index [`Problem::constrain`] returned),
    /// the dual variable of `G_k(x) <= -eps I`: complementary, `tr(Z_k (G_k(x) + eps I)) = 0`,
    /// and stationary, `c_i + sum_k tr(Z_k G_k,i) = 0` for every decision `x_i`.
    ///
    /// # Panics
    /// If `k` is not the index of an LMI.
    pub fn multiplier(&self, k: usize) -> &DMatrix<f64> {
        &self.multipliers[k]
    }
}

/// The result of [`Problem::feasp`]: `t_min` and the point attaining it.
#[derive(Debug, Clone)]
pub struct Feasp {
    /// `max_k lambda_max(G_k(x))` over the strict LMIs at the returned `x`, evaluated in
    /// `f64`: `t_min < 0` means every strict LMI holds there; `t_min > 0` that they are
    /// infeasible (within the radius [`LmiSettings::feasp_radius`]).
    pub t_min: f64,
    /// The point; its report's `objective` is clarabel's `t`.
    pub solution: Solution,
}

impl Feasp {
    /// `t_min < 0`: the strict LMIs hold at [`Feasp::solution`] (and the non-strict ones
    /// passed their check).
    pub fn feasible(&self) -> bool {
        self.t_min < 0.0
    }
}

/// The conic data `min c^T x s.t. A x + s = b, s in K` of a problem.
pub(super) struct Conic {
    pub(super) a: CscMatrix<f64>,
    pub(super) b: Vec<f64>,
    pub(super) c: Vec<f64>,
    pub(super) cones: Vec<SupportedConeT<f64>>,
    /// First row of each LMI's cone.
    pub(super) rows: Vec<usize>,
}

impl Problem {
    /// The conic data; with `feasp`, decision `t` is appended at index `n`.
    ///
    /// Solve: `s_k = svec(-G_k(x) - eps I)` (strict) or `svec(-G_k(x))`, so `A` holds
    /// `svec(G_k,i)` in column `i` and `b_k = svec(-G_k,0 - eps I)`. Feasp: strict LMIs
    /// become `s_k = svec(-G_k(x) + t I)` (column `t` holds `-svec(I)`) and the radius adds
    /// `(R, x) in SOC`: rows `R` in `b` and `-I` in `A`.
    pub(super) fn conic(&self, settings: &LmiSettings, feasp: bool) -> Conic {
        let n = self.n + usize::from(feasp);
        let (mut triplets, mut b, mut cones, mut rows) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for lmi in &self.lmis {
            let (m, row) = (lmi.size(), b.len());
            let mut g0 = lmi.constant.clone();
            if lmi.sense.strict() && !feasp {
                for d in 0..m {
                    g0[(d, d)] += settings.eps;
                }
            }
            b.extend(svec::svec(&(-g0)));
            triplets.extend(lmi.coefs.iter().map(|&(k, p, v)| (row + p, k, v)));
            if lmi.sense.strict() && feasp {
                triplets.extend((0..m).map(|d| (row + svec::index(d, d), self.n, -1.0)));
            }
            // A 1x1 LMI is a scalar inequality s >= 0: the same one-entry layout.
            cones.push(if m == 1 { SupportedConeT::NonnegativeConeT(1) } else { SupportedConeT::PSDTriangleConeT(m) });
            rows.push(row);
        }
        if feasp && settings.feasp_radius.is_finite() {
            let row = b.len();
            b.push(settings.feasp_radius);
            b.extend(std::iter::repeat_n(0.0, self.n));
            triplets.extend((0..self.n).map(|i| (row + 1 + i, i, -1.0)));
            cones.push(SupportedConeT::SecondOrderConeT(self.n + 1));
        }
        let mut c = vec![0.0; n];
        if feasp {
            c[self.n] = 1.0;
        } else {
            for &(k, w) in &self.objective {
                c[k] += w;
            }
        }
        Conic { a: csc(b.len(), n, triplets), b, c, cones, rows }
    }

    /// `G(x)` of an LMI, evaluated from its block expressions (independently of the conic
    /// data) with the variables' values.
    pub(super) fn evaluate(&self, lmi: &Lmi, values: &[DMatrix<f64>]) -> DMatrix<f64> {
        let off = offsets(&lmi.sizes);
        let m = lmi.size();
        let mut f = DMatrix::zeros(m, m);
        for &(i, j, ref e) in &lmi.blocks {
            let (ri, cj) = (lmi.sizes[i], lmi.sizes[j]);
            let mut v = DMatrix::zeros(ri, cj);
            for term in &e.terms {
                match term {
                    Term::Constant(c) => v += c,
                    Term::Scalar { var, coef } => v += coef * values[var.id][(0, 0)],
                    Term::Matrix { left, var, right, transposed } => {
                        let x = &values[var.id];
                        v += if *transposed { left * x.transpose() * right } else { left * x * right };
                    }
                }
            }
            if i == j {
                f.view_mut((off[i], off[i]), (ri, ri)).copy_from(&((&v + v.transpose()) * 0.5));
            } else {
                f.view_mut((off[i], off[j]), (ri, cj)).copy_from(&v);
                f.view_mut((off[j], off[i]), (cj, ri)).copy_from(&v.transpose());
            }
        }
        f * lmi.sense.sign()
    }

    /// Solves `min c^T x` subject to the LMIs and returns the verified solution.
    ///
    /// # Errors
    /// [`LmiError::Settings`]; [`LmiError::Infeasible`] on a (reduced-accuracy) primal or
    /// dual infeasibility certificate; [`LmiError::Unknown`] on `NumericalError`,
    /// `InsufficientProgress`, `MaxIterations`, `MaxTime` or a non-finite point;
    /// [`LmiError::Verification`] if clarabel reports a solution that fails the eigenvalue
    /// check ([`LmiSettings::check_tol`]).
    pub fn solve(&self, settings: &LmiSettings) -> Result<Solution, LmiError> {
        let solution = self.solve_unchecked(settings)?;
        verdict(&solution.report.checks, &solution.report.status)?;
        Ok(solution)
    }

    /// [`Problem::solve`] without the verdict of the eigenvalue check: clarabel's point
    /// (`Solved` or `AlmostSolved`) with the check of every LMI in its report, passed or
    /// not ([`LmiCheck::holds`]), for a caller that certifies the point by other means (the
    /// design's exact l2 gain). An LMI whose entries span many orders of magnitude can
    /// miss its margin `eps` by clarabel's absolute error, which grows with `||x||`.
    ///
    /// # Errors
    /// As [`Problem::solve`], except [`LmiError::Verification`].
    pub fn solve_unchecked(&self, settings: &LmiSettings) -> Result<Solution, LmiError> {
        self.unchecked(settings, false)
    }

    /// [`Problem::solve_unchecked`] that also returns clarabel's last iterate where it
    /// stopped short of its tolerances (`InsufficientProgress`, `NumericalError`,
    /// `MaxIterations`, `MaxTime`; [`Report::status`] says which), for a caller whose own
    /// check decides: near an optimum where the LMIs are nearly singular, clarabel's steps
    /// stall short of `tol_gap` at a point whose gains can be as good as any.
    ///
    /// # Errors
    /// As [`Problem::solve_unchecked`], with [`LmiError::Unknown`] only for a non-finite
    /// point or one of clarabel's other statuses.
    pub fn solve_last_iterate(&self, settings: &LmiSettings) -> Result<Solution, LmiError> {
        self.unchecked(settings, true)
    }

    fn unchecked(&self, settings: &LmiSettings, stalled: bool) -> Result<Solution, LmiError> {
        let start = Instant::now();
        let raw = self.run(settings, false, stalled)?;
        let checks = self.checks(&raw, None, settings.check_tol);
        Ok(raw.into_solution(self.id, checks, start))
    }

    /// MATLAB LMI Lab's `feasp`: `t_min = min t` subject to `G_k(x) <= t I` for every strict
    /// LMI, the non-strict LMIs as they are and `||x||_2 <= R`
    /// ([`LmiSettings::feasp_radius`]); [`LmiSettings::eps`] and the objective are not used.
    /// `t_min` is evaluated at the returned point in `f64`.
    ///
    /// # Errors
    /// [`LmiError::NoStrictLmi`]; the errors of [`Problem::solve`] (an infeasibility here
    /// comes from the non-strict LMIs; a strict LMI that fails `G_k(x) <= t I` or a
    /// non-strict one failing its check is a [`LmiError::Verification`]).
    pub fn feasp(&self, settings: &LmiSettings) -> Result<Feasp, LmiError> {
        if !self.lmis.iter().any(|l| l.sense.strict()) {
            return Err(LmiError::NoStrictLmi);
        }
        let start = Instant::now();
        let raw = self.run(settings, true, false)?;
        let checks = self.checks(&raw, Some(raw.t), settings.check_tol);
        verdict(&checks, &raw.status)?;
        let strict = checks.iter().filter(|c| c.sense.strict());
        let t_min = strict.map(|c| c.max_eigenvalue).fold(f64::NEG_INFINITY, f64::max);
        Ok(Feasp { t_min, solution: raw.into_solution(self.id, checks, start) })
    }

    /// The check of every LMI at the point (see [`judge`]).
    fn checks(&self, raw: &Raw, feasp_t: Option<f64>, check_tol: f64) -> Vec<LmiCheck> {
        self.lmis
            .iter()
            .zip(&raw.spectra)
            .map(|(lmi, &(max_eigenvalue, norm))| {
                let (limit, holds) = judge(lmi.sense.strict(), feasp_t, max_eigenvalue, norm, check_tol);
                LmiCheck { name: lmi.name.clone(), sense: lmi.sense, size: lmi.size(), max_eigenvalue, limit, holds }
            })
            .collect()
    }

    /// Builds the conic data, runs clarabel, maps its status (a stalled solve's point kept
    /// with `stalled`), and evaluates every LMI at the point.
    fn run(&self, settings: &LmiSettings, feasp: bool, stalled: bool) -> Result<Raw, LmiError> {
        settings.validate()?;
        crate::one_blas_thread();
        let data = self.conic(settings, feasp);
        let n = data.c.len();
        let clarabel_settings = DefaultSettingsBuilder::default()
            .max_iter(settings.max_iter)
            .iterative_refinement_enable(settings.iterative_refinement)
            .max_threads(settings.threads)
            .time_limit(settings.time_limit)
            .verbose(settings.verbose)
            .chordal_decomposition_enable(settings.chordal_decomposition)
            .chordal_decomposition_merge_method(settings.chordal_merge.clarabel_name().to_string())
            .tol_gap_abs(settings.tol_gap)
            .tol_gap_rel(settings.tol_gap)
            .tol_feas(settings.tol_feas)
            .tol_infeas_abs(settings.tol_infeas)
            .tol_infeas_rel(settings.tol_infeas)
            .build()
            .map_err(|e| LmiError::Solver(e.to_string()))?;
        let p = CscMatrix::zeros((n, n));
        let mut solver = DefaultSolver::new(&p, &data.c, &data.a, &data.b, &data.cones, clarabel_settings)
            .map_err(|e| LmiError::Solver(e.to_string()))?;
        solver.solve();
        let mut cones: Vec<usize> = solver
            .data
            .cones
            .iter()
            .filter_map(|c| match c {
                SupportedConeT::PSDTriangleConeT(m) => Some(*m),
                _ => None,
            })
            .collect();
        cones.sort_unstable_by(|a, b| b.cmp(a));
        let sol = &solver.solution;
        let status = sol.status.to_string();
        match sol.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {}
            SolverStatus::InsufficientProgress
            | SolverStatus::NumericalError
            | SolverStatus::MaxIterations
            | SolverStatus::MaxTime
                if stalled => {}
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                return Err(LmiError::Infeasible { certificate: Certificate::Primal, status });
            }
            SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
                return Err(LmiError::Infeasible { certificate: Certificate::Dual, status });
            }
            _ => return Err(LmiError::Unknown { status, iterations: sol.iterations }),
        }
        if !sol.x.iter().all(|v| v.is_finite()) {
            return Err(LmiError::Unknown {
                status: format!("{status} with a non-finite x"),
                iterations: sol.iterations,
            });
        }
        let x = sol.x[..self.n].to_vec();
        let values: Vec<DMatrix<f64>> = self.vars.iter().map(|v| v.value(&x)).collect();
        let spectra = self
            .lmis
            .iter()
            .map(|lmi| {
                // Ascending; NaN, which fails every check, where LAPACK does not converge.
                symmetric_eigenvalues(self.evaluate(lmi, &values)).map_or((f64::NAN, f64::NAN), |eig| {
                    (eig[eig.len() - 1], eig[0].abs().max(eig[eig.len() - 1].abs()))
                })
            })
            .collect();
        let multipliers = self
            .lmis
            .iter()
            .zip(&data.rows)
            .map(|(lmi, &row)| {
                let m = lmi.size();
                svec::smat(&sol.z[row..row + svec::dim(m)], m)
            })
            .collect();
        let objective = data.c.iter().zip(&sol.x).map(|(c, x)| c * x).sum();
        Ok(Raw {
            t: if feasp { sol.x[self.n] } else { 0.0 },
            x,
            values,
            multipliers,
            spectra,
            objective,
            status,
            iterations: sol.iterations,
            solve_time: sol.solve_time,
            cones,
        })
    }
}

/// A solved point before its checks are judged.
struct Raw {
    x: Vec<f64>,
    /// clarabel's `t` in feasp, else 0.
    t: f64,
    values: Vec<DMatrix<f64>>,
    multipliers: Vec<DMatrix<f64>>,
    /// `(lambda_max(G_k(x)), ||G_k(x)||_2)` per LMI.
    spectra: Vec<(f64, f64)>,
    objective: f64,
    status: String,
    iterations: u32,
    solve_time: f64,
    cones: Vec<usize>,
}

impl Raw {
    fn into_solution(self, problem: u64, checks: Vec<LmiCheck>, start: Instant) -> Solution {
        let worst_margin = checks.iter().map(|c| c.max_eigenvalue).fold(f64::NEG_INFINITY, f64::max);
        let decisions = self.x.len();
        Solution {
            problem,
            values: self.values,
            x: self.x,
            multipliers: self.multipliers,
            report: Report {
                status: self.status,
                iterations: self.iterations,
                solve_time: self.solve_time,
                total_time: start.elapsed().as_secs_f64(),
                objective: self.objective,
                worst_margin,
                decisions,
                checks,
                cones: self.cones,
            },
        }
    }
}

/// [`LmiError::Verification`] for the first check that fails.
fn verdict(checks: &[LmiCheck], status: &str) -> Result<(), LmiError> {
    match checks.iter().find(|c| !c.holds) {
        Some(c) => Err(LmiError::Verification {
            lmi: c.name.clone(),
            max_eigenvalue: c.max_eigenvalue,
            limit: c.limit,
            status: status.to_string(),
        }),
        None => Ok(()),
    }
}

/// The check of one LMI at a solution from `lambda = lambda_max(G(x))` and
/// `norm = ||G(x)||_2`: its limit and whether `lambda` meets it. A strict LMI of a solve
/// needs `lambda < 0`; every other check `lambda <= base + check_tol max(1, norm)`, with
/// `base = t` for a strict LMI in feasp (`feasp_t = Some(t)`) and 0 otherwise.
pub(super) fn judge(strict: bool, feasp_t: Option<f64>, lambda: f64, norm: f64, check_tol: f64) -> (f64, bool) {
    let slack = check_tol * norm.max(1.0);
    match (strict, feasp_t) {
        (true, None) => (0.0, lambda < 0.0),
        (true, Some(t)) => (t + slack, lambda <= t + slack),
        (false, _) => (slack, lambda <= slack),
    }
}

/// The `m x n` CSC matrix of `(row, column, value)` triplets at distinct positions (the
/// coefficients of different LMIs occupy different rows, and [`Problem::constrain`] left
/// exact zeros out of them).
fn csc(m: usize, n: usize, mut triplets: Vec<(usize, usize, f64)>) -> CscMatrix<f64> {
    triplets.sort_by_key(|&(r, c, _)| (c, r));
    let mut colptr = vec![0; n + 1];
    for &(_, c, _) in &triplets {
        colptr[c + 1] += 1;
    }
    for c in 0..n {
        colptr[c + 1] += colptr[c];
    }
    let (rowval, nzval) = triplets.into_iter().map(|(r, _, v)| (r, v)).unzip();
    CscMatrix::new(m, n, colptr, rowval, nzval)
}
