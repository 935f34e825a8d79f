//! The exact l2 gain of a theta-periodic discrete system, by period lifting and a
//! frequency sweep of the lifted system with local refinement; the monodromy spectral
//! radius.
//!
//! A [`PeriodicSystem`] is
//!
//! ```text
//!   x(j+1) = A(j) x(j) + B(j) w(j)
//!   z(j)   = C(j) x(j) + D(j) w(j) ,        j = 0 .. theta-1, then again from 0,
//! ```
//!
//! with sizes that may change from unit to unit (`A(j)` is `n_{j+1} x n_j`, `n_theta = n_0`).
//! Lifting over one period from unit 0 (the isometry `w(k, .) -> W(k)`, `z(k, .) -> Z(k)`)
//! gives the LTI system
//!
//! ```text
//!   x(k+1) = Φ x(k) + B_L W(k),     Z(k) = C_L x(k) + D_L W(k)
//!   Φ      = A(theta-1) .. A(0)                                  (the monodromy matrix)
//!   B_L    = [Φ(theta,1) B(0), Φ(theta,2) B(1), .., B(theta-1)]
//!   C_L    = [C(0); C(1) Φ(1,0); ..; C(theta-1) Φ(theta-1,0)]
//!   D_L    = [D(j)                   on the block diagonal,
//!             C(j) Φ(j,i+1) B(i)     below it (i < j), 0 above]
//! ```
//!
//! with `Φ(j, i) = A(j-1) .. A(i)`. Since lifting preserves l2 norms, the l2 gain of the
//! periodic system (from `x(0) = 0`) is the H-infinity norm of the lifted system,
//! `max_{ω in [0, π]} σ_max(C_L (e^{iω} I - Φ)^{-1} B_L + D_L)`, finite when `ρ(Φ) < 1`
//! (Bittanti & Colaneri, *Periodic Systems*, 2009, Section 6.6; the `ps2ls` lifting of
//! PeriodicSystems.jl).
//!
//! The maximum is found by a sweep over a uniform grid of `[0, π]` augmented with points
//! around the angle of every eigenvalue of `Φ` (a pole at `r e^{iφ}` makes a peak of width
//! about `1 - r` at `φ`), then a golden-section search in the bracket of every local
//! maximum of the sweep ([`SweepSettings`]).

use nalgebra::{Complex, DMatrix};

/// Errors of [`PeriodicSystem::new`] and [`PeriodicSystem::l2_gain`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum NormError {
    /// The matrices of the periodic system do not fit together.
    #[error("periodic system, unit {unit}: {detail}")]
    Dimension {
        /// The unit `j` whose matrices do not fit.
        unit: usize,
        /// What does not fit.
        detail: String,
    },
    /// A system with no unit.
    #[error("a periodic system needs at least one unit")]
    Empty,
    /// An entry is NaN or infinite.
    #[error("periodic system, unit {unit}: every entry must be finite")]
    NonFinite {
        /// The unit.
        unit: usize,
    },
    /// `ρ(Φ) >= 1`: the l2 gain is not finite (for a reachable and observable mode).
    #[error("the monodromy matrix has spectral radius {spectral_radius} >= 1: no finite l2 gain")]
    Unstable {
        /// `ρ(Φ)`.
        spectral_radius: f64,
    },
    /// A setting is out of range.
    #[error("sweep setting `{field}`: {message}")]
    Settings {
        /// The field of [`SweepSettings`].
        field: &'static str,
        /// Why.
        message: String,
    },
}

/// Settings of the frequency sweep. Build them with [`SweepSettings::builder`] (which
/// validates) or take [`SweepSettings::default`].
#[derive(Debug, Clone, PartialEq)]
pub struct SweepSettings {
    /// Number of uniform intervals of `[0, π]` in the coarse sweep. Default 512.
    pub grid: usize,
    /// Points placed on each side of an eigenvalue angle `φ` of `Φ`, at `φ ± 2^k (1 - |λ|)`
    /// for `k = 0 .. pole_points-1`. Default 8.
    pub pole_points: usize,
    /// The golden-section search stops when its bracket is narrower than
    /// `frequency_tol` (radians per period). Default `1e-12`: with the peak quadratic in
    /// `ω` this gives the gain to far better than `1e-6` relative even for peaks of width
    /// `1e-5`.
    pub frequency_tol: f64,
}

