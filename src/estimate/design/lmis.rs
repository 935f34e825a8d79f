//! The LMI blocks both designs share: the variables, the coordinates of a step and the
//! bounded-real and pole LMIs (5.24), (5.25).

use super::FaultBufferModel;
use crate::estimate::lmi::{BlockMatrix, Expr, LmiError, MatrixVar, Problem};
use nalgebra::DMatrix;

/// The LMI variables shared by both designs: `P(j)` and the gain (or `Z = G Q`) blocks.
pub(super) struct Vars {
    pub(super) p: Vec<MatrixVar>,
    pub(super) l: Vec<MatrixVar>,
    pub(super) v: Vec<MatrixVar>,
}

/// `P(j)` with the free entries `p_mask[j]` (full symmetric where `p_mask` is `None`) and
/// the gain (or `Z`) blocks with their patterns.
pub(super) fn variables(
    problem: &mut Problem,
    model: &FaultBufferModel,
    prefix: &str,
    p_mask: Option<&[DMatrix<bool>]>,
) -> Result<Vars, LmiError> {
    let theta = model.theta();
    let p = (0..theta)
        .map(|j| match p_mask {
            Some(masks) => problem.symmetric_structured(&format!("P({j})"), &masks[j]),
            None => {
                let (n, nf) = model.dims(j);
                Ok(problem.symmetric(&format!("P({j})"), n + nf))
            }
        })
        .collect::<Result<_, _>>()?;
    let l = (0..theta).map(|j| problem.full_structured(&format!("{prefix}L({j})"), &model.l_mask[j])).collect();
    let v = (0..theta).map(|j| problem.full_structured(&format!("{prefix}V({j})"), &model.v_mask[j])).collect();
    Ok(Vars { p, l, v })
}

impl Vars {
    /// `S Q(j) M = S [L; V] M` (or `S Z M`) as an expression, `S` a row selection (`S = I`:
    /// every row of `e(k, j+1)`).
    fn q_times(&self, model: &FaultBufferModel, j: usize, s: &DMatrix<f64>, m: &DMatrix<f64>) -> Expr {
        let (n1, nf1) = model.dims((j + 1) % model.theta());
        Expr::term(&s.columns(0, n1).into_owned(), self.l[j], m)
            + Expr::term(&s.columns(n1, nf1).into_owned(), self.v[j], m)
    }
}

/// `I_n`.
fn eye(n: usize) -> DMatrix<f64> {
    DMatrix::identity(n, n)
}

/// The error model (5.22) of step `j` in the coordinates `e' = T e`, `T(j) = diag(I_n, s I_nf)`
/// (the fault coordinates scaled by `s`):
///
/// ```text
///   A'_e0 = T(j+1) A_e0 T(j)^-1,  A'_e1 = A_e1 T(j)^-1,  B'_e0 = T(j+1) B_e0,  B'_e1 = B_e1,
///   e = C' e',  C' = T(j)^-1,      Q' = T(j+1) Q  (L' = L, V' = s V).
/// ```
///
/// A change of state coordinates: the l2 gain `w̄ -> e` and the gain pattern are unchanged;
/// `s = 1` is the model as it is. With `s` about the size of `E_d,f`, the fault part of
/// `A'_e0` is of order 1 (the actuator case has `E_d,f` about 0.008).
pub(super) struct Step {
    pub(super) a0: DMatrix<f64>,
    pub(super) a1: DMatrix<f64>,
    pub(super) b0: DMatrix<f64>,
    pub(super) b1: DMatrix<f64>,
    /// `C'`, square: the output `e` of the performance index (5.23).
    pub(super) c_out: DMatrix<f64>,
}

/// Step `j` of the smaller form (docs/design-reformulation.md): [`Step`] on the live inputs (columns of
/// `B'_e0` or `B'_e1` that are not zero) and the live states (columns of `A'_e0` or `A'_e1`
/// that are not zero: a dead state of `e(k, j)` is read by nothing at step `j`).
pub(super) struct Reduced {
    /// `A'_e0`, `A'_e1` on the live states, `B'_e0`, `B'_e1` on the live inputs, `C'` on the
    /// live states.
    pub(super) step: Step,
    /// `S(j)`: the rows of `I` of the live states (`S P S^T` is `P` on them).
    pub(super) select: DMatrix<f64>,
    /// Free entries of `P(j)`: the live rows and columns.
    pub(super) p_mask: DMatrix<bool>,
    /// `P(j)` on the dead states: fixed to `C'^T C'` there (docs/design-reformulation.md), 0 elsewhere.
    pub(super) p_dead: DMatrix<f64>,
}

