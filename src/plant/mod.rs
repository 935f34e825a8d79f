//! Plants: coupled LTI sub-systems (3.6), the three-tank benchmark (3.17)-(3.18), its
//! generalisation to a chain of N tanks ([`chain`]) and the Torricelli physics both run in
//! the simulator ([`tanks`]).
//!
//! A [`CoupledPlant`] is the continuous-time description every later step starts from:
//!
//! ```text
//!   dx_i/dt = A_ii x_i + B_i u_i + Σ_{j≠i} A_ij x_j + B_d,i d_i + E_f,i f_i + c_i
//!   y_i     = C_i x_i + F_f,i f_i ,                                   i = 1..N
//! ```
//!
//! sampled with period `T_cyc,i`. The constant `c_i` is a known input: the Taylor
//! constant `f(x0, u0)` of a linearisation at a point that is not an equilibrium
//! (DESIGN.md section 8, reading 2); it is zero for plants given directly as LTI.
//! Units are SI, time in seconds.

pub mod chain;
pub mod operating_point;
pub mod tanks;
pub mod three_tank;

use nalgebra::{DMatrix, DVector};

/// Errors in a plant description. Every variant names the offending field, relative to
/// the plant (`subsystems[1].b`, `couplings[0].a`, ...).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PlantError {
    /// A matrix or vector has the wrong size.
    #[error("{field}: expected {expected}, got {got}")]
    Dimension {
        /// The field.
        field: String,
        /// What the other fields imply, e.g. `2 rows (the rows of a)`.
        expected: String,
        /// What was given.
        got: String,
    },
    /// A value is NaN or infinite.
    #[error("{field}: every entry must be finite")]
    NotFinite {
        /// The field.
        field: String,
    },
    /// A value that must be positive is not.
    #[error("{field}: must be > 0, got {value}")]
    NotPositive {
        /// The field.
        field: String,
        /// The value given.
        value: f64,
    },
    /// A name refers to no sub-system.
    #[error("{field}: no sub-system is named `{name}`")]
    UnknownSubsystem {
        /// The field.
        field: String,
        /// The name given.
        name: String,
    },
    /// Two sub-systems share a name, or a coupling is given twice.
    #[error("{field}: `{name}` is given twice")]
    Duplicate {
        /// The field.
        field: String,
        /// The repeated name.
        name: String,
    },
    /// A coupling from a sub-system to itself (that is `A_ii`, given as `a`).
    #[error("{field}: a coupling from `{name}` to itself; put it in that sub-system's `a`")]
    SelfCoupling {
        /// The field.
        field: String,
        /// The sub-system.
        name: String,
    },
    /// The plant has no sub-system.
    #[error("{field}: at least one sub-system is needed")]
    Empty {
        /// The field.
        field: String,
    },
    /// A physical parameter set that has no valid linearisation.
    #[error("{field}: {message}")]
    Physical {
        /// The field.
        field: String,
        /// What is wrong.
        message: String,
    },
}

impl PlantError {
    /// The field the error is about, relative to the plant.
    pub fn field(&self) -> &str {
        match self {
            PlantError::Dimension { field, .. }
            | PlantError::NotFinite { field }
            | PlantError::NotPositive { field, .. }
            | PlantError::UnknownSubsystem { field, .. }
            | PlantError::Duplicate { field, .. }
            | PlantError::SelfCoupling { field, .. }
            | PlantError::Empty { field }
            | PlantError::Physical { field, .. } => field,
        }
    }
}

/// One sub-system of (3.6) with its sampling period.
#[derive(Debug, Clone, PartialEq)]
pub struct Subsystem {
    /// Unique name (used in schedules, topics and error messages).
    pub name: String,
    /// Sampling period `T_cyc,i` in seconds.
    pub t_cyc: f64,
    /// `A_ii`, `n_i x n_i`.
    pub a: DMatrix<f64>,
    /// `B_i`, `n_i x q_i` (`q_i` may be 0).
    pub b: DMatrix<f64>,
    /// `C_i`, `m_i x n_i`.
    pub c: DMatrix<f64>,
    /// `B_d,i`, `n_i x p_i` (process disturbance input).
    pub bd: DMatrix<f64>,
    /// `E_f,i`, `n_i x s_i` (fault into the dynamics).
    pub ef: DMatrix<f64>,
    /// `F_f,i`, `m_i x s_i` (fault into the measurement).
    pub ff: DMatrix<f64>,
    /// Known constant input `c_i`, length `n_i` (Taylor constant of a linearisation).
    pub affine: DVector<f64>,
    /// Names of the `s_i` fault channels, e.g. `tank1.sensor`.
    pub fault_channels: Vec<String>,
}

/// Where a fault channel enters the plant (3.6): through `F_f,i` alone, a sensor fault in
/// the output's units, or through `E_f,i`, an actuator (or process) fault in the units of
/// the dynamics' input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultEntry {
    /// `E_f,i` column zero: the fault adds to the measurement only.
    Sensor,
    /// `E_f,i` column non-zero: the fault drives the dynamics.
    Actuator,
}