impl Default for SweepSettings {
    /// The defaults documented at each field.
    fn default() -> Self {
        SweepSettingsBuilder::default().settings
    }
}

impl SweepSettings {
    /// A builder starting from the defaults.
    pub fn builder() -> SweepSettingsBuilder {
        SweepSettingsBuilder::default()
    }

    /// Checks every field's range.
    ///
    /// # Errors
    /// [`NormError::Settings`] naming the first field out of range.
    pub fn validate(&self) -> Result<(), NormError> {
        if self.grid < 2 {
            return Err(NormError::Settings { field: "grid", message: format!("must be >= 2, got {}", self.grid) });
        }
        if !(self.frequency_tol.is_finite() && self.frequency_tol > 0.0) {
            return Err(NormError::Settings {
                field: "frequency_tol",
                message: format!("must be finite and > 0, got {}", self.frequency_tol),
            });
        }
        Ok(())
    }
}

/// Builder of [`SweepSettings`]; [`SweepSettingsBuilder::build`] validates.
#[derive(Debug, Clone)]
pub struct SweepSettingsBuilder {
    settings: SweepSettings,
}

impl Default for SweepSettingsBuilder {
    /// A builder holding the documented defaults.
    fn default() -> Self {
        SweepSettingsBuilder { settings: SweepSettings { grid: 512, pole_points: 8, frequency_tol: 1e-12 } }
    }
}

impl SweepSettingsBuilder {
    /// Sets [`SweepSettings::grid`].
    pub fn grid(mut self, grid: usize) -> Self {
        self.settings.grid = grid;
        self
    }

    /// Sets [`SweepSettings::pole_points`].
    pub fn pole_points(mut self, points: usize) -> Self {
        self.settings.pole_points = points;
        self
    }

    /// Sets [`SweepSettings::frequency_tol`].
    pub fn frequency_tol(mut self, tol: f64) -> Self {
        self.settings.frequency_tol = tol;
        self
    }

    /// The settings, validated.
    ///
    /// # Errors
    /// As [`SweepSettings::validate`].
    pub fn build(self) -> Result<SweepSettings, NormError> {
        self.settings.validate()?;
        Ok(self.settings)
    }
}

/// A theta-periodic discrete system `(A(j), B(j), C(j), D(j))`, checked for consistent
/// sizes.
#[derive(Debug, Clone, PartialEq)]
pub struct PeriodicSystem {
    a: Vec<DMatrix<f64>>,
    b: Vec<DMatrix<f64>>,
    c: Vec<DMatrix<f64>>,
    d: Vec<DMatrix<f64>>,
}

/// The lifted LTI system `(Φ, B_L, C_L, D_L)` of a [`PeriodicSystem`] over one period.
#[derive(Debug, Clone, PartialEq)]
pub struct LiftedSystem {
    /// `Φ = A(theta-1) .. A(0)`, `n_0 x n_0`.
    pub a: DMatrix<f64>,
    /// `B_L`, `n_0 x Σ_j cols B(j)`.
    pub b: DMatrix<f64>,
    /// `C_L`, `Σ_j rows C(j) x n_0`.
    pub c: DMatrix<f64>,
    /// `D_L`, block lower triangular.
    pub d: DMatrix<f64>,
}

/// The l2 gain of a periodic system and where it is attained.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct L2Gain {
    /// `max_ω σ_max(G_L(e^{iω}))`, the l2 gain from `x(0) = 0`.
    pub gain: f64,
    /// The maximising frequency `ω` in `[0, π]`, radians per period.
    pub frequency: f64,
    /// `ρ(Φ)`.
    pub spectral_radius: f64,
    /// Number of evaluations of `σ_max(G_L(e^{iω}))`.
    pub evaluations: usize,
}

