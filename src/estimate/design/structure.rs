//! The block structure of the Lyapunov matrices `P(j)` of the structured design: the
//! reformulated LMIs ([`super`], reading 9) with `P(j)` (and `P_r(j)` of a spectral-radius
//! bound) restricted to blocks along the sub-systems.
//!
//! The slack `G(j)` is block diagonal over the samples already ([`FaultBufferModel::slack_mask`]),
//! finer than the sub-systems, and the gains keep the patterns of (5.6)/(5.7) and
//! (5.14)/(5.15). With `P(j)` structured too, every entry of the bounded-real LMI of step `j`
//! joins two rows of one sub-system or of two coupled ones, so the aggregate sparsity of the
//! LMI follows the plant's interconnection graph and clarabel's chordal decomposition splits
//! its PSD cone into cliques of neighbouring sub-systems ([`crate::estimate::lmi::Report::cones`]).
//! A restriction of `P(j)` can only raise the minimal `γ`: the price of the structure.

use super::FaultBufferModel;
use nalgebra::DMatrix;

/// Which entries of `P(j)` are decisions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LyapunovStructure {
    /// Full symmetric over the live states (`method: reformulated`).
    #[default]
    Full,
    /// One block per sub-system: its lifted samples and its fault buffer, zero between
    /// sub-systems.
    BlockDiagonal,
    /// The blocks of [`LyapunovStructure::BlockDiagonal`] and the off-diagonal blocks of every
    /// pair of sub-systems the plant couples ([`FaultBufferModel::coupling`]).
    Coupled,
}

impl LyapunovStructure {
    /// The free entries of `P(j)` allowed by the structure (`n_e(j) x n_e(j)`); `None` for
    /// [`LyapunovStructure::Full`].
    pub fn mask(self, model: &FaultBufferModel, j: usize) -> Option<DMatrix<bool>> {
        let coupled = match self {
            LyapunovStructure::Full => return None,
            LyapunovStructure::BlockDiagonal => DMatrix::from_element(model.subsystems(), model.subsystems(), false),
            LyapunovStructure::Coupled => model.coupling(),
        };
        let sub = model.row_subsystems(j);
        Some(DMatrix::from_fn(sub.len(), sub.len(), |r, c| sub[r] == sub[c] || coupled[(sub[r], sub[c])]))
    }

    /// `structured` unless [`LyapunovStructure::Full`] (`reformulated`): the method's name.
    pub fn method(self) -> &'static str {
        match self {
            LyapunovStructure::Full => "reformulated",
            LyapunovStructure::BlockDiagonal | LyapunovStructure::Coupled => "structured",
        }
    }
}