impl Subsystem {
    /// A sub-system with no disturbance, fault or constant input: `(A_ii, B_i, C_i)` only.
    /// `B_d,i = I` is the usual default for process noise; add it with [`Self::with_bd`].
    pub fn new(name: impl Into<String>, t_cyc: f64, a: DMatrix<f64>, b: DMatrix<f64>, c: DMatrix<f64>) -> Self {
        let n = a.nrows();
        let m = c.nrows();
        Subsystem {
            name: name.into(),
            t_cyc,
            a,
            b,
            c,
            bd: DMatrix::zeros(n, 0),
            ef: DMatrix::zeros(n, 0),
            ff: DMatrix::zeros(m, 0),
            affine: DVector::zeros(n),
            fault_channels: Vec::new(),
        }
    }

    /// Sets `B_d,i`.
    pub fn with_bd(mut self, bd: DMatrix<f64>) -> Self {
        self.bd = bd;
        self
    }

    /// Sets the fault inputs `E_f,i`, `F_f,i` and names their channels.
    pub fn with_faults(mut self, ef: DMatrix<f64>, ff: DMatrix<f64>, channels: Vec<String>) -> Self {
        self.ef = ef;
        self.ff = ff;
        self.fault_channels = channels;
        self
    }

    /// Sets the known constant input `c_i`.
    pub fn with_affine(mut self, affine: DVector<f64>) -> Self {
        self.affine = affine;
        self
    }

    /// State dimension `n_i`.
    pub fn n(&self) -> usize {
        self.a.nrows()
    }
    /// Input dimension `q_i`.
    pub fn q(&self) -> usize {
        self.b.ncols()
    }
    /// Output dimension `m_i`.
    pub fn m(&self) -> usize {
        self.c.nrows()
    }
    /// Disturbance dimension `p_i`.
    pub fn p(&self) -> usize {
        self.bd.ncols()
    }
    /// Fault dimension `s_i`.
    pub fn s(&self) -> usize {
        self.ef.ncols()
    }
}

/// A coupling block `A_ij` of (3.6): the effect of `x_from` on `dx_to/dt`.
#[derive(Debug, Clone, PartialEq)]
pub struct Coupling {
    /// Index `i` of the driven sub-system.
    pub to: usize,
    /// Index `j` of the driving sub-system.
    pub from: usize,
    /// `A_ij`, `n_i x n_j`.
    pub a: DMatrix<f64>,
}

/// The coupled plant (3.6): sub-systems in index order and their couplings.
#[derive(Debug, Clone, PartialEq)]
pub struct CoupledPlant {
    subsystems: Vec<Subsystem>,
    couplings: Vec<Coupling>,
}

/// `Ok` if `v` is finite and positive, else [`PlantError::NotPositive`] naming `field`.
pub(crate) fn positive(field: &str, v: f64) -> Result<(), PlantError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(PlantError::NotPositive { field: field.into(), value: v })
    }
}

fn check_shape(field: String, m: &DMatrix<f64>, rows: usize, cols: usize, what: &str) -> Result<(), PlantError> {
    if m.shape() != (rows, cols) {
        return Err(PlantError::Dimension {
            field,
            expected: format!("{rows}x{cols} ({what})"),
            got: format!("{}x{}", m.nrows(), m.ncols()),
        });
    }
    if m.iter().any(|v| !v.is_finite()) {
        return Err(PlantError::NotFinite { field });
    }
    Ok(())
}