impl PeriodicSystem {
    /// The system with `A(j)`, `B(j)`, `C(j)`, `D(j)` for `j = 0 .. theta-1`.
    ///
    /// # Errors
    /// [`NormError::Empty`] for no unit; [`NormError::Dimension`] naming the unit where
    /// the four lists differ in length, `A(j)` does not map `n_j` to `n_{j+1}`, or
    /// `B(j)`, `C(j)`, `D(j)` do not fit `A(j)` and each other; [`NormError::NonFinite`].
    pub fn new(
        a: Vec<DMatrix<f64>>,
        b: Vec<DMatrix<f64>>,
        c: Vec<DMatrix<f64>>,
        d: Vec<DMatrix<f64>>,
    ) -> Result<Self, NormError> {
        let theta = a.len();
        if theta == 0 {
            return Err(NormError::Empty);
        }
        if b.len() != theta || c.len() != theta || d.len() != theta {
            let detail = format!("A, B, C, D have {}, {}, {}, {} units", theta, b.len(), c.len(), d.len());
            return Err(NormError::Dimension { unit: theta.min(b.len()).min(c.len()).min(d.len()), detail });
        }
        for j in 0..theta {
            let n_j = a[j].ncols();
            let n_next = a[(j + 1) % theta].ncols();
            let bad = |detail: String| Err(NormError::Dimension { unit: j, detail });
            if a[j].nrows() != n_next {
                return bad(format!("A is {}x{}, unit {} has {n_next} states", a[j].nrows(), n_j, (j + 1) % theta));
            }
            if b[j].nrows() != n_next {
                return bad(format!("B has {} rows, A has {}", b[j].nrows(), n_next));
            }
            if c[j].ncols() != n_j {
                return bad(format!("C has {} columns, A has {n_j}", c[j].ncols()));
            }
            if d[j].shape() != (c[j].nrows(), b[j].ncols()) {
                let (r, k) = d[j].shape();
                return bad(format!("D is {r}x{k}, C and B need {}x{}", c[j].nrows(), b[j].ncols()));
            }
            if [&a[j], &b[j], &c[j], &d[j]].iter().any(|m| m.iter().any(|v| !v.is_finite())) {
                return Err(NormError::NonFinite { unit: j });
            }
        }
        Ok(PeriodicSystem { a, b, c, d })
    }

    /// An LTI system as a periodic system with `theta = 1`.
    ///
    /// # Errors
    /// As [`PeriodicSystem::new`].
    pub fn lti(a: DMatrix<f64>, b: DMatrix<f64>, c: DMatrix<f64>, d: DMatrix<f64>) -> Result<Self, NormError> {
        PeriodicSystem::new(vec![a], vec![b], vec![c], vec![d])
    }

    /// Number of units `theta`.
    pub fn theta(&self) -> usize {
        self.a.len()
    }

    /// `A(0) .. A(theta-1)`.
    pub fn a(&self) -> &[DMatrix<f64>] {
        &self.a
    }

    /// `B(0) .. B(theta-1)`.
    pub fn b(&self) -> &[DMatrix<f64>] {
        &self.b
    }

    /// `C(0) .. C(theta-1)`.
    pub fn c(&self) -> &[DMatrix<f64>] {
        &self.c
    }

    /// `D(0) .. D(theta-1)`.
    pub fn d(&self) -> &[DMatrix<f64>] {
        &self.d
    }

    /// The monodromy matrix `Φ = A(theta-1) .. A(0)`.
    pub fn monodromy(&self) -> DMatrix<f64> {
        let n0 = self.a[0].ncols();
        self.a.iter().fold(DMatrix::identity(n0, n0), |acc, aj| aj * acc)
    }

