//! Building an LMI problem: variables, the block matrices of the LMIs in the negative
//! form `G(x) = G_0 + sum_i x_i G_i`, and the objective.

use super::expr::{Expr, MatrixVar, ScalarVar, Term};
use super::svec;
use super::LmiError;
use nalgebra::DMatrix;
use std::collections::{HashMap, HashSet};
use std::sync::atomic::{AtomicU64, Ordering};

/// Relative tolerance of the symmetry check of diagonal blocks: the coefficients of
/// `E_rc` and `E_cr` may differ by `SYMMETRY_TOL` times the largest coefficient of the LMI
/// (rounding of the products `L X R`), no more.
const SYMMETRY_TOL: f64 = 1e-10;

/// The direction of an LMI `F(x) ~ 0`; the strict ones carry the margin
/// [`LmiSettings::eps`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sense {
    /// `F(x) << 0`, imposed as `F(x) <= -eps I`.
    NegativeDefinite,
    /// `F(x) <= 0`.
    NegativeSemidefinite,
    /// `F(x) >> 0`, imposed as `F(x) >= eps I`.
    PositiveDefinite,
    /// `F(x) >= 0`.
    PositiveSemidefinite,
}

impl Sense {
    /// `+1` if `G = F`, `-1` if `G = -F` in the negative form `G(x) <= 0`.
    pub(super) fn sign(self) -> f64 {
        match self {
            Sense::NegativeDefinite | Sense::NegativeSemidefinite => 1.0,
            Sense::PositiveDefinite | Sense::PositiveSemidefinite => -1.0,
        }
    }

    pub(super) fn strict(self) -> bool {
        matches!(self, Sense::NegativeDefinite | Sense::PositiveDefinite)
    }
}

/// A symmetric block matrix `F(x) = [F_ij(x)]` of expressions with diagonal blocks of the
/// given sizes. Give the blocks of one triangle (upper or lower, or mixed, but each pair
/// `(i, j)`/`(j, i)` once): the other triangle is the transpose. Diagonal blocks must be
/// symmetric expressions. Blocks left out are zero.
#[derive(Debug, Clone)]
pub struct BlockMatrix {
    sizes: Vec<usize>,
    blocks: Vec<(usize, usize, Expr)>,
}

impl BlockMatrix {
    /// An all-zero block matrix with diagonal blocks of sizes `sizes`.
    pub fn new(sizes: &[usize]) -> Self {
        BlockMatrix { sizes: sizes.to_vec(), blocks: Vec::new() }
    }

    /// The `n x n` single-block matrix `F(x) = e`.
    pub fn single(n: usize, e: Expr) -> Self {
        BlockMatrix::new(&[n]).block(0, 0, e)
    }

    /// Sets block `(i, j)` to `e` (`sizes[i] x sizes[j]`); checked by
    /// [`Problem::constrain`].
    pub fn block(mut self, i: usize, j: usize, e: Expr) -> Self {
        self.blocks.push((i, j, e));
        self
    }
}

/// A linear objective `c^T x`, built from scalar-variable and matrix-variable terms.
#[derive(Debug, Clone, Default)]
pub struct Objective {
    terms: Vec<ObjectiveTerm>,
}

#[derive(Debug, Clone)]
enum ObjectiveTerm {
    Scalar(ScalarVar, f64),
    Trace(MatrixVar),
    Inner(DMatrix<f64>, MatrixVar),
}

impl Objective {
    /// The zero objective (a pure feasibility problem).
    pub fn new() -> Self {
        Objective::default()
    }

    /// Adds `c s`.
    pub fn scalar(mut self, s: ScalarVar, c: f64) -> Self {
        self.terms.push(ObjectiveTerm::Scalar(s, c));
        self
    }

    /// Adds `tr X` (`X` square).
    pub fn trace(mut self, x: MatrixVar) -> Self {
        self.terms.push(ObjectiveTerm::Trace(x));
        self
    }

    /// Adds `<W, X> = tr(W^T X) = sum_rc W_rc X_rc` (`W` of the shape of `X`).
    pub fn inner(mut self, w: &DMatrix<f64>, x: MatrixVar) -> Self {
        self.terms.push(ObjectiveTerm::Inner(w.clone(), x));
        self
    }
}

