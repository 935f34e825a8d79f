use super::solve::judge;
use super::*;
use nalgebra::DMatrix;
use nalgebra::{Complex, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn eye(n: usize) -> DMatrix<f64> {
    DMatrix::identity(n, n)
}

/// A stable 3x3 `A` (`||A||_inf = 0.9`).
fn stable_a() -> DMatrix<f64> {
    DMatrix::from_row_slice(3, 3, &[0.5, 0.2, 0.0, -0.1, 0.5, 0.3, 0.2, 0.0, 0.4])
}

/// An unstable 3x3 `A` (eigenvalues 1.2, 0.5, -0.3).
fn unstable_a() -> DMatrix<f64> {
    DMatrix::from_row_slice(3, 3, &[1.2, 0.3, 0.0, 0.0, 0.5, 0.1, 0.0, 0.0, -0.3])
}

/// Reference solution of `A^T P A - P = -Q` by vectorisation:
/// `(A^T kron A^T - I) vec P = -vec Q`, solved by LU.
fn lyapunov_reference(a: &DMatrix<f64>, q: &DMatrix<f64>) -> DMatrix<f64> {
    let n = a.nrows();
    let at = a.transpose();
    let k = at.kronecker(&at) - eye(n * n);
    let vec_p = k.lu().solve(&-DVector::from_column_slice(q.as_slice())).expect("A has reciprocal eigenvalues");
    DMatrix::from_column_slice(n, n, vec_p.as_slice())
}

/// `A^T P A - P`.
fn lyapunov(a: &DMatrix<f64>, p: MatrixVar) -> Expr {
    Expr::term(&a.transpose(), p, a) - Expr::var(p)
}

/// `min tr P  s.t.  A^T P A - P + I <= 0`.
fn lyapunov_trace_problem(a: &DMatrix<f64>) -> Result<(Problem, MatrixVar), LmiError> {
    let mut problem = Problem::new();
    let p = problem.symmetric("P", a.nrows());
    let f = lyapunov(a, p) + Expr::identity(a.nrows());
    problem.constrain("Lyapunov", BlockMatrix::single(a.nrows(), f), Sense::NegativeSemidefinite)?;
    problem.minimize(&Objective::new().trace(p))?;
    Ok((problem, p))
}

/// `A^T P A - P << 0`, `P >> I`: feasible iff `A` is Schur stable.
fn lyapunov_strict_problem(a: &DMatrix<f64>) -> Result<Problem, LmiError> {
    let n = a.nrows();
    let mut problem = Problem::new();
    let p = problem.symmetric("P", n);
    problem.constrain("Lyapunov", BlockMatrix::single(n, lyapunov(a, p)), Sense::NegativeDefinite)?;
    problem.constrain("P > I", BlockMatrix::single(n, Expr::var(p) - Expr::identity(n)), Sense::PositiveDefinite)?;
    Ok(problem)
}

/// The 2-state stable system `(A, B, C)` of the bounded-real test.
fn brl_system() -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    (
        DMatrix::from_row_slice(2, 2, &[0.6, 0.5, -0.4, 0.7]),
        DMatrix::from_row_slice(2, 1, &[1.0, 0.5]),
        DMatrix::from_row_slice(1, 2, &[1.0, -0.5]),
    )
}

/// Discrete bounded-real lemma with `g = gamma^2`:
/// `[A^T P A - P + C^T C, A^T P B; B^T P A, B^T P B - g I] <= 0`, `min g`.
fn brl_problem(a: &DMatrix<f64>, b: &DMatrix<f64>, c: &DMatrix<f64>) -> Result<(Problem, ScalarVar), LmiError> {
    let mut problem = Problem::new();
    let p = problem.symmetric("P", a.nrows());
    let g = problem.scalar("gamma^2");
    let f = BlockMatrix::new(&[a.nrows(), b.ncols()])
        .block(0, 0, lyapunov(a, p) + Expr::constant(&(c.transpose() * c)))
        .block(0, 1, Expr::term(&a.transpose(), p, b))
        .block(1, 1, Expr::term(&b.transpose(), p, b) - Expr::scalar(g, &eye(b.ncols())));
    problem.constrain("brl", f, Sense::NegativeSemidefinite)?;
    problem.minimize(&Objective::new().scalar(g, 1.0))?;
    Ok((problem, g))
}