    /// `ρ(Φ)`, the largest eigenvalue modulus of the monodromy matrix: the periodic
    /// system is exponentially stable iff `ρ(Φ) < 1` (the per-unit eigenvalues of `A(j)`
    /// say nothing about it; DESIGN.md section 8, reading 10).
    pub fn spectral_radius(&self) -> f64 {
        spectral_radius(&self.monodromy())
    }

    /// The lifted LTI system over one period from unit 0 (formulas in the module docs).
    pub fn lift(&self) -> LiftedSystem {
        let theta = self.theta();
        let n0 = self.a[0].ncols();
        let w_off = offsets(self.b.iter().map(|b| b.ncols()));
        let z_off = offsets(self.c.iter().map(|c| c.nrows()));
        let (nw, nz) = (w_off[theta], z_off[theta]);
        let mut b_l = DMatrix::zeros(n0, nw);
        let mut c_l = DMatrix::zeros(nz, n0);
        let mut d_l = DMatrix::zeros(nz, nw);
        // C_L and Φ forward: s = Φ(j, 0).
        let mut s = DMatrix::identity(n0, n0);
        for ((c, a), &row) in self.c.iter().zip(&self.a).zip(&z_off) {
            c_l.rows_mut(row, c.nrows()).copy_from(&(c * &s));
            s = a * s;
        }
        // B_L backward: t = Φ(theta, i+1).
        let mut t = DMatrix::identity(n0, n0);
        for i in (0..theta).rev() {
            b_l.columns_mut(w_off[i], self.b[i].ncols()).copy_from(&(&t * &self.b[i]));
            t = &t * &self.a[i];
        }
        // D_L column block by column block: x = Φ(j, i+1) B(i).
        for i in 0..theta {
            let cols = self.b[i].ncols();
            d_l.view_mut((z_off[i], w_off[i]), self.d[i].shape()).copy_from(&self.d[i]);
            let mut x = self.b[i].clone();
            for ((c, a), &row) in self.c.iter().zip(&self.a).zip(&z_off).skip(i + 1) {
                d_l.view_mut((row, w_off[i]), (c.nrows(), cols)).copy_from(&(c * &x));
                x = a * x;
            }
        }
        LiftedSystem { a: s, b: b_l, c: c_l, d: d_l }
    }

    /// The exact l2 gain (from `x(0) = 0`): the H-infinity norm of [`Self::lift`], see
    /// [`LiftedSystem::hinf_norm`].
    ///
    /// # Errors
    /// [`NormError::Unstable`] if `ρ(Φ) >= 1`; [`NormError::Settings`].
    pub fn l2_gain(&self, settings: &SweepSettings) -> Result<L2Gain, NormError> {
        self.lift().hinf_norm(settings)
    }
}

impl LiftedSystem {
    /// `σ_max(C (e^{iω} I - A)^{-1} B + D)`.
    ///
    /// # Panics
    /// If `e^{iω}` is an eigenvalue of `A` (never for `ρ(A) < 1`).
    pub fn gain_at(&self, omega: f64) -> f64 {
        let n = self.a.nrows();
        let z = Complex::new(omega.cos(), omega.sin());
        let resolvent = DMatrix::<Complex<f64>>::identity(n, n) * z - self.a.map(Complex::from);
        let x = resolvent
            .lu()
            .solve(&self.b.map(Complex::from))
            .expect("e^{i omega} is an eigenvalue of the monodromy matrix");
        // G = C X + D with real C, D: Re G = C Re X + D, Im G = C Im X.
        let (re, im) = (&self.c * x.map(|v| v.re) + &self.d, &self.c * x.map(|v| v.im));
        sigma_max(&re, &im)
    }

