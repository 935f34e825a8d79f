//! Settings of a solve: the margin of strict LMIs, clarabel's tolerances and limits, and
//! the tolerance of the check at the solution.

use super::LmiError;

/// Settings of [`Problem::solve`] and [`Problem::feasp`]. Build them with
/// [`LmiSettings::builder`] (which validates), or take [`LmiSettings::default`].
#[derive(Debug, Clone, PartialEq)]
pub struct LmiSettings {
    /// Margin `eps >= 0` of strict LMIs: `F << 0` is imposed as `F(x) <= -eps I`. Absolute,
    /// so meant for data of order 1 (scale the data rather than eps). Default `1e-6`: 100
    /// times the solver tolerances, so that the returned point is strictly feasible in
    /// `f64` although clarabel meets `A x + s = b` only to about `tol_feas`.
    pub eps: f64,
    /// clarabel's absolute and relative duality-gap tolerances (`tol_gap_abs`,
    /// `tol_gap_rel`). Default `1e-8`.
    pub tol_gap: f64,
    /// clarabel's primal and dual feasibility tolerance (`tol_feas`). Default `1e-8`.
    pub tol_feas: f64,
    /// clarabel's absolute and relative infeasibility tolerances (`tol_infeas_abs`,
    /// `tol_infeas_rel`). Default `1e-8`.
    pub tol_infeas: f64,
    /// Iteration limit. Default 200.
    pub max_iter: u32,
    /// clarabel's iterative refinement of every KKT solve (`iterative_refinement_enable`).
    /// Default `true`. It costs about 40 % of a solve of the Theorem 2 LMIs; a caller that
    /// certifies the answer by other means ([`crate::estimate::design`]: the exact l2 gain)
    /// can turn it off.
    pub iterative_refinement: bool,
    /// Threads of clarabel's KKT factorisation (`max_threads`: used by faer's supernodal LDL,
    /// which clarabel picks for the Theorem 2 LMIs, and not by QDLDL); 0 lets clarabel
    /// choose (rayon's global pool: every core unless `RAYON_NUM_THREADS` says otherwise).
    /// Default 0. [`crate::estimate::design`] sets 1: its KKT systems (about 1,800 rows for
    /// the three-tank) are too small to share between threads (BENCHMARKS.md).
    pub threads: u32,
    /// Time limit of one solve in seconds. Default `f64::INFINITY` (none).
    pub time_limit: f64,
    /// clarabel's progress table on stdout. Default `false`.
    pub verbose: bool,
    /// clarabel's chordal decomposition of PSD cones with sparse aggregate sparsity
    /// (`chordal_decomposition_enable`). Default `true`; `false` solves every LMI as one
    /// dense cone (the same problem, assembled densely).
    pub chordal_decomposition: bool,
    /// How clarabel merges the cliques of its chordal decomposition of a PSD cone
    /// (`chordal_decomposition_merge_method`). Default [`ChordalMerge::CliqueGraph`].
    pub chordal_merge: ChordalMerge,
    /// Relative tolerance of the check of non-strict LMIs at the solution:
    /// `lambda_max(G(x)) <= check_tol max(1, ||G(x)||_2)`; in feasp also of
    /// `G_k(x) <= t I`. Default `1e-6`.
    pub check_tol: f64,
    /// Feasibility radius `R` of [`Problem::feasp`]: `||x||_2 <= R` keeps `t_min` finite
    /// when the LMIs are homogeneous (MATLAB's `options(3)`). `f64::INFINITY` drops the
    /// bound. Default `1e6`.
    pub feasp_radius: f64,
}

impl Default for LmiSettings {
    /// The defaults documented at each field (those of [`LmiSettingsBuilder::default`]).
    fn default() -> Self {
        LmiSettingsBuilder::default().settings
    }
}

impl LmiSettings {
    /// A builder starting from the defaults.
    pub fn builder() -> LmiSettingsBuilder {
        LmiSettingsBuilder::default()
    }

    /// Checks every field's range.
    ///
    /// # Errors
    /// [`LmiError::Settings`] naming the first field out of range.
    pub fn validate(&self) -> Result<(), LmiError> {
        let bad = |field, message: &str| Err(LmiError::Settings { field, message: message.to_string() });
        let positive = [
            ("tol_gap", self.tol_gap),
            ("tol_feas", self.tol_feas),
            ("tol_infeas", self.tol_infeas),
            ("check_tol", self.check_tol),
        ];
        if !(self.eps.is_finite() && self.eps >= 0.0) {
            return bad("eps", &format!("must be finite and >= 0, got {}", self.eps));
        }
        if let Some((field, v)) = positive.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
            return bad(field, &format!("must be finite and > 0, got {v}"));
        }
        if self.max_iter == 0 {
            return bad("max_iter", "must be > 0");
        }
        if self.time_limit.is_nan() || self.time_limit <= 0.0 {
            return bad("time_limit", &format!("must be > 0 (infinity for none), got {}", self.time_limit));
        }
        if self.feasp_radius.is_nan() || self.feasp_radius <= 0.0 {
            return bad("feasp_radius", &format!("must be > 0 (infinity for none), got {}", self.feasp_radius));
        }
        Ok(())
    }
}