impl CoupledPlant {
    /// Validates sizes and names and builds the plant.
    ///
    /// # Errors
    /// A [`PlantError`] naming the first inconsistent field: matrix sizes that do not
    /// agree with `A_ii` and `C_i`, non-finite entries, a non-positive `t_cyc`, repeated
    /// names, couplings to unknown or the same sub-system, or a coupling given twice.
    pub fn new(subsystems: Vec<Subsystem>, couplings: Vec<Coupling>) -> Result<Self, PlantError> {
        if subsystems.is_empty() {
            return Err(PlantError::Empty { field: "subsystems".into() });
        }
        for (k, s) in subsystems.iter().enumerate() {
            let f = |name: &str| format!("subsystems[{k}].{name}");
            if subsystems[..k].iter().any(|o| o.name == s.name) {
                return Err(PlantError::Duplicate { field: f("name"), name: s.name.clone() });
            }
            if !(s.t_cyc.is_finite() && s.t_cyc > 0.0) {
                return Err(PlantError::NotPositive { field: f("t_cyc"), value: s.t_cyc });
            }
            let n = s.a.nrows();
            if n == 0 {
                return Err(PlantError::Dimension {
                    field: f("a"),
                    expected: "a non-empty square matrix".into(),
                    got: "0x0".into(),
                });
            }
            check_shape(f("a"), &s.a, n, n, "square")?;
            check_shape(f("b"), &s.b, n, s.b.ncols(), "rows of a")?;
            check_shape(f("c"), &s.c, s.c.nrows(), n, "columns = rows of a")?;
            check_shape(f("bd"), &s.bd, n, s.bd.ncols(), "rows of a")?;
            check_shape(f("ef"), &s.ef, n, s.ef.ncols(), "rows of a")?;
            check_shape(f("ff"), &s.ff, s.c.nrows(), s.ef.ncols(), "rows of c, columns of ef")?;
            if s.affine.len() != n {
                return Err(PlantError::Dimension {
                    field: f("affine"),
                    expected: format!("{n} entries (rows of a)"),
                    got: format!("{}", s.affine.len()),
                });
            }
            if s.affine.iter().any(|v| !v.is_finite()) {
                return Err(PlantError::NotFinite { field: f("affine") });
            }
            if s.fault_channels.len() != s.ef.ncols() {
                return Err(PlantError::Dimension {
                    field: f("fault_channels"),
                    expected: format!("{} names (columns of ef)", s.ef.ncols()),
                    got: format!("{}", s.fault_channels.len()),
                });
            }
        }
        for (k, c) in couplings.iter().enumerate() {
            let field = format!("couplings[{k}]");
            let n = subsystems.len();
            if c.to >= n || c.from >= n {
                return Err(PlantError::UnknownSubsystem { field, name: format!("index {}", c.to.max(c.from)) });
            }
            if c.to == c.from {
                return Err(PlantError::SelfCoupling { field, name: subsystems[c.to].name.clone() });
            }
            if couplings[..k].iter().any(|o| o.to == c.to && o.from == c.from) {
                return Err(PlantError::Duplicate {
                    field,
                    name: format!("{} <- {}", subsystems[c.to].name, subsystems[c.from].name),
                });
            }
            check_shape(
                format!("couplings[{k}].a"),
                &c.a,
                subsystems[c.to].n(),
                subsystems[c.from].n(),
                "state sizes of `to` x `from`",
            )?;
        }
        Ok(CoupledPlant { subsystems, couplings })
    }

    /// The sub-systems in index order.
    pub fn subsystems(&self) -> &[Subsystem] {
        &self.subsystems
    }

    /// The coupling blocks.
    pub fn couplings(&self) -> &[Coupling] {
        &self.couplings
    }

    /// Number of sub-systems `N`.
    pub fn len(&self) -> usize {
        self.subsystems.len()
    }

    /// Always false: a plant has at least one sub-system.
    pub fn is_empty(&self) -> bool {
        self.subsystems.is_empty()
    }

    /// `A_ij`, or `None` where sub-system `j` does not drive sub-system `i`.
    pub fn coupling(&self, i: usize, j: usize) -> Option<&DMatrix<f64>> {
        self.couplings.iter().find(|c| c.to == i && c.from == j).map(|c| &c.a)
    }

    /// Index of the sub-system called `name`.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.subsystems.iter().position(|s| s.name == name)
    }

    /// Offsets of each sub-system's block in a stacked vector whose block sizes are
    /// `size(i)`; the last entry is the total.
    pub fn offsets(&self, size: impl Fn(&Subsystem) -> usize) -> Vec<usize> {
        let mut out = Vec::with_capacity(self.len() + 1);
        let mut acc = 0;
        out.push(0);
        for s in &self.subsystems {
            acc += size(s);
            out.push(acc);
        }
        out
    }

    /// Names of all fault channels, sub-system by sub-system (the order of `f`).
    pub fn fault_channels(&self) -> Vec<String> {
        self.subsystems.iter().flat_map(|s| s.fault_channels.iter().cloned()).collect()
    }

    /// Where each fault channel enters ([`FaultEntry`]), in the order of [`Self::fault_channels`].
    pub fn fault_entries(&self) -> Vec<FaultEntry> {
        let entry = |s: &Subsystem, k: usize| {
            if s.ef.column(k).iter().all(|&v| v == 0.0) {
                FaultEntry::Sensor
            } else {
                FaultEntry::Actuator
            }
        };
        self.subsystems.iter().flat_map(|s| (0..s.s()).map(move |k| entry(s, k))).collect()
    }

    /// The whole continuous-time model `(A, B, C)` of (3.6) with stacked states, inputs and
    /// outputs in sub-system order (used to compare the lifted model with the exact
    /// continuous-time plant).
    pub fn continuous(&self) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
        let xo = self.offsets(Subsystem::n);
        let uo = self.offsets(Subsystem::q);
        let yo = self.offsets(Subsystem::m);
        let (n, q, m) = (xo[self.len()], uo[self.len()], yo[self.len()]);
        let mut a = DMatrix::zeros(n, n);
        let mut b = DMatrix::zeros(n, q);
        let mut c = DMatrix::zeros(m, n);
        for (i, s) in self.subsystems.iter().enumerate() {
            a.view_mut((xo[i], xo[i]), (s.n(), s.n())).copy_from(&s.a);
            b.view_mut((xo[i], uo[i]), (s.n(), s.q())).copy_from(&s.b);
            c.view_mut((yo[i], xo[i]), (s.m(), s.n())).copy_from(&s.c);
        }
        for cp in &self.couplings {
            a.view_mut((xo[cp.to], xo[cp.from]), cp.a.shape()).copy_from(&cp.a);
        }
        (a, b, c)
    }
}