    /// The same response up to isometries on both sides: `[C D]` replaced by `Σ_r V_r^T`
    /// of its SVD (`U_r^T [C D]`, the output space it reaches), then `[B; D']` by `U_r Σ_r`
    /// (`[B; D'] V_r`, the input directions it reads). `G^H G` keeps its value through the
    /// first, `G G^H` through the second, so the singular values of the response are the
    /// same at every `ω`, up to the numerical rank's threshold. The lifted error system of
    /// the three-tank design has 48 outputs of rank 33 (copies of buffer samples) and 60
    /// inputs of rank 30, and every frequency point costs a `30 x 30` Gram matrix instead of
    /// a `48 x 48` one.
    fn compressed(&self) -> LiftedSystem {
        let (n, nw) = (self.a.nrows(), self.b.ncols());
        let mut out = DMatrix::zeros(self.c.nrows(), n + nw);
        out.columns_mut(0, n).copy_from(&self.c);
        out.columns_mut(n, nw).copy_from(&self.d);
        let out = row_space(out);
        let r = out.nrows();
        let mut inp = DMatrix::zeros(n + r, nw);
        inp.rows_mut(0, n).copy_from(&self.b);
        inp.rows_mut(n, r).copy_from(&out.columns(n, nw));
        let inp = row_space(inp.transpose()).transpose();
        LiftedSystem {
            a: self.a.clone(),
            b: inp.rows(0, n).into_owned(),
            c: out.columns(0, n).into_owned(),
            d: inp.rows(n, r).into_owned(),
        }
    }

    /// The H-infinity norm `max_{ω in [0, π]} σ_max(G(e^{iω}))` by the sweep and
    /// golden-section refinement of the module docs (the response of a real system is
    /// conjugate-symmetric, so `[0, π]` suffices).
    ///
    /// # Errors
    /// [`NormError::Unstable`] if `ρ(A) >= 1`; [`NormError::Settings`].
    pub fn hinf_norm(&self, settings: &SweepSettings) -> Result<L2Gain, NormError> {
        settings.validate()?;
        let eig = if self.a.is_empty() { Vec::new() } else { self.a.complex_eigenvalues().iter().copied().collect() };
        let rho = eig.iter().map(|l| l.norm()).fold(0.0, f64::max);
        if rho >= 1.0 {
            return Err(NormError::Unstable { spectral_radius: rho });
        }
        let pi = std::f64::consts::PI;
        let mut grid: Vec<f64> = (0..=settings.grid).map(|k| pi * k as f64 / settings.grid as f64).collect();
        for l in eig.iter().filter(|l| l.norm() > 0.0) {
            let (phi, width) = (l.arg().abs(), 1.0 - l.norm());
            grid.push(phi);
            for k in 0..settings.pole_points {
                let delta = width * f64::powi(2.0, k as i32);
                grid.extend([phi - delta, phi + delta].into_iter().filter(|w| (0.0..=pi).contains(w)));
            }
        }
        grid.sort_by(f64::total_cmp);
        grid.dedup();
        let sys = self.compressed();
        let values = evaluate(&grid, &|w| sys.gain_at(w));
        let mut evaluations = values.len();
        let mut best = (values[0], grid[0]);
        for k in 0..grid.len() {
            let left = if k > 0 { values[k - 1] } else { f64::NEG_INFINITY };
            let right = values.get(k + 1).copied().unwrap_or(f64::NEG_INFINITY);
            if values[k] < left || values[k] < right {
                continue;
            }
            let lo = grid[k.saturating_sub(1)];
            let hi = grid[(k + 1).min(grid.len() - 1)];
            let (value, omega, evals) = golden_max(|w| sys.gain_at(w), lo, hi, settings.frequency_tol);
            evaluations += evals;
            for candidate in [(values[k], grid[k]), (value, omega)] {
                if candidate.0 > best.0 {
                    best = candidate;
                }
            }
        }
        Ok(L2Gain { gain: best.0, frequency: best.1, spectral_radius: rho, evaluations })
    }
}