/// One matrix (or scalar, `1 x 1`) variable: which decision holds each entry.
#[derive(Debug, Clone)]
pub(super) struct Variable {
    name: String,
    rows: usize,
    cols: usize,
    /// Decision index of entry `(r, c)` at `r + c rows`; `None` for a fixed zero. A
    /// symmetric variable maps `(r, c)` and `(c, r)` to the same decision.
    index: Vec<Option<usize>>,
}

impl Variable {
    pub(super) fn value(&self, x: &[f64]) -> DMatrix<f64> {
        DMatrix::from_fn(self.rows, self.cols, |r, c| self.index[r + c * self.rows].map_or(0.0, |k| x[k]))
    }
}

/// A validated LMI with its coefficients in the negative form `G(x) = G_0 + sum x_i G_i`.
#[derive(Debug, Clone)]
pub(super) struct Lmi {
    pub(super) name: String,
    pub(super) sense: Sense,
    pub(super) sizes: Vec<usize>,
    pub(super) blocks: Vec<(usize, usize, Expr)>,
    /// `(i, position, value)`: entry `position` of `svec(G_i)`, exact zeros left out,
    /// sorted.
    pub(super) coefs: Vec<(usize, usize, f64)>,
    /// `G_0`, symmetric.
    pub(super) constant: DMatrix<f64>,
}

impl Lmi {
    pub(super) fn size(&self) -> usize {
        self.sizes.iter().sum()
    }
}

/// Offsets of the diagonal blocks: `o_i = sizes[0] + ... + sizes[i-1]`.
pub(super) fn offsets(sizes: &[usize]) -> Vec<usize> {
    sizes
        .iter()
        .scan(0, |acc, &s| {
            let o = *acc;
            *acc += s;
            Some(o)
        })
        .collect()
}

/// What is wrong with one term, before the context (LMI, block) is known.
enum TermError {
    Shape(String),
    Foreign,
    NonFinite,
}

/// Counter making the handles of different problems distinct.
static NEXT_PROBLEM: AtomicU64 = AtomicU64::new(0);

/// An LMI problem: variables, LMIs and a linear objective. Variables are created with
/// [`Problem::symmetric`], [`Problem::full`], [`Problem::scalar`] (and the `_structured`
/// variants), LMIs added with [`Problem::constrain`], the objective set with
/// [`Problem::minimize`]; [`Problem::solve`] and [`Problem::feasp`] leave the problem as it
/// is, so it can be solved again with other settings.
#[derive(Debug, Clone)]
pub struct Problem {
    pub(super) id: u64,
    pub(super) vars: Vec<Variable>,
    /// Number of decisions (free scalar entries).
    pub(super) n: usize,
    pub(super) lmis: Vec<Lmi>,
    /// `c` as `(i, c_i)`.
    pub(super) objective: Vec<(usize, f64)>,
}

impl Default for Problem {
    /// An empty problem.
    fn default() -> Self {
        Problem::new()
    }
}

impl Problem {
    /// An empty problem.
    pub fn new() -> Self {
        Problem {
            id: NEXT_PROBLEM.fetch_add(1, Ordering::Relaxed),
            vars: Vec::new(),
            n: 0,
            lmis: Vec::new(),
            objective: Vec::new(),
        }
    }

    /// Number of scalar decisions so far: `n (n + 1) / 2` per symmetric `n x n` variable,
    /// `rows cols` per full one, one per scalar, fewer with masks.
    pub fn decisions(&self) -> usize {
        self.n
    }

    /// Number of LMIs so far.
    pub fn lmis(&self) -> usize {
        self.lmis.len()
    }

    fn add_variable(
        &mut self,
        name: &str,
        rows: usize,
        cols: usize,
        symmetric: bool,
        free: &dyn Fn(usize, usize) -> bool,
    ) -> usize {
        let mut index = vec![None; rows * cols];
        for c in 0..cols {
            for r in 0..rows {
                if (!symmetric || r <= c) && free(r, c) {
                    index[r + c * rows] = Some(self.n);
                    self.n += 1;
                }
            }
        }
        if symmetric {
            for c in 0..cols {
                for r in c + 1..rows {
                    index[r + c * rows] = index[c + r * rows];
                }
            }
        }
        self.vars.push(Variable { name: name.to_string(), rows, cols, index });
        self.vars.len() - 1
    }

