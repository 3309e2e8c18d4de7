//! How the general [`Terms`](crate::terms::Terms) enter the transcription, beyond the
//! running cost (which is quadratured with the diagonal cost, see `psi` and
//! `cost_gradient`): the terminal cost `phi(x_{N-1}, T)` with `T = (N - 1) dT`, and the
//! path-constraint rows `lo <= h(z_k) <= hi` at every node, placed after the obstacle rows
//! (`nh` rows per node, node-major).

use super::Transcription;

/// Structure and scratch space of the terminal cost and the path constraints.
#[derive(Debug, Clone, Default)]
pub(super) struct TermBlocks {
    /// Structural entries `(row, col)` of one node's path-constraint Jacobian (`nh x nz`).
    pub path_entries: Vec<(usize, usize)>,
    /// Lower-triangle entries `(i, j)` of the terminal cost's Hessian in `v = (x, T)`.
    pub terminal_entries: Vec<(usize, usize)>,
    /// Global Hessian index of each terminal entry.
    pub terminal_map: Vec<usize>,
    /// `v = (x_{N-1}, T)`.
    v: Vec<f64>,
    /// `d phi / dv`.
    grad: Vec<f64>,
    /// The Hessian of `phi` in `v`, dense.
    hess: Vec<f64>,
    /// `h(z)` and `dh/dz` (dense) of one node.
    h: Vec<f64>,
    h_jac: Vec<f64>,
}

impl TermBlocks {
    /// The structure of `t`'s terms (its patterns), with scratch space.
    pub fn new(t: &Transcription) -> TermBlocks {
        let (nx, nz) = (t.nx, t.nz);
        let terms = &t.problem.terms;
        let path_entries = terms.path_constraints.as_ref().map_or(vec![], |p| {
            let pattern = p.h.jacobian_pattern();
            (0..p.h.n_out())
                .flat_map(|i| (0..nz).map(move |j| (i, j)))
                .filter(|&(i, j)| pattern[i * nz + j])
                .collect()
        });
        let nv = nx + 1;
        let terminal_entries = terms.terminal_cost.as_ref().map_or(vec![], |phi| {
            let pattern = phi.hessian_pattern();
            (0..nv)
                .flat_map(|i| (0..=i).map(move |j| (i, j)))
                .filter(|&(i, j)| pattern[i * nv + j])
                .collect()
        });
        let nh = terms.path_rows();
        TermBlocks {
            path_entries,
            terminal_entries,
            terminal_map: vec![],
            v: vec![0.0; nv],
            grad: vec![0.0; nv],
            hess: vec![0.0; nv * nv],
            h: vec![0.0; nh],
            h_jac: vec![0.0; nh * nz],
        }
    }
}

impl Transcription {
    /// First path-constraint row.
    pub(super) fn path_row0(&self) -> usize {
        self.obstacle_row0() + self.nodes * self.problem.obstacles.len()
    }

    /// Global variable index of entry `i` of the terminal cost's `v = (x_{N-1}, T)`.
    pub(super) fn terminal_variable(&self, i: usize) -> usize {
        if i < self.nx {
            (self.nodes - 1) * self.nz + i
        } else {
            self.n - 1
        }
    }

    /// Fills `blocks.v` with `(x_{N-1}, (N - 1) dT)`.
    fn terminal_point(&self, y: &[f64], v: &mut [f64]) {
        let base = (self.nodes - 1) * self.nz;
        v[..self.nx].copy_from_slice(&y[base..base + self.nx]);
        v[self.nx] = (self.nodes - 1) as f64 * y[self.n - 1];
    }

    /// `phi(x_{N-1}, T)`, 0 without a terminal cost.
    pub(super) fn terminal_objective(&mut self, y: &[f64]) -> f64 {
        let Some(phi) = self.problem.terms.terminal_cost.clone() else {
            return 0.0;
        };
        let mut v = std::mem::take(&mut self.blocks.v);
        self.terminal_point(y, &mut v);
        let value = phi.scalar_value(&v);
        self.blocks.v = v;
        value
    }

    /// `grad += d phi / dy` (`dT` enters through `T = (N - 1) dT`).
    pub(super) fn add_terminal_gradient(&mut self, y: &[f64], grad: &mut [f64]) {
        let Some(phi) = self.problem.terms.terminal_cost.clone() else {
            return;
        };
        let mut b = std::mem::take(&mut self.blocks);
        self.terminal_point(y, &mut b.v);
        b.grad.iter_mut().for_each(|g| *g = 0.0);
        phi.add_gradient(&b.v, 1.0, &mut b.grad);
        let scale = (self.nodes - 1) as f64;
        for (i, g) in b.grad.iter().enumerate() {
            let chain = if i < self.nx { 1.0 } else { scale };
            grad[self.terminal_variable(i)] += chain * g;
        }
        self.blocks = b;
    }

    /// `values += obj_factor * ` the terminal cost's Hessian in `y`, on its own entries.
    pub(super) fn add_terminal_hessian(&mut self, y: &[f64], obj_factor: f64, values: &mut [f64]) {
        let Some(phi) = self.problem.terms.terminal_cost.clone() else {
            return;
        };
        let mut b = std::mem::take(&mut self.blocks);
        self.terminal_point(y, &mut b.v);
        b.hess.iter_mut().for_each(|h| *h = 0.0);
        phi.add_hessian(&b.v, &[obj_factor], &mut b.hess);
        let (nv, scale) = (self.nx + 1, (self.nodes - 1) as f64);
        let chain = |i: usize| if i < self.nx { 1.0 } else { scale };
        for (&gidx, &(i, j)) in b.terminal_map.iter().zip(&b.terminal_entries) {
            values[gidx] += chain(i) * chain(j) * b.hess[i * nv + j];
        }
        self.blocks = b;
    }

    /// The path-constraint rows `h(z_k)` into `g`.
    pub(super) fn path_constraints(&mut self, y: &[f64], g: &mut [f64]) {
        let Some(p) = self.problem.terms.path_constraints.clone() else {
            return;
        };
        let (nz, nh, r0) = (self.nz, p.h.n_out(), self.path_row0());
        for k in 0..self.nodes {
            let z = &y[k * nz..(k + 1) * nz];
            p.h.value(z, &mut g[r0 + k * nh..r0 + (k + 1) * nh]);
        }
    }

    /// Appends the path-constraint Jacobian structure (node-major).
    pub(super) fn path_jacobian_structure(&mut self) {
        let (nz, nh, r0) = (self.nz, self.problem.terms.path_rows(), self.path_row0());
        for k in 0..self.nodes {
            for &(i, j) in &self.blocks.path_entries {
                self.jac_rows.push(r0 + k * nh + i);
                self.jac_cols.push(k * nz + j);
            }
        }
    }

    /// The path-constraint Jacobian values, the last entries of `values`.
    pub(super) fn path_jacobian_values(&mut self, y: &[f64], values: &mut [f64]) {
        let Some(p) = self.problem.terms.path_constraints.clone() else {
            return;
        };
        let nz = self.nz;
        let mut b = std::mem::take(&mut self.blocks);
        let per = b.path_entries.len();
        let start = values.len() - self.nodes * per;
        for k in 0..self.nodes {
            p.h.jacobian(&y[k * nz..(k + 1) * nz], &mut b.h, &mut b.h_jac);
            let out = &mut values[start + k * per..start + (k + 1) * per];
            for (v, &(i, j)) in out.iter_mut().zip(&b.path_entries) {
                *v = b.h_jac[i * nz + j];
            }
        }
        self.blocks = b;
    }
}