/// `max_w |C (e^{jw} I - A)^{-1} B|` over 20001 frequencies in `[0, pi]` (SISO).
fn hinf_norm_by_sweep(a: &DMatrix<f64>, b: &DMatrix<f64>, c: &DMatrix<f64>) -> f64 {
    let n = a.nrows();
    let to_c = |m: &DMatrix<f64>| m.map(|v| Complex::new(v, 0.0));
    let (ac, bc, cc) = (to_c(a), to_c(b), to_c(c));
    (0..=20000)
        .map(|k| {
            let w = std::f64::consts::PI * k as f64 / 20000.0;
            let z = DMatrix::<Complex<f64>>::identity(n, n) * Complex::new(w.cos(), w.sin()) - &ac;
            let x = z.lu().solve(&bc).expect("A has an eigenvalue on the unit circle");
            (&cc * x)[(0, 0)].norm()
        })
        .fold(0.0, f64::max)
}

/// A problem exercising every kind of term: `[He(P A - L C) + g I, (L^T A + C)^T; *, I - g I - C P C^T] >> 0`
/// with a masked `L`, the off-diagonal block given below the diagonal.
fn mixed_problem() -> Result<Problem, LmiError> {
    let a = stable_a();
    let c = DMatrix::from_row_slice(2, 3, &[1.0, 0.0, -1.0, 0.5, 2.0, 0.0]);
    let mut problem = Problem::new();
    let p = problem.symmetric("P", 3);
    let l = problem.full_structured("L", &DMatrix::from_row_slice(3, 2, &[true, false, true, true, false, true]));
    let g = problem.scalar("g");
    let f = BlockMatrix::new(&[3, 2])
        .block(0, 0, (Expr::right_mul(p, &a) - Expr::term(&eye(3), l, &c)).he() + Expr::scalar(g, &eye(3)))
        .block(1, 0, Expr::term_t(&eye(2), l, &a) + Expr::constant(&c))
        .block(1, 1, Expr::identity(2) - Expr::scalar(g, &eye(2)) - Expr::term(&c, p, &c.transpose()));
    problem.constrain("mixed", f, Sense::PositiveDefinite)?;
    problem.constrain(
        "cancelling",
        BlockMatrix::single(3, Expr::var(p) - Expr::var(p)),
        Sense::NegativeSemidefinite,
    )?;
    Ok(problem)
}

#[test]
fn conic_data_reproduce_the_lmi() -> Result<(), LmiError> {
    let problem = mixed_problem()?;
    let settings = LmiSettings::builder().eps(1e-3).build()?;
    let data = problem.conic(&settings, false);
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0003);
    let x: Vec<f64> = (0..problem.decisions()).map(|_| rng.gen_range(-1.0..1.0)).collect();
    // s = b - A x
    let mut s = data.b.clone();
    for (col, xc) in x.iter().enumerate() {
        for idx in data.a.colptr[col]..data.a.colptr[col + 1] {
            s[data.a.rowval[idx]] -= data.a.nzval[idx] * xc;
        }
    }
    let values: Vec<DMatrix<f64>> = problem.vars.iter().map(|v| v.value(&x)).collect();
    let lmi = &problem.lmis[0];
    let expected = -problem.evaluate(lmi, &values) - eye(5) * settings.eps;
    let err = (svec::smat(&s[..svec::dim(5)], 5) - &expected).amax();
    assert!(err <= 1e-12 * expected.amax(), "smat(b - A x) differs from -G(x) - eps I by {err:e}");
    Ok(())
}