    fn matrix_handle(&self, id: usize) -> MatrixVar {
        MatrixVar { problem: self.id, id, rows: self.vars[id].rows, cols: self.vars[id].cols }
    }

    /// A symmetric `n x n` variable `X = X^T` with `n (n + 1) / 2` decisions.
    pub fn symmetric(&mut self, name: &str, n: usize) -> MatrixVar {
        let id = self.add_variable(name, n, n, true, &|_, _| true);
        self.matrix_handle(id)
    }

    /// A symmetric variable with fixed zeros: entry `(r, c)` is free where `mask[(r, c)]`.
    ///
    /// # Errors
    /// [`LmiError::BadMask`] if `mask` is not square and symmetric.
    pub fn symmetric_structured(&mut self, name: &str, mask: &DMatrix<bool>) -> Result<MatrixVar, LmiError> {
        if !mask.is_square() || mask != &mask.transpose() {
            return Err(LmiError::BadMask { variable: name.to_string() });
        }
        let id = self.add_variable(name, mask.nrows(), mask.ncols(), true, &|r, c| mask[(r, c)]);
        Ok(self.matrix_handle(id))
    }

    /// A full `rows x cols` variable with `rows cols` decisions.
    pub fn full(&mut self, name: &str, rows: usize, cols: usize) -> MatrixVar {
        let id = self.add_variable(name, rows, cols, false, &|_, _| true);
        self.matrix_handle(id)
    }

    /// A full variable of the shape of `mask` with fixed zeros: entry `(r, c)` is free
    /// where `mask[(r, c)]` (e.g. a decentralised gain `L`).
    pub fn full_structured(&mut self, name: &str, mask: &DMatrix<bool>) -> MatrixVar {
        let id = self.add_variable(name, mask.nrows(), mask.ncols(), false, &|r, c| mask[(r, c)]);
        self.matrix_handle(id)
    }

    /// A scalar variable.
    pub fn scalar(&mut self, name: &str) -> ScalarVar {
        ScalarVar { problem: self.id, id: self.add_variable(name, 1, 1, false, &|_, _| true) }
    }

    fn variable(&self, problem: u64, id: usize, shape: (usize, usize)) -> Option<&Variable> {
        self.vars.get(id).filter(|v| problem == self.id && (v.rows, v.cols) == shape)
    }

    /// Checks one term against its block's shape `rows x cols`.
    fn check_term(&self, term: &Term, rows: usize, cols: usize) -> Result<(), TermError> {
        let finite = |m: &DMatrix<f64>| m.iter().all(|v| v.is_finite());
        let (shape, data_ok) = match term {
            Term::Constant(c) => (c.shape(), finite(c)),
            Term::Scalar { var, coef } => {
                self.variable(var.problem, var.id, (1, 1)).ok_or(TermError::Foreign)?;
                (coef.shape(), finite(coef))
            }
            Term::Matrix { left, var, right, transposed } => {
                let v = self.variable(var.problem, var.id, (var.rows, var.cols)).ok_or(TermError::Foreign)?;
                let (inner_l, inner_r, form) =
                    if *transposed { (v.cols, v.rows, "L X^T R") } else { (v.rows, v.cols, "L X R") };
                if left.ncols() != inner_l || right.nrows() != inner_r {
                    return Err(TermError::Shape(format!(
                        "{form} with X = `{}` ({}x{}): L is {}x{}, R is {}x{}",
                        v.name,
                        v.rows,
                        v.cols,
                        left.nrows(),
                        left.ncols(),
                        right.nrows(),
                        right.ncols()
                    )));
                }
                ((left.nrows(), right.ncols()), finite(left) && finite(right))
            }
        };
        if shape != (rows, cols) {
            return Err(TermError::Shape(format!("the term is {}x{}, the block {rows}x{cols}", shape.0, shape.1)));
        }
        if !data_ok {
            return Err(TermError::NonFinite);
        }
        Ok(())
    }