/// `σ_max(G) = sqrt(λ_max(G^H G))` of `G = re + i im`, from the Hermitian Gram matrix of
/// `G`'s smaller side, formed in real arithmetic (`G^H G = re^T re + im^T im + i (re^T im -
/// im^T re)`; 0 for an empty matrix). Its largest eigenvalue has a relative error of order
/// the machine epsilon (Weyl: the error is at most `ε ||G||²`), so `σ_max` has too; the
/// symmetric eigenvalues of a `k x k` matrix cost a fraction of the SVD of `G`.
fn sigma_max(re: &DMatrix<f64>, im: &DMatrix<f64>) -> f64 {
    if re.is_empty() {
        return 0.0;
    }
    let (h_re, h_im) = if re.nrows() >= re.ncols() {
        (re.tr_mul(re) + im.tr_mul(im), re.tr_mul(im) - im.tr_mul(re))
    } else {
        (re * re.transpose() + im * im.transpose(), im * re.transpose() - re * im.transpose())
    };
    let gram = h_re.zip_map(&h_im, Complex::new);
    gram.symmetric_eigenvalues().max().max(0.0).sqrt()
}

/// `Σ_r V_r^T` of the SVD `m = U Σ V^T` (`r` the numerical rank: singular values above
/// `max(rows, cols) ε σ_max`): a matrix with `m`'s row space and `(Σ_r V_r^T)^T Σ_r V_r^T =
/// m^T m`; `0 x cols` for a zero or empty `m`.
fn row_space(m: DMatrix<f64>) -> DMatrix<f64> {
    let cols = m.ncols();
    if m.is_empty() {
        return DMatrix::zeros(0, cols);
    }
    let tol = m.nrows().max(cols) as f64 * f64::EPSILON;
    let svd = m.svd(false, true);
    let v_t = svd.v_t.expect("the SVD was asked for V^T");
    let top = svd.singular_values.max();
    let keep: Vec<usize> = (0..svd.singular_values.len()).filter(|&k| svd.singular_values[k] > tol * top).collect();
    DMatrix::from_fn(keep.len(), cols, |r, c| svd.singular_values[keep[r]] * v_t[(keep[r], c)])
}

/// `f` at every point of `grid`, in order, on up to `available_parallelism` threads (the
/// values do not depend on the split).
fn evaluate(grid: &[f64], f: &(dyn Fn(f64) -> f64 + Sync)) -> Vec<f64> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(grid.len().max(1));
    let chunk = grid.len().div_ceil(threads).max(1);
    std::thread::scope(|scope| {
        let parts: Vec<_> = grid
            .chunks(chunk)
            .map(|part| scope.spawn(move || part.iter().map(|&w| f(w)).collect::<Vec<_>>()))
            .collect();
        parts.into_iter().flat_map(|p| p.join().unwrap_or_else(|e| std::panic::resume_unwind(e))).collect()
    })
}

/// `ρ(M)`, the largest eigenvalue modulus (0 for an empty matrix).
pub fn spectral_radius(m: &DMatrix<f64>) -> f64 {
    if m.is_empty() {
        return 0.0;
    }
    m.complex_eigenvalues().iter().map(|l| l.norm()).fold(0.0, f64::max)
}

/// `[0, s_0, s_0 + s_1, ..]`: offsets of stacked blocks of the given sizes, with the total
/// last.
fn offsets(sizes: impl Iterator<Item = usize>) -> Vec<usize> {
    std::iter::once(0)
        .chain(sizes.scan(0, |acc, s| {
            *acc += s;
            Some(*acc)
        }))
        .collect()
}