#[test]
fn sparse_a_holds_no_exact_zeros() -> Result<(), LmiError> {
    let data = mixed_problem()?.conic(&LmiSettings::default(), false);
    assert!(data.a.nzval.iter().all(|v| *v != 0.0), "A stores an exact zero");
    Ok(())
}

#[test]
fn lyapunov_trace_min_equals_lyapunov_equation() -> Result<(), LmiError> {
    let a = stable_a();
    let (problem, p) = lyapunov_trace_problem(&a)?;
    let solution = problem.solve(&LmiSettings::default())?;
    let reference = lyapunov_reference(&a, &eye(3));
    let err = (solution.value(p) - &reference).amax() / reference.amax();
    assert!(err < 1e-6, "P differs from the Lyapunov solution by {err:e} (relative)");
    Ok(())
}

#[test]
fn lyapunov_multiplier_solves_the_dual_equation() -> Result<(), LmiError> {
    // Stationarity of tr P + tr(Z (A^T P A - P + I)) in P: A Z A^T - Z + I = 0.
    let a = stable_a();
    let (problem, _) = lyapunov_trace_problem(&a)?;
    let z = problem.solve(&LmiSettings::default())?.multiplier(0).clone();
    let residual = (&a * &z * a.transpose() - &z + eye(3)).amax();
    assert!(residual < 1e-6 * z.amax(), "A Z A^T - Z + I = {residual:e}");
    Ok(())
}

#[test]
fn contradictory_lmis_are_infeasible() -> Result<(), LmiError> {
    let mut problem = Problem::new();
    let p = problem.symmetric("P", 2);
    problem.constrain("P > 0", BlockMatrix::single(2, Expr::var(p)), Sense::PositiveDefinite)?;
    problem.constrain("P < 0", BlockMatrix::single(2, Expr::var(p)), Sense::NegativeDefinite)?;
    let result = problem.solve(&LmiSettings::default());
    assert!(matches!(result, Err(LmiError::Infeasible { certificate: Certificate::Primal, .. })), "{result:?}");
    Ok(())
}

#[test]
fn unstable_lyapunov_is_infeasible() -> Result<(), LmiError> {
    let result = lyapunov_strict_problem(&unstable_a())?.solve(&LmiSettings::default());
    assert!(matches!(result, Err(LmiError::Infeasible { certificate: Certificate::Primal, .. })), "{result:?}");
    Ok(())
}

#[test]
fn unbounded_objective_is_dual_infeasible() -> Result<(), LmiError> {
    let mut problem = Problem::new();
    let p = problem.symmetric("P", 2);
    problem.constrain("P < 0", BlockMatrix::single(2, Expr::var(p)), Sense::NegativeDefinite)?;
    problem.minimize(&Objective::new().trace(p))?;
    let result = problem.solve(&LmiSettings::default());
    assert!(matches!(result, Err(LmiError::Infeasible { certificate: Certificate::Dual, .. })), "{result:?}");
    Ok(())
}

#[test]
fn iteration_limit_is_unknown() -> Result<(), LmiError> {
    let (problem, _) = lyapunov_trace_problem(&stable_a())?;
    let result = problem.solve(&LmiSettings::builder().max_iter(1).build()?);
    assert!(matches!(&result, Err(LmiError::Unknown { status, .. }) if status == "MaxIterations"), "{result:?}");
    Ok(())
}

#[test]
fn feasp_of_unstable_lyapunov_is_positive() -> Result<(), LmiError> {
    let feasp = lyapunov_strict_problem(&unstable_a())?.feasp(&LmiSettings::default())?;
    assert!(feasp.t_min > 0.0, "t_min = {}", feasp.t_min);
    Ok(())
}

#[test]
fn feasp_of_stable_lyapunov_is_negative() -> Result<(), LmiError> {
    let feasp = lyapunov_strict_problem(&stable_a())?.feasp(&LmiSettings::default())?;
    assert!(feasp.t_min < 0.0, "t_min = {}", feasp.t_min);
    Ok(())
}