    /// Calls `f(decision, r, c, value)` for every structurally nonzero coefficient of a
    /// checked term (`decision = None` for the constant): `L X R = sum_(a,b) X_ab L[:, a] R[b, :]`
    /// and `L X^T R = sum_(a,b) X_ab L[:, b] R[a, :]`.
    fn for_each_coefficient(&self, term: &Term, f: &mut dyn FnMut(Option<usize>, usize, usize, f64)) {
        let mut dense = |k: Option<usize>, m: &DMatrix<f64>| {
            for c in 0..m.ncols() {
                for r in 0..m.nrows() {
                    if m[(r, c)] != 0.0 {
                        f(k, r, c, m[(r, c)]);
                    }
                }
            }
        };
        match term {
            Term::Constant(m) => dense(None, m),
            Term::Scalar { var, coef } => {
                if let Some(k) = self.vars[var.id].index[0] {
                    dense(Some(k), coef);
                }
            }
            Term::Matrix { left, var, right, transposed } => {
                let v = &self.vars[var.id];
                for b in 0..v.cols {
                    for a in 0..v.rows {
                        let Some(k) = v.index[a + b * v.rows] else { continue };
                        let (lc, rr) = if *transposed { (b, a) } else { (a, b) };
                        for r in 0..left.nrows() {
                            let l = left[(r, lc)];
                            if l == 0.0 {
                                continue;
                            }
                            for c in 0..right.ncols() {
                                let rv = right[(rr, c)];
                                if rv != 0.0 {
                                    f(Some(k), r, c, l * rv);
                                }
                            }
                        }
                    }
                }
            }
        }
    }

    /// Adds the LMI `F(x) ~ 0` named `name` and returns its index (for
    /// [`Solution::multiplier`]). The blocks are checked here; diagonal blocks must be
    /// symmetric expressions, the off-diagonal pair `(i, j)`/`(j, i)` is given once and
    /// its other member is the transpose.
    ///
    /// # Errors
    /// [`LmiError::Dimension`] (naming the LMI and block) if a block index is out of range
    /// or a term's factors or shape do not fit; [`LmiError::BlockTwice`],
    /// [`LmiError::NotSymmetric`], [`LmiError::Empty`], [`LmiError::ForeignVariable`],
    /// [`LmiError::NonFinite`].
    pub fn constrain(&mut self, name: &str, f: BlockMatrix, sense: Sense) -> Result<usize, LmiError> {
        let lmi = self.assemble(name, f, sense)?;
        self.lmis.push(lmi);
        Ok(self.lmis.len() - 1)
    }