/// Golden-section search for the maximum of `f` on `[lo, hi]` until the bracket is
/// narrower than `tol`: `(max found, its argument, evaluations)`.
fn golden_max(f: impl Fn(f64) -> f64, mut lo: f64, mut hi: f64, tol: f64) -> (f64, f64, usize) {
    let r = (5f64.sqrt() - 1.0) / 2.0;
    let (mut x1, mut x2) = (hi - r * (hi - lo), lo + r * (hi - lo));
    let (mut f1, mut f2) = (f(x1), f(x2));
    let mut evaluations = 2;
    while hi - lo > tol {
        if f1 < f2 {
            lo = x1;
            (x1, f1) = (x2, f2);
            x2 = lo + r * (hi - lo);
            f2 = f(x2);
        } else {
            hi = x2;
            (x2, f2) = (x1, f1);
            x1 = hi - r * (hi - lo);
            f1 = f(x1);
        }
        evaluations += 1;
    }
    if f1 >= f2 {
        (f1, x1, evaluations)
    } else {
        (f2, x2, evaluations)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `max f` of a parabola: the value to rounding, the argument to `sqrt(eps)` (the
    /// parabola is flat to `f64` within that distance of its vertex).
    #[test]
    fn golden_section_finds_the_vertex() {
        let (v, x, _) = golden_max(|w| 3.0 - (w - 0.3).powi(2), 0.0, 1.0, 1e-12);
        assert!((x - 0.3).abs() < 1e-7, "x = {x}");
        assert!((v - 3.0).abs() < 1e-15);
    }

    /// `σ_max` from the Gram matrix equals the largest singular value of the SVD, for tall,
    /// wide and rank-one complex matrices.
    #[test]
    fn sigma_max_equals_the_largest_singular_value() {
        let mut state = 0x5eed_u64;
        let mut next = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        };
        let parts = |g: &DMatrix<Complex<f64>>| sigma_max(&g.map(|v| v.re), &g.map(|v| v.im));
        for (r, c) in [(7, 3), (3, 7), (5, 5), (1, 4)] {
            let g = DMatrix::from_fn(r, c, |_, _| Complex::new(next(), next()));
            let svd = g.singular_values().max();
            assert!((parts(&g) - svd).abs() <= 1e-14 * svd, "{r}x{c}: {} vs {svd}", parts(&g));
        }
        let u = DMatrix::from_fn(6, 1, |_, _| Complex::new(next(), next()));
        let rank_one = &u * u.adjoint();
        let svd = rank_one.singular_values().max();
        assert!((parts(&rank_one) - svd).abs() <= 1e-14 * svd);
    }

    /// The threaded evaluation returns the values in grid order.
    #[test]
    fn evaluation_keeps_the_grid_order() {
        let grid: Vec<f64> = (0..101).map(f64::from).collect();
        assert_eq!(evaluate(&grid, &|w| 2.0 * w), grid.iter().map(|w| 2.0 * w).collect::<Vec<_>>());
        assert!(evaluate(&[], &|w| w).is_empty());
    }

    /// Compression drops the zero input and output, the copy of output 0 and the input
    /// that only repeats input 0, and keeps the response's singular values.
    #[test]
    fn compression_keeps_the_response() {
        let sys = LiftedSystem {
            a: DMatrix::from_row_slice(2, 2, &[0.5, 0.1, 0.0, -0.3]),
            b: DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 2.0, 0.5, 0.0, 0.0, 1.0]),
            c: DMatrix::from_row_slice(4, 2, &[1.0, 0.0, 0.0, 0.0, 0.2, 1.0, 1.0, 0.0]),
            d: DMatrix::from_row_slice(
                4,
                4,
                &[0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.2, 0.0, 0.0, 0.3, 0.0],
            ),
        };
        let t = sys.compressed();
        assert_eq!((t.b.ncols(), t.c.nrows()), (2, 2), "rank 2 on both sides");
        for w in [0.0, 0.7, 3.0] {
            let (g, h) = (sys.gain_at(w), t.gain_at(w));
            assert!((g - h).abs() <= 1e-14 * g, "omega {w}: {g} against {h}");
        }
        let none = LiftedSystem { d: DMatrix::zeros(0, 4), c: DMatrix::zeros(0, 2), ..sys };
        assert_eq!(none.compressed().gain_at(0.3), 0.0, "no output");
    }

    #[test]
    fn zero_grid_is_refused() {
        assert!(matches!(SweepSettings::builder().grid(1).build(), Err(NormError::Settings { field: "grid", .. })));
    }
}