#[test]
fn masked_full_variable_keeps_its_zeros() -> Result<(), LmiError> {
    // min g  s.t.  [g I, (L - M)^T; L - M, I] >= 0, i.e. ||L - M||_2^2 <= g, with L(0, 1) and L(2, 0)
    // fixed at 0: the optimum is g = max(M(0,1)^2, M(2,0)^2) = 0.64 and needs nonzero L there.
    let m = DMatrix::from_row_slice(3, 2, &[1.0, 0.8, 0.5, -0.3, 0.6, 0.9]);
    let mask = DMatrix::from_row_slice(3, 2, &[true, false, true, true, false, true]);
    let mut problem = Problem::new();
    let l = problem.full_structured("L", &mask);
    let g = problem.scalar("g");
    let f = BlockMatrix::new(&[2, 3])
        .block(0, 0, Expr::scalar(g, &eye(2)))
        .block(1, 0, Expr::var(l) - Expr::constant(&m))
        .block(1, 1, Expr::identity(3));
    problem.constrain("norm bound", f, Sense::PositiveSemidefinite)?;
    problem.minimize(&Objective::new().scalar(g, 1.0))?;
    let solution = problem.solve(&LmiSettings::default())?;
    let value = solution.value(l);
    assert!(value[(0, 1)] == 0.0 && value[(2, 0)] == 0.0, "L = {value}");
    assert!((solution.scalar(g) - 0.64).abs() < 1e-6, "g = {}", solution.scalar(g));
    Ok(())
}

#[test]
fn masked_symmetric_variable_keeps_its_zeros() -> Result<(), LmiError> {
    // Free: the diagonal and (0, 1); the unstructured optimum has P(0, 2), P(1, 2) != 0.
    let a = stable_a();
    let mask = DMatrix::from_row_slice(3, 3, &[true, true, false, true, true, false, false, false, true]);
    let mut problem = Problem::new();
    let p = problem.symmetric_structured("P", &mask)?;
    let f = lyapunov(&a, p) + Expr::identity(3);
    problem.constrain("Lyapunov", BlockMatrix::single(3, f), Sense::NegativeSemidefinite)?;
    problem.minimize(&Objective::new().trace(p))?;
    let value = problem.solve(&LmiSettings::default())?.value(p).clone();
    let reference = lyapunov_reference(&a, &eye(3));
    assert!(reference[(0, 2)].abs() > 1e-3, "the test needs an unstructured optimum with P(0, 2) != 0");
    assert!(value[(0, 2)] == 0.0 && value[(1, 2)] == 0.0 && value[(2, 0)] == 0.0, "P = {value}");
    Ok(())
}

#[test]
fn bounded_real_gamma_equals_hinf_norm() -> Result<(), LmiError> {
    let (a, b, c) = brl_system();
    let (problem, g) = brl_problem(&a, &b, &c)?;
    let gamma = problem.solve(&LmiSettings::default())?.scalar(g).sqrt();
    let reference = hinf_norm_by_sweep(&a, &b, &c);
    assert!((gamma - reference).abs() < 1e-4 * reference, "gamma = {gamma}, sweep = {reference}");
    Ok(())
}

#[test]
fn bad_factor_names_lmi_and_block() {
    let (a, _, c) = brl_system();
    let b3 = DMatrix::from_row_slice(3, 1, &[1.0, 0.5, 0.0]);
    let result = brl_problem(&a, &b3, &c);
    assert!(
        matches!(&result, Err(LmiError::Dimension { lmi, block: (0, 1), .. }) if lmi == "brl"),
        "{:?}",
        result.err()
    );
}

#[test]
fn term_of_wrong_shape_names_lmi_and_block() {
    let mut problem = Problem::new();
    let p = problem.symmetric("P", 2);
    let f = BlockMatrix::new(&[2, 1]).block(0, 0, Expr::var(p)).block(1, 1, Expr::identity(2));
    let result = problem.constrain("shape", f, Sense::NegativeDefinite);
    assert!(matches!(&result, Err(LmiError::Dimension { lmi, block: (1, 1), .. }) if lmi == "shape"), "{result:?}");
}