    fn assemble(&self, name: &str, f: BlockMatrix, sense: Sense) -> Result<Lmi, LmiError> {
        let BlockMatrix { sizes, blocks } = f;
        let (nb, size) = (sizes.len(), sizes.iter().sum::<usize>());
        if size == 0 {
            return Err(LmiError::Empty { lmi: name.to_string() });
        }
        let mut seen = HashSet::new();
        for &(i, j, ref e) in &blocks {
            if i >= nb || j >= nb {
                let detail = format!("block index out of range: the LMI has {nb}x{nb} blocks");
                return Err(LmiError::Dimension { lmi: name.to_string(), block: (i, j), detail });
            }
            if !seen.insert((i.min(j), i.max(j))) {
                return Err(LmiError::BlockTwice { lmi: name.to_string(), block: (i, j) });
            }
            for (t, term) in e.terms.iter().enumerate() {
                let context = || format!("LMI `{name}`, block ({i}, {j}), term {t}");
                self.check_term(term, sizes[i], sizes[j]).map_err(|err| match err {
                    TermError::Shape(s) => {
                        LmiError::Dimension { lmi: name.to_string(), block: (i, j), detail: format!("term {t}: {s}") }
                    }
                    TermError::Foreign => LmiError::ForeignVariable { context: context() },
                    TermError::NonFinite => LmiError::NonFinite { context: context() },
                })?;
            }
        }

        // Coefficients of the upper triangle of F, keyed (decision, row, column): a diagonal
        // block E contributes (E + E^T) / 2, an off-diagonal one E at (i, j) or E^T at
        // (j, i) when given below the diagonal. `skew` collects E_rc - E_cr of diagonal
        // blocks, which must vanish.
        let off = offsets(&sizes);
        let mut upper: HashMap<(Option<usize>, usize, usize), f64> = HashMap::new();
        let mut skew: HashMap<(Option<usize>, usize, usize), (f64, usize)> = HashMap::new();
        let mut scale = 0.0_f64;
        for (i, j, e) in &blocks {
            let (i, j) = (*i, *j);
            for term in &e.terms {
                self.for_each_coefficient(term, &mut |k, r, c, v| {
                    scale = scale.max(v.abs());
                    if i != j {
                        let (gr, gc) = if i < j { (off[i] + r, off[j] + c) } else { (off[j] + c, off[i] + r) };
                        *upper.entry((k, gr, gc)).or_insert(0.0) += v;
                    } else if r == c {
                        *upper.entry((k, off[i] + r, off[i] + c)).or_insert(0.0) += v;
                    } else {
                        let (gr, gc) = (off[i] + r.min(c), off[i] + r.max(c));
                        *upper.entry((k, gr, gc)).or_insert(0.0) += 0.5 * v;
                        let s = skew.entry((k, gr, gc)).or_insert((0.0, i));
                        s.0 += if r < c { v } else { -v };
                    }
                });
            }
        }
        if let Some(&(asym, block)) = skew.values().max_by(|a, b| a.0.abs().total_cmp(&b.0.abs())) {
            if asym.abs() > SYMMETRY_TOL * scale {
                return Err(LmiError::NotSymmetric { lmi: name.to_string(), block, asymmetry: asym.abs() });
            }
        }

        let sign = sense.sign();
        let mut constant = DMatrix::zeros(size, size);
        let mut coefs = Vec::new();
        for ((k, gr, gc), v) in upper {
            if v == 0.0 {
                continue;
            }
            match k {
                None => {
                    constant[(gr, gc)] = sign * v;
                    constant[(gc, gr)] = sign * v;
                }
                Some(k) => coefs.push((k, svec::index(gr, gc), sign * v * svec::weight(gr, gc))),
            }
        }
        coefs.sort_by_key(|&(k, p, _)| (k, p));
        Ok(Lmi { name: name.to_string(), sense, sizes, blocks, coefs, constant })
    }

    /// Sets the objective `min c^T x` of [`Problem::solve`], replacing an earlier one.
    ///
    /// # Errors
    /// [`LmiError::Objective`] if `tr` is taken of a non-square variable or `W` is not of
    /// its variable's shape; [`LmiError::ForeignVariable`]; [`LmiError::NonFinite`].
    pub fn minimize(&mut self, objective: &Objective) -> Result<(), LmiError> {
        let foreign = || LmiError::ForeignVariable { context: "objective".to_string() };
        let non_finite = || LmiError::NonFinite { context: "objective".to_string() };
        let mut c = Vec::new();
        for term in &objective.terms {
            match term {
                ObjectiveTerm::Scalar(s, w) => {
                    let v = self.variable(s.problem, s.id, (1, 1)).ok_or_else(foreign)?;
                    if !w.is_finite() {
                        return Err(non_finite());
                    }
                    c.extend(v.index[0].map(|k| (k, *w)));
                }
                ObjectiveTerm::Trace(x) => {
                    let v = self.variable(x.problem, x.id, (x.rows, x.cols)).ok_or_else(foreign)?;
                    if v.rows != v.cols {
                        return Err(LmiError::Objective {
                            detail: format!("tr of `{}` which is {}x{}", v.name, v.rows, v.cols),
                        });
                    }
                    c.extend((0..v.rows).filter_map(|d| v.index[d + d * v.rows].map(|k| (k, 1.0))));
                }
                ObjectiveTerm::Inner(w, x) => {
                    let v = self.variable(x.problem, x.id, (x.rows, x.cols)).ok_or_else(foreign)?;
                    if w.shape() != (v.rows, v.cols) {
                        return Err(LmiError::Objective {
                            detail: format!(
                                "<W, `{}`>: W is {}x{}, the variable {}x{}",
                                v.name,
                                w.nrows(),
                                w.ncols(),
                                v.rows,
                                v.cols
                            ),
                        });
                    }
                    if !w.iter().all(|e| e.is_finite()) {
                        return Err(non_finite());
                    }
                    for (e, k) in w.iter().zip(&v.index) {
                        c.extend(k.map(|k| (k, *e)));
                    }
                }
            }
        }
        self.objective = c;
        Ok(())
    }
}