pub(super) fn reduced(model: &FaultBufferModel, j: usize, s: f64) -> Reduced {
    let st = step(model, j, s);
    let zero = |m: &DMatrix<f64>, c: usize| m.column(c).iter().all(|&v| v == 0.0);
    let inputs: Vec<usize> = (0..st.b0.ncols()).filter(|&c| !(zero(&st.b0, c) && zero(&st.b1, c))).collect();
    let ne = st.a0.ncols();
    let live: Vec<bool> = (0..ne).map(|c| !(zero(&st.a0, c) && zero(&st.a1, c))).collect();
    let states: Vec<usize> = (0..ne).filter(|&c| live[c]).collect();
    let select = DMatrix::identity(ne, ne).select_rows(&states);
    let p_dead = DMatrix::from_fn(ne, ne, |r, c| if r == c && !live[r] { st.c_out[(r, r)].powi(2) } else { 0.0 });
    Reduced {
        step: Step {
            a0: st.a0.select_columns(&states),
            a1: st.a1.select_columns(&states),
            b0: st.b0.select_columns(&inputs),
            b1: st.b1.select_columns(&inputs),
            c_out: &select * &st.c_out * select.transpose(),
        },
        select,
        p_mask: DMatrix::from_fn(ne, ne, |r, c| live[r] && live[c]),
        p_dead,
    }
}

/// `diag(T(j))` of [`Step`].
fn scaling(model: &FaultBufferModel, j: usize, s: f64) -> Vec<f64> {
    let (n, nf) = model.dims(j);
    std::iter::repeat_n(1.0, n).chain(std::iter::repeat_n(s, nf)).collect()
}

pub(super) fn step(model: &FaultBufferModel, j: usize, s: f64) -> Step {
    let (tj, tn) = (scaling(model, j, s), scaling(model, (j + 1) % model.theta(), s));
    let rows = |m: DMatrix<f64>| DMatrix::from_fn(m.nrows(), m.ncols(), |r, c| m[(r, c)] * tn[r]);
    let cols = |m: DMatrix<f64>| DMatrix::from_fn(m.nrows(), m.ncols(), |r, c| m[(r, c)] / tj[c]);
    Step {
        a0: cols(rows(model.a_e0(j))),
        a1: cols(model.a_e1(j)),
        b0: rows(model.b_e0(j)),
        b1: model.b_e1(j),
        c_out: DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(tj.len(), tj.iter().map(|t| 1.0 / t))),
    }
}

/// How `γ` enters the bounded-real LMI.
#[derive(Clone, Copy)]
pub(super) enum Gamma {
    /// `-γ I` blocks as printed in (5.25).
    Fixed(f64),
    /// A decision variable: `γ` in the `-γ I` blocks of (5.25), `μ = γ²` in the smaller
    /// form (docs/design-reformulation.md).
    Variable(crate::estimate::lmi::ScalarVar),
}

/// `-γ I_k` of (5.25) (`-I_k` when normalised).
fn minus_gamma(gamma: Gamma, k: usize) -> Expr {
    match gamma {
        Gamma::Fixed(g) => Expr::constant(&(DMatrix::identity(k, k) * -g)),
        Gamma::Variable(s) => Expr::scalar(s, &-DMatrix::identity(k, k)),
    }
}

/// The states `p` of `e(k, j+1)` whose row of the bounded-real LMI of step `j` is
/// eliminated (docs/design-reformulation.md): dead at step `j+1` (`P(j+1)` fixed to `c_p` there) with no gain
/// in row `p`, and so is every other row of `p`'s block of `G(j)`: whole blocks only, which
/// [`super::reformulated::solve_reformulated`] relies on when it leaves their entries of `G(j)` out.
pub(super) fn stored_rows(model: &FaultBufferModel, j: usize, next: &Reduced) -> Vec<usize> {
    let mask = model.slack_mask(j);
    let n1 = model.l_mask[j].nrows();
    let no_gain = |p: usize| {
        let row = if p < n1 { model.l_mask[j].row(p).into_owned() } else { model.v_mask[j].row(p - n1).into_owned() };
        row.iter().all(|&free| !free)
    };
    let candidate = |p: usize| next.p_dead[(p, p)] > 0.0 && no_gain(p);
    (0..mask.nrows()).filter(|&p| mask.row(p).iter().enumerate().all(|(c, &free)| !free || candidate(c))).collect()
}

