//! What a solve builds from the NLP's structure alone (sparsity patterns, the QP row
//! layout, the Hessian model with its symbolic factorisation, the QP subproblem with its
//! Clarabel solvers and active-set `LDL'` analysis), kept by the solver for the next solve
//! of an NLP with the same structure: a replan that moved an obstacle or the initial
//! state changes values only.

use crate::coo::CooPattern;
use crate::hessian::HessianModel;
use crate::layout::Layout;
use crate::qp::QpSubproblem;

/// The structure-dependent parts of a solve.
pub(crate) struct Workspace {
    /// The layout the parts were built for (its bound values belong to the last solve).
    pub layout: Layout,
    pub jac: CooPattern,
    pub hess_rows: Vec<usize>,
    pub hess_cols: Vec<usize>,
    pub hessian: HessianModel,
    pub qp: QpSubproblem,
}

impl Workspace {
    /// Whether the parts fit an NLP with this row layout and these Jacobian and Hessian
    /// patterns.
    pub(crate) fn fits(
        &self,
        layout: &Layout,
        jac: (&[usize], &[usize]),
        hess: (&[usize], &[usize]),
    ) -> bool {
        self.layout.g_rows == layout.g_rows
            && self.layout.y_rows == layout.y_rows
            && self.jac.rows == jac.0
            && self.jac.cols == jac.1
            && self.hess_rows == hess.0
            && self.hess_cols == hess.1
    }
}