#[test]
fn block_index_out_of_range_is_a_dimension_error() {
    let mut problem = Problem::new();
    let f = BlockMatrix::new(&[2, 1]).block(2, 0, Expr::zero());
    let result = problem.constrain("range", f, Sense::NegativeDefinite);
    assert!(matches!(&result, Err(LmiError::Dimension { block: (2, 0), .. })), "{result:?}");
}

#[test]
fn block_given_in_both_triangles_is_refused() {
    let mut problem = Problem::new();
    let x = problem.full("X", 2, 1);
    let f = BlockMatrix::new(&[2, 1]).block(0, 1, Expr::var(x)).block(1, 0, Expr::var(x).transpose());
    let result = problem.constrain("twice", f, Sense::NegativeDefinite);
    assert!(matches!(&result, Err(LmiError::BlockTwice { block: (1, 0), .. })), "{result:?}");
}

#[test]
fn asymmetric_diagonal_block_is_refused() {
    let mut problem = Problem::new();
    let p = problem.symmetric("P", 3);
    let result =
        problem.constrain("PA", BlockMatrix::single(3, Expr::right_mul(p, &stable_a())), Sense::NegativeDefinite);
    assert!(matches!(&result, Err(LmiError::NotSymmetric { block: 0, .. })), "{result:?}");
}

#[test]
fn asymmetric_mask_is_refused() {
    let mask = DMatrix::from_row_slice(2, 2, &[true, true, false, true]);
    let result = Problem::new().symmetric_structured("P", &mask);
    assert!(matches!(&result, Err(LmiError::BadMask { variable }) if variable == "P"), "{result:?}");
}

#[test]
fn foreign_variable_is_refused() {
    let p = Problem::new().symmetric("P", 2);
    let mut problem = Problem::new();
    let result = problem.constrain("foreign", BlockMatrix::single(2, Expr::var(p)), Sense::NegativeDefinite);
    assert!(matches!(&result, Err(LmiError::ForeignVariable { .. })), "{result:?}");
}

#[test]
fn trace_of_non_square_variable_is_refused() {
    let mut problem = Problem::new();
    let x = problem.full("X", 2, 3);
    let result = problem.minimize(&Objective::new().trace(x));
    assert!(matches!(&result, Err(LmiError::Objective { .. })), "{result:?}");
}

#[test]
fn negative_eps_is_refused() {
    let result = LmiSettings::builder().eps(-1e-6).build();
    assert!(matches!(&result, Err(LmiError::Settings { field: "eps", .. })), "{result:?}");
}

#[test]
fn feasp_needs_a_strict_lmi() -> Result<(), LmiError> {
    let (problem, _) = lyapunov_trace_problem(&stable_a())?;
    let result = problem.feasp(&LmiSettings::default());
    assert!(matches!(&result, Err(LmiError::NoStrictLmi)), "{:?}", result.err());
    Ok(())
}

#[test]
fn strict_check_needs_a_negative_eigenvalue() {
    assert_eq!((judge(true, None, -1e-12, 1.0, 1e-6).1, judge(true, None, 0.0, 1.0, 1e-6).1), (true, false));
}

#[test]
fn non_strict_check_allows_check_tol_relative_to_the_norm() {
    let passes = [
        judge(false, None, 1e-6, 0.5, 1e-6).1,
        judge(false, None, 1.5e-6, 0.5, 1e-6).1,
        judge(false, None, 1.5e-5, 10.0, 1e-6).1,
    ];
    assert_eq!(passes, [true, false, false]);
}

#[test]
fn feasp_check_is_relative_to_t() {
    assert_eq!(
        (judge(true, Some(-2.0), -2.0, 3.0, 1e-6).1, judge(true, Some(-2.0), -1.99, 3.0, 1e-6).1),
        (true, false)
    );
}