/// Builder of [`LmiSettings`]; each setter replaces one field, [`LmiSettingsBuilder::build`]
/// validates.
#[derive(Debug, Clone)]
pub struct LmiSettingsBuilder {
    settings: LmiSettings,
}

impl Default for LmiSettingsBuilder {
    /// A builder holding the documented defaults.
    fn default() -> Self {
        LmiSettingsBuilder {
            settings: LmiSettings {
                eps: 1e-6,
                tol_gap: 1e-8,
                tol_feas: 1e-8,
                tol_infeas: 1e-8,
                max_iter: 200,
                iterative_refinement: true,
                threads: 0,
                time_limit: f64::INFINITY,
                verbose: false,
                chordal_decomposition: true,
                chordal_merge: ChordalMerge::CliqueGraph,
                check_tol: 1e-6,
                feasp_radius: 1e6,
            },
        }
    }
}

impl LmiSettingsBuilder {
    /// Sets [`LmiSettings::eps`].
    pub fn eps(mut self, eps: f64) -> Self {
        self.settings.eps = eps;
        self
    }

    /// Sets [`LmiSettings::tol_gap`].
    pub fn tol_gap(mut self, tol: f64) -> Self {
        self.settings.tol_gap = tol;
        self
    }

    /// Sets [`LmiSettings::tol_feas`].
    pub fn tol_feas(mut self, tol: f64) -> Self {
        self.settings.tol_feas = tol;
        self
    }

    /// Sets [`LmiSettings::tol_infeas`].
    pub fn tol_infeas(mut self, tol: f64) -> Self {
        self.settings.tol_infeas = tol;
        self
    }

    /// Sets [`LmiSettings::iterative_refinement`].
    pub fn iterative_refinement(mut self, on: bool) -> Self {
        self.settings.iterative_refinement = on;
        self
    }

    /// Sets [`LmiSettings::threads`] (0: clarabel's choice).
    pub fn threads(mut self, threads: u32) -> Self {
        self.settings.threads = threads;
        self
    }

    /// Sets [`LmiSettings::max_iter`].
    pub fn max_iter(mut self, max_iter: u32) -> Self {
        self.settings.max_iter = max_iter;
        self
    }

    /// Sets [`LmiSettings::time_limit`] (seconds).
    pub fn time_limit(mut self, seconds: f64) -> Self {
        self.settings.time_limit = seconds;
        self
    }

    /// Sets [`LmiSettings::verbose`].
    pub fn verbose(mut self, verbose: bool) -> Self {
        self.settings.verbose = verbose;
        self
    }

    /// Sets [`LmiSettings::chordal_decomposition`].
    pub fn chordal_decomposition(mut self, on: bool) -> Self {
        self.settings.chordal_decomposition = on;
        self
    }

    /// Sets [`LmiSettings::chordal_merge`].
    pub fn chordal_merge(mut self, merge: ChordalMerge) -> Self {
        self.settings.chordal_merge = merge;
        self
    }

    /// Sets [`LmiSettings::check_tol`].
    pub fn check_tol(mut self, tol: f64) -> Self {
        self.settings.check_tol = tol;
        self
    }

    /// Sets [`LmiSettings::feasp_radius`].
    pub fn feasp_radius(mut self, radius: f64) -> Self {
        self.settings.feasp_radius = radius;
        self
    }

    /// The settings, validated.
    ///
    /// # Errors
    /// [`LmiError::Settings`] as [`LmiSettings::validate`].
    pub fn build(self) -> Result<LmiSettings, LmiError> {
        self.settings.validate()?;
        Ok(self.settings)
    }
}

/// clarabel's strategies for merging the cliques of a chordal decomposition: fewer, larger
/// cones against more, smaller ones with more overlap.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChordalMerge {
    /// Merge along the clique graph where the estimated cost falls (clarabel's default).
    CliqueGraph,
    /// Merge a clique into its parent in the clique tree where they overlap much.
    ParentChild,
    /// Keep every clique of the chordal extension.
    None,
}

impl ChordalMerge {
    /// clarabel's name of the strategy.
    pub fn clarabel_name(self) -> &'static str {
        match self {
            ChordalMerge::CliqueGraph => "clique_graph",
            ChordalMerge::ParentChild => "parent_child",
            ChordalMerge::None => "none",
        }
    }
}