/// The bounded-real LMI of step `j` in the smaller form (docs/design-reformulation.md): rows `stored` of the
/// (1, 1) block eliminated with `G_pp = c_p`, which adds `c_p [a_p; b_p] [a_p; b_p]^T` to the
/// (2, 3) blocks (`a_p`, `b_p` row `p` of `A'_e0`, `B'_e0`); `P(j+1)` is `p_next` plus its
/// fixed dead part, `P(j)` is `p` on the live states; `last` is the (3, 3) block's `-μ I` (or
/// `-I` with the inputs scaled by `input_scale = 1/γ`).
pub(super) fn brl_reduced(
    model: &FaultBufferModel,
    vars: &Vars,
    j: usize,
    (red, next): (&Reduced, &Reduced),
    (p_next, p, g): (MatrixVar, MatrixVar, MatrixVar),
    stored: &[usize],
    (last, input_scale): (Gamma, f64),
) -> BlockMatrix {
    let st = &red.step;
    let (ne1, ne) = st.a0.shape();
    let (b0, b1) = (&st.b0 * input_scale, &st.b1 * input_scale);
    let nw = b0.ncols();
    let keep: Vec<usize> = (0..ne1).filter(|r| !stored.contains(r)).collect();
    let (s1, s1t) = (eye(ne1).select_rows(&keep), eye(ne1).select_columns(&keep));
    let mut elim = DMatrix::zeros(ne + nw, ne + nw);
    for &r in stored {
        let v = nalgebra::DVector::from_iterator(ne + nw, st.a0.row(r).iter().chain(b0.row(r).iter()).copied());
        elim += &v * v.transpose() * next.p_dead[(r, r)];
    }
    let top =
        Expr::term(&s1, p_next, &s1t) + Expr::constant(&(&s1 * &next.p_dead * &s1t)) - Expr::term(&s1, g, &s1t).he();
    let ctc = st.c_out.transpose() * &st.c_out + elim.view((0, 0), (ne, ne));
    BlockMatrix::new(&[keep.len(), ne, nw])
        .block(0, 0, top)
        .block(0, 1, Expr::term(&s1, g, &st.a0) + vars.q_times(model, j, &s1, &st.a1))
        .block(0, 2, Expr::term(&s1, g, &b0) + vars.q_times(model, j, &s1, &b1))
        .block(1, 1, Expr::constant(&ctc) - Expr::term(&red.select, p, &red.select.transpose()))
        .block(1, 2, Expr::constant(&elim.view((0, ne), (ne, nw)).into_owned()))
        .block(2, 2, minus_gamma(last, nw) + Expr::constant(&elim.view((ne, ne), (nw, nw)).into_owned()))
}

/// The bounded-real LMI (5.25) of step `j` with the (1, 1) block `top` (`P(j+1) - 2I`
/// printed, `P(j+1) - G - G^T` reformulated) and `M A_e0 + (Q or Z) A_e1` etc. with `M = I`
/// (printed) or `G` (reformulated); the (2, 4) block is the output matrix `C'^T` (`I` as
/// printed).
pub(super) fn brl(
    model: &FaultBufferModel,
    st: &Step,
    vars: &Vars,
    j: usize,
    top: Expr,
    left: &dyn Fn(&DMatrix<f64>) -> Expr,
    gamma: Gamma,
) -> BlockMatrix {
    let (ne1, ne) = st.a0.shape();
    let nw = st.b0.ncols();
    let out = st.c_out.transpose();
    BlockMatrix::new(&[ne1, ne, nw, st.c_out.nrows()])
        .block(0, 0, top)
        .block(0, 1, left(&st.a0) + vars.q_times(model, j, &eye(ne1), &st.a1))
        .block(0, 2, left(&st.b0) + vars.q_times(model, j, &eye(ne1), &st.b1))
        .block(1, 1, -Expr::var(vars.p[j]))
        .block(1, 3, Expr::constant(&out))
        .block(2, 2, minus_gamma(gamma, nw))
        .block(3, 3, minus_gamma(gamma, st.c_out.nrows()))
}

/// The pole LMI (5.24) (or its dilation) of step `j`: `[top, M A + Q A_e1; *, -τ² P(j)]`
/// with `A = A_e0 - α I` (`(a, a1)`, the columns of the states kept) and `P(j)` the
/// expression `p`.
#[allow(clippy::too_many_arguments)]
pub(super) fn region(
    model: &FaultBufferModel,
    vars: &Vars,
    j: usize,
    top: Expr,
    (a, a1): (&DMatrix<f64>, &DMatrix<f64>),
    p: Expr,
    left: &dyn Fn(&DMatrix<f64>) -> Expr,
    tau: f64,
) -> BlockMatrix {
    BlockMatrix::new(&[a.nrows(), a.ncols()])
        .block(0, 0, top)
        .block(0, 1, left(a) + vars.q_times(model, j, &eye(a.nrows()), a1))
        .block(1, 1, p * -(tau * tau))
}
