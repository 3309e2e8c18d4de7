//! The transcribed NLP: layout, bounds, objective, constraints and exact sparse derivatives.
//!
//! Decision vector (docs/ballbot.md 6.1): `y = (x_0, u_0, x_1, u_1, ..., x_{N-1}, u_{N-1}, dT)`,
//! nodes numbered from 0 here (node `k` is the spec's `k + 1`). Constraint rows, in order:
//! the `N - 1` interval defects (`nx` rows each), the terminal rows `x_{N-1} - x_goal`
//! (one per fixed, non-NaN goal component, only with [`Terminal::Constraint`]), one obstacle
//! row per node and obstacle, `|p_k - c|^2 >= (radius + clearance)^2`, and the path
//! constraints `lo <= h(z_k) <= hi` at every node (see `term_blocks`).
//!
//! Derivatives are assembled from small dense per-interval blocks (local variables
//! `(z_k, z_{k+1}, dT)`, `z = (x, u)`) and scattered through index maps computed once.
//! Hermite-Simpson's midpoint `x_c = (x_k + x_{k+1})/2 + dT/8 (f_k - f_{k+1})` is
//! differentiated through exactly, second-order terms included (see `hessian_values`).

// Block assembly over small dense matrices reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

use crate::nlp::Nlp;
use crate::parallel::{self, pieces, task_ranges};
use crate::problem::{Problem, ProblemError, Terminal};
use crate::scheme::{Guess, Scheme};
use crate::sizes::{Shape, Sizes};
use std::collections::HashMap;
use std::ops::Range;
use std::sync::Arc;
use term_blocks::TermBlocks;

mod term_blocks;
#[cfg(test)]
mod tests;

/// Scratch space reused by every evaluation (no allocation per call).
#[derive(Debug, Clone, Default)]
struct Scratch {
    /// `f` at every node, `N x nx`.
    f: Vec<f64>,
    /// `[df/dx | df/du]` at every node, `N x nx x nz`.
    jac: Vec<f64>,
    /// Hermite-Simpson midpoints `(x_c, u_c)`, `(N-1) x nz`.
    mid_z: Vec<f64>,
    /// `f` at the midpoints.
    mid_f: Vec<f64>,
    /// Jacobians at the midpoints.
    mid_jac: Vec<f64>,
    /// Hermite-Simpson midpoint multipliers `-sigma_k`, `(N-1) x nx`.
    mid_lam: Vec<f64>,
    /// Model Hessians at the midpoints, `(N-1) x nz x nz`.
    mid_hess: Vec<f64>,
    /// Gradients `obj_factor grad psi - sigma_k' J` at the midpoints, `(N-1) x nz`
    /// (Hermite-Simpson).
    mid_grad: Vec<f64>,
    /// Model Hessians at the nodes, `N x nz x nz`.
    node_hess: Vec<f64>,
    /// Accumulated model-Hessian multipliers per node, `N x nx`.
    mu: Vec<f64>,
    /// Each interval block's Hessian on its entries, `(N-1) x` entries per interval.
    interval_vals: Vec<f64>,
    /// One per task of the larger of the node and interval task lists, then one per
    /// interval task (the Hessian runs both lists at once).
    locals: Vec<Local>,
    /// Which point the node values `f`/`jac` hold: solvers evaluate the objective, the
    /// constraints and both derivatives at the same point, so they are reused until `y`
    /// changes.
    nodes_at: PointCache,
    /// Which point the midpoint values hold.
    mid_at: PointCache,
}

/// The small dense blocks of one task (see `parallel`).
#[derive(Debug, Clone, Default)]
struct Local {
    /// Local dense defect Jacobian, `nx x W`.
    jac: Vec<f64>,
    /// Local dense Lagrangian Hessian, `W x W`.
    hess: Vec<f64>,
    /// `C = d(x_c, u_c)/d(z_k, z_{k+1}, dT)`, row-major (`nz` rows of `W`).
    c: Vec<f64>,
    /// `(4 dT/6) H_g C`, row-major.
    hc: Vec<f64>,
    /// Model Hessian buffer, `nz x nz`.
    hz: Vec<f64>,
    /// Small vectors of length `nz` / `W`.
    vz: Vec<f64>,
    vw: Vec<f64>,
}

impl Local {
    fn new(nx: usize, nz: usize) -> Local {
        let w = 2 * nz + 1;
        Local {
            jac: vec![0.0; nx * w],
            hess: vec![0.0; w * w],
            c: vec![0.0; nz * w],
            hc: vec![0.0; nz * w],
            hz: vec![0.0; nz * nz],
            vz: vec![0.0; nz],
            vw: vec![0.0; w],
        }
    }
}

/// The node values at the current point, read by the interval tasks.
#[derive(Clone, Copy)]
struct NodeValues<'a> {
    /// `f` at every node, `N x nx`.
    f: &'a [f64],
    /// The model Jacobians at every node, `N x nx x nz`.
    jac: &'a [f64],
}

/// The model values at the two ends of one interval.
struct IntervalEnds<'a> {
    /// `f` at the interval's first and last node.
    fa: &'a [f64],
    fb: &'a [f64],
    /// The model Jacobians at the interval's first and last node (`nx x nz` each).
    ja: &'a [f64],
    jb: &'a [f64],
}

impl<'a> NodeValues<'a> {
    /// The values at nodes `k` and `k + 1` (`nx` states, `nz` node variables).
    fn interval(&self, k: usize, nx: usize, nz: usize) -> IntervalEnds<'a> {
        let b = nx * nz;
        IntervalEnds {
            fa: &self.f[k * nx..(k + 1) * nx],
            fb: &self.f[(k + 1) * nx..(k + 2) * nx],
            ja: &self.jac[k * b..(k + 1) * b],
            jb: &self.jac[(k + 1) * b..(k + 2) * b],
        }
    }
}

/// One task of [`Transcription::hessian_values`].
enum HessianTask<'a> {
    /// Intervals `range`: their blocks into `vals`, through the midpoint model Hessians
    /// `mid_hess` (Hermite-Simpson) with the multipliers `mid_lam`.
    Intervals {
        range: Range<usize>,
        mid_lam: &'a mut [f64],
        mid_hess: &'a mut [f64],
        vals: &'a mut [f64],
        local: &'a mut Local,
    },
    /// Nodes `range`: their blocks into `vals`, through the model Hessians `node_hess`.
    Nodes {
        range: Range<usize>,
        node_hess: &'a mut [f64],
        vals: &'a mut [f64],
        local: &'a mut Local,
    },
}

/// How much of a point's evaluation the scratch space holds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord)]
enum Level {
    #[default]
    Nothing,
    Values,
    Jacobians,
}

impl Level {
    fn needed(with_jac: bool) -> Level {
        if with_jac {
            Level::Jacobians
        } else {
            Level::Values
        }
    }
}

/// The point some scratch values were computed at, and how far.
#[derive(Debug, Clone, Default)]
struct PointCache {
    at: Vec<f64>,
    level: Level,
}

impl PointCache {
    /// An empty cache with room for one point of the transcription's size.
    fn with_capacity(sizes: &Sizes) -> Result<Self, ProblemError> {
        Ok(PointCache {
            at: sizes.reserved(sizes.n)?,
            level: Level::Nothing,
        })
    }

    /// Whether the values for `y` are held to at least `need`.
    fn holds(&self, y: &[f64], need: Level) -> bool {
        self.level >= need && self.at == y
    }

    /// Records that the values for `y` now hold `level`.
    fn record(&mut self, y: &[f64], level: Level) {
        self.at.clear();
        self.at.extend_from_slice(y);
        self.level = level;
    }
}

/// A [`Problem`] transcribed with a [`Scheme`] on `N` nodes: an [`Nlp`].
#[derive(Debug, Clone)]
pub struct Transcription {
    problem: Problem,
    scheme: Scheme,
    nodes: usize,
    nx: usize,
    nz: usize,
    n: usize,
    m: usize,
    y_lo: Vec<f64>,
    y_hi: Vec<f64>,
    g_lo: Vec<f64>,
    g_hi: Vec<f64>,
    jac_rows: Vec<usize>,
    jac_cols: Vec<usize>,
    /// Structural entries `(row, local col)` of one interval's defect block.
    defect_entries: Vec<(usize, usize)>,
    /// The same entries as offsets `row * W + col` into the dense local block.
    defect_offsets: Vec<usize>,
    /// Structural entries `(i, q)` of the model Jacobian's state columns (`q < nx`): the
    /// terms of `J_c C` (Hermite-Simpson).
    jac_state_entries: Vec<(usize, usize)>,
    /// Per state row `q` of the model Jacobian, the span `lo..hi` of its structural
    /// columns.
    jac_row_span: Vec<(usize, usize)>,
    hess_rows: Vec<usize>,
    hess_cols: Vec<usize>,
    /// Lower-triangle entries `(i, j)` of a node block (`nz x nz`).
    node_hess_entries: Vec<(usize, usize)>,
    /// The same entries as offsets `i * nz + j` into a dense node block.
    node_hess_offsets: Vec<usize>,
    /// Lower-triangle entries `(i, j)` of an interval block (`W x W`).
    interval_hess_entries: Vec<(usize, usize)>,
    /// The same entries as offsets `i * W + j` into a dense interval block.
    interval_hess_offsets: Vec<usize>,
    /// Global Hessian index of interval `k`'s entry `e`.
    interval_hess_map: Vec<usize>,
    /// Structurally non-zero rows of each column of `C` (Hermite-Simpson).
    c_cols: Vec<Vec<usize>>,
    /// Structural entries `(q, r)` of the midpoint's `H_g` (model Hessian plus cost
    /// diagonal), both triangles (Hermite-Simpson).
    hg_entries: Vec<(usize, usize)>,
    /// The goal components imposed at the last node (the others are free).
    fixed_goal: Vec<usize>,
    /// Structure and scratch space of the terminal cost and path constraints.
    blocks: TermBlocks,
    /// The node ranges evaluated as one task each (see `parallel`).
    node_tasks: Vec<Range<usize>>,
    /// The interval ranges evaluated as one task each.
    interval_tasks: Vec<Range<usize>>,
    scratch: Scratch,
}

impl Transcription {
    /// Transcribes `problem` with `scheme` on `nodes >= 2` nodes. Every size is computed
    /// with checked arithmetic and every buffer allocated fallibly before use, so an absurd
    /// `nodes` is an error naming it and the memory it implies.
    pub fn new(problem: Problem, scheme: Scheme, nodes: usize) -> Result<Self, ProblemError> {
        problem.validate()?;
        if nodes < 2 {
            return Err(ProblemError(format!(
                "nodes: expected at least 2, got {nodes}"
            )));
        }
        let (nx, nz) = (problem.model.nx(), problem.model.nz());
        let mut t = Transcription {
            scheme,
            nodes,
            nx,
            nz,
            n: 0,
            m: 0,
            y_lo: vec![],
            y_hi: vec![],
            g_lo: vec![],
            g_hi: vec![],
            jac_rows: vec![],
            jac_cols: vec![],
            defect_entries: vec![],
            defect_offsets: vec![],
            jac_state_entries: vec![],
            jac_row_span: vec![],
            hess_rows: vec![],
            hess_cols: vec![],
            node_hess_entries: vec![],
            node_hess_offsets: vec![],
            interval_hess_entries: vec![],
            interval_hess_offsets: vec![],
            interval_hess_map: vec![],
            c_cols: vec![],
            hg_entries: vec![],
            fixed_goal: problem.fixed_goal(),
            blocks: TermBlocks::default(),
            node_tasks: vec![],
            interval_tasks: vec![],
            scratch: Scratch::default(),
            problem,
        };
        t.blocks = TermBlocks::new(&t);
        t.defect_entries = t.defect_pattern();
        let jac_pattern = t.problem.model.jacobian_pattern();
        t.jac_state_entries = (0..nx)
            .flat_map(|i| (0..nx).map(move |q| (i, q)))
            .filter(|&(i, q)| jac_pattern[i * nz + q])
            .collect();
        t.jac_row_span = (0..nx)
            .map(|q| {
                let cols: Vec<usize> = (0..nz).filter(|&j| jac_pattern[q * nz + j]).collect();
                match (cols.first(), cols.last()) {
                    (Some(&lo), Some(&hi)) => (lo, hi + 1),
                    _ => (0, 0),
                }
            })
            .collect();
        t.node_hess_entries = t.node_hessian_pattern();
        t.interval_hess_entries = t.interval_hessian_pattern();
        let offsets = |entries: &[(usize, usize)], cols: usize| -> Vec<usize> {
            entries.iter().map(|&(i, j)| i * cols + j).collect()
        };
        t.defect_offsets = offsets(&t.defect_entries, 2 * nz + 1);
        t.node_hess_offsets = offsets(&t.node_hess_entries, nz);
        t.interval_hess_offsets = offsets(&t.interval_hess_entries, 2 * nz + 1);
        (t.c_cols, t.hg_entries) = t.midpoint_product_columns();
        let shape = Shape {
            nx,
            nz,
            terminal_rows: t.terminal_rows(),
            obstacles: t.problem.obstacles.len(),
            defect_entries: t.defect_entries.len(),
            node_hess_entries: t.node_hess_entries.len(),
            interval_hess_entries: t.interval_hess_entries.len(),
            path_rows: t.problem.terms.path_rows(),
            path_entries: t.blocks.path_entries.len(),
            terminal_hess_entries: t.blocks.terminal_entries.len(),
        };
        let sizes = Sizes::new(&shape, nodes)?;
        t.allocate(&sizes)?;
        t.set_bounds();
        t.build_jacobian_structure();
        t.build_hessian_structure(&sizes)?;
        Ok(t)
    }

    /// Constraint rows of the terminal condition: one per fixed goal component as rows,
    /// none as bounds.
    fn terminal_rows(&self) -> usize {
        if self.problem.terminal == Terminal::Constraint {
            self.fixed_goal.len()
        } else {
            0
        }
    }

    /// Allocates every buffer whose size depends on `nodes` (fallibly).
    fn allocate(&mut self, sizes: &Sizes) -> Result<(), ProblemError> {
        let (nodes, nx, nz) = (self.nodes, self.nx, self.nz);
        let intervals = nodes - 1;
        let (n, m) = (sizes.n, sizes.m);
        self.n = n;
        self.m = m;
        self.y_lo = sizes.filled(n, f64::NEG_INFINITY)?;
        self.y_hi = sizes.filled(n, f64::INFINITY)?;
        self.g_lo = sizes.filled(m, 0.0)?;
        self.g_hi = sizes.filled(m, 0.0)?;
        self.jac_rows = sizes.reserved(sizes.jac_nnz)?;
        self.jac_cols = sizes.reserved(sizes.jac_nnz)?;
        // Bounded by `sizes.scratch`, which was computed with checked arithmetic.
        self.node_tasks = task_ranges(nodes, nodes);
        self.interval_tasks = task_ranges(intervals, nodes);
        let locals =
            self.node_tasks.len().max(self.interval_tasks.len()) + self.interval_tasks.len();
        self.scratch = Scratch {
            f: sizes.filled(nodes * nx, 0.0)?,
            jac: sizes.filled(nodes * nx * nz, 0.0)?,
            mid_z: sizes.filled(intervals * nz, 0.0)?,
            mid_f: sizes.filled(intervals * nx, 0.0)?,
            mid_jac: sizes.filled(intervals * nx * nz, 0.0)?,
            mid_lam: sizes.filled(intervals * nx, 0.0)?,
            mid_hess: sizes.filled(intervals * nz * nz, 0.0)?,
            mid_grad: sizes.filled(intervals * nz, 0.0)?,
            node_hess: sizes.filled(nodes * nz * nz, 0.0)?,
            mu: sizes.filled(nodes * nx, 0.0)?,
            interval_vals: sizes.filled(intervals * self.interval_hess_entries.len(), 0.0)?,
            locals: vec![Local::new(nx, nz); locals],
            nodes_at: PointCache::with_capacity(sizes)?,
            mid_at: PointCache::with_capacity(sizes)?,
        };
        Ok(())
    }

    fn set_bounds(&mut self) {
        let (nx, nz, nodes) = (self.nx, self.nz, self.nodes);
        let p = &self.problem;
        for k in 0..nodes {
            let base = k * nz;
            if let Some((lo, hi)) = &p.state_bounds {
                self.y_lo[base..base + nx].copy_from_slice(lo);
                self.y_hi[base..base + nx].copy_from_slice(hi);
            }
            if let Some((lo, hi)) = &p.input_bounds {
                self.y_lo[base + nx..base + nz].copy_from_slice(lo);
                self.y_hi[base + nx..base + nz].copy_from_slice(hi);
            }
        }
        self.y_lo[..nx].copy_from_slice(&p.x_init);
        self.y_hi[..nx].copy_from_slice(&p.x_init);
        if p.terminal == Terminal::Bounds {
            let base = (nodes - 1) * nz;
            for &i in &self.fixed_goal {
                self.y_lo[base + i] = p.x_goal[i];
                self.y_hi[base + i] = p.x_goal[i];
            }
        }
        let (t_min, t_max) = p.t_bounds;
        self.y_lo[self.n - 1] = t_min / (nodes - 1) as f64;
        self.y_hi[self.n - 1] = t_max / (nodes - 1) as f64;
        // Defect rows and terminal rows are equalities (0, 0); obstacle rows are >= r^2.
        let obstacle_row0 = self.obstacle_row0();
        let no = p.obstacles.len();
        for k in 0..nodes {
            for (o, obs) in p.obstacles.iter().enumerate() {
                let r = obstacle_row0 + k * no + o;
                self.g_lo[r] = p.keep_out_sq(obs);
                self.g_hi[r] = f64::INFINITY;
            }
        }
        if let Some(path) = &p.terms.path_constraints {
            let (nh, r0) = (path.h.n_out(), self.path_row0());
            for k in 0..nodes {
                self.g_lo[r0 + k * nh..r0 + (k + 1) * nh].copy_from_slice(&path.lo);
                self.g_hi[r0 + k * nh..r0 + (k + 1) * nh].copy_from_slice(&path.hi);
            }
        }
    }

    fn terminal_row0(&self) -> usize {
        (self.nodes - 1) * self.nx
    }

    fn obstacle_row0(&self) -> usize {
        self.terminal_row0() + self.terminal_rows()
    }

    /// Local column `l` of an interval block, as a global variable index.
    fn local_to_global(&self, k: usize, l: usize) -> usize {
        if l < 2 * self.nz {
            k * self.nz + l
        } else {
            self.n - 1
        }
    }

    /// Structural entries `(row, local col)` of one interval's defect block.
    fn defect_pattern(&self) -> Vec<(usize, usize)> {
        let (nx, nz) = (self.nx, self.nz);
        let w = 2 * nz + 1;
        let pattern = self.problem.model.jacobian_pattern();
        let c = self.midpoint_pattern(&pattern);
        let mut entries = vec![];
        for i in 0..nx {
            for l in 0..w {
                // identity and node-Jacobian terms of the defect
                let node = l < 2 * nz && (l % nz == i || pattern[i * nz + l % nz]);
                let structural = l == w - 1
                    || match self.scheme {
                        Scheme::HermiteSimpson => {
                            // plus J_c C: through the midpoint
                            node || (0..nz).any(|q| pattern[i * nz + q] && c[q * w + l])
                        }
                        Scheme::Trapezoidal => node,
                        Scheme::Euler => l == nz + i || (l < nz && node),
                    };
                if structural {
                    entries.push((i, l));
                }
            }
        }
        entries
    }

    /// Fills the Jacobian structure (its capacity was reserved by `allocate`).
    fn build_jacobian_structure(&mut self) {
        let (nx, nz) = (self.nx, self.nz);
        for k in 0..self.nodes - 1 {
            for &(i, l) in &self.defect_entries {
                self.jac_rows.push(k * nx + i);
                self.jac_cols.push(self.local_to_global(k, l));
            }
        }
        if self.problem.terminal == Terminal::Constraint {
            let base = (self.nodes - 1) * nz;
            for (r, &i) in self.fixed_goal.iter().enumerate() {
                self.jac_rows.push(self.terminal_row0() + r);
                self.jac_cols.push(base + i);
            }
        }
        if let Some([(ix, _), (iy, _)]) = self.problem.model.planar_position() {
            let no = self.problem.obstacles.len();
            for k in 0..self.nodes {
                for o in 0..no {
                    let r = self.obstacle_row0() + k * no + o;
                    for idx in [ix, iy] {
                        self.jac_rows.push(r);
                        self.jac_cols.push(k * nz + idx);
                    }
                }
            }
        }
        self.path_jacobian_structure();
    }

    /// Lower-triangle entries `(i, j)` of a node's Hessian block (`nz x nz`).
    fn node_hessian_pattern(&self) -> Vec<(usize, usize)> {
        let nz = self.nz;
        let model_pattern = self.problem.model.hessian_pattern();
        let terms = &self.problem.terms;
        let (running, path) = (
            terms.running_hessian_pattern(nz),
            terms.path_hessian_pattern(nz),
        );
        (0..nz)
            .flat_map(|i| (0..=i).map(move |j| (i, j)))
            .filter(|&(i, j)| {
                let e = i * nz + j;
                (i == j && self.node_diagonal(i)) || model_pattern[e] || running[e] || path[e]
            })
            .collect()
    }

    /// Whether the cost or an obstacle puts a term on node variable `i`'s diagonal.
    fn node_diagonal(&self, i: usize) -> bool {
        let on_obstacles = !self.problem.obstacles.is_empty()
            && self
                .problem
                .model
                .planar_position()
                .is_some_and(|p| p.iter().any(|&(k, _)| k == i));
        self.cost_weight(i) != 0.0 || on_obstacles
    }

    /// Whether an interval's `dT` row has a structural entry at local variable `l`
    /// (either node's `z`): `d/dz (dT (alpha psi(z) - sigma' f(z)))` vanishes where `f`
    /// does not depend on the variable and the cost has no term in it (the ballbot's ball
    /// angles, the quadrotor's position).
    fn dt_couples(&self, l: usize, jac_pattern: &[bool]) -> bool {
        let (nx, nz) = (self.nx, self.nz);
        let q = l % nz;
        l == 2 * nz
            || self.cost_weight(q) != 0.0
            || self.problem.terms.running_cost.is_some()
            || (0..nx).any(|i| jac_pattern[i * nz + q])
    }

    /// Lower-triangle entries `(i, j)` of an interval's Hessian block (`W x W`).
    fn interval_hessian_pattern(&self) -> Vec<(usize, usize)> {
        let nz = self.nz;
        let w = 2 * nz + 1;
        match self.scheme {
            Scheme::HermiteSimpson => {
                // C' H_g C through the midpoint, H_g = model Hessian + cost diagonal; the dT
                // row is kept dense.
                let hg = self.midpoint_hessian_pattern();
                let c = self.midpoint_pattern(&self.problem.model.jacobian_pattern());
                let hc: Vec<bool> = (0..nz * w)
                    .map(|e| (0..nz).any(|q| hg[(e / w) * nz + q] && c[q * w + e % w]))
                    .collect();
                let jp = self.problem.model.jacobian_pattern();
                (0..w)
                    .flat_map(|i| (0..=i).map(move |j| (i, j)))
                    .filter(|&(i, j)| {
                        (i == w - 1 && self.dt_couples(j, &jp))
                            || (0..nz).any(|q| c[q * w + i] && hc[q * w + j])
                    })
                    .collect()
            }
            Scheme::Trapezoidal | Scheme::Euler => {
                let jp = self.problem.model.jacobian_pattern();
                let ends = if self.scheme == Scheme::Euler {
                    nz
                } else {
                    2 * nz
                };
                (0..ends)
                    .filter(|&j| self.dt_couples(j, &jp))
                    .map(|j| (w - 1, j))
                    .collect()
            }
        }
    }

    /// For `C' H_g C` over structural non-zeros only: the non-zero rows of each column of
    /// `C` and the structural entries of the midpoint's `H_g` (model Hessian plus cost
    /// diagonal); empty except for Hermite-Simpson.
    fn midpoint_product_columns(&self) -> (Vec<Vec<usize>>, Vec<(usize, usize)>) {
        if self.scheme != Scheme::HermiteSimpson {
            return (vec![], vec![]);
        }
        let nz = self.nz;
        let w = 2 * nz + 1;
        let hg = self.midpoint_hessian_pattern();
        let c = self.midpoint_pattern(&self.problem.model.jacobian_pattern());
        let c_cols = (0..w)
            .map(|l| (0..nz).filter(|&q| c[q * w + l]).collect())
            .collect();
        let hg_entries = (0..nz)
            .flat_map(|q| (0..nz).map(move |r| (q, r)))
            .filter(|&(q, r)| hg[q * nz + r])
            .collect();
        (c_cols, hg_entries)
    }

    /// Structural pattern (`nz x nz`) of the midpoint's `H_g`: the model Hessian, the cost
    /// diagonal and the running cost's Hessian.
    fn midpoint_hessian_pattern(&self) -> Vec<bool> {
        let nz = self.nz;
        let model_pattern = self.problem.model.hessian_pattern();
        let running = self.problem.terms.running_hessian_pattern(nz);
        (0..nz * nz)
            .map(|e| {
                model_pattern[e]
                    || running[e]
                    || (e / nz == e % nz && self.cost_weight(e % nz) != 0.0)
            })
            .collect()
    }

    /// Builds the Hessian structure and the index maps of the node and interval blocks
    /// (fallibly: their sizes grow with `nodes`).
    fn build_hessian_structure(&mut self, sizes: &Sizes) -> Result<(), ProblemError> {
        let nz = self.nz;
        let mut index: HashMap<(usize, usize), usize> = HashMap::new();
        index
            .try_reserve(sizes.hess_max)
            .map_err(|_| sizes.allocation_failed())?;
        let mut add = |r: usize, c: usize, rows: &mut Vec<usize>, cols: &mut Vec<usize>| {
            let (r, c) = if r >= c { (r, c) } else { (c, r) };
            *index.entry((r, c)).or_insert_with(|| {
                rows.push(r);
                cols.push(c);
                rows.len() - 1
            })
        };
        let (mut rows, mut cols) = (
            sizes.reserved(sizes.hess_max)?,
            sizes.reserved(sizes.hess_max)?,
        );
        // The node blocks come first, node by node: they share no entry, so node `k`'s
        // entry `e` is entry `k * len + e` of the Hessian.
        for k in 0..self.nodes {
            for &(i, j) in &self.node_hess_entries {
                add(k * nz + i, k * nz + j, &mut rows, &mut cols);
            }
        }
        let mut interval_map =
            sizes.reserved((self.nodes - 1) * self.interval_hess_entries.len())?;
        for k in 0..self.nodes - 1 {
            for &(i, j) in &self.interval_hess_entries {
                let (gi, gj) = (self.local_to_global(k, i), self.local_to_global(k, j));
                interval_map.push(add(gi, gj, &mut rows, &mut cols));
            }
        }
        let mut terminal_map = sizes.reserved(self.blocks.terminal_entries.len())?;
        for &(i, j) in &self.blocks.terminal_entries {
            let (gi, gj) = (self.terminal_variable(i), self.terminal_variable(j));
            terminal_map.push(add(gi, gj, &mut rows, &mut cols));
        }
        self.blocks.terminal_map = terminal_map;
        rows.shrink_to_fit();
        cols.shrink_to_fit();
        self.hess_rows = rows;
        self.hess_cols = cols;
        self.interval_hess_map = interval_map;
        Ok(())
    }

    /// Structural pattern of `C = d(x_c, u_c)/d(z_k, z_{k+1}, dT)` (`nz x W`) from the
    /// model's Jacobian pattern.
    fn midpoint_pattern(&self, jac_pattern: &[bool]) -> Vec<bool> {
        let (nx, nz) = (self.nx, self.nz);
        let w = 2 * nz + 1;
        let mut c = vec![false; nz * w];
        for q in 0..nz {
            for j in 0..nz {
                let through_f = q < nx && jac_pattern[q * nz + j];
                c[q * w + j] = q == j || through_f;
                c[q * w + nz + j] = q == j || through_f;
            }
            c[q * w + w - 1] = q < nx;
        }
        c
    }

    /// This transcription for `problem`, keeping every pattern: `None` unless `problem`
    /// has this one's structure (the same model object, terminal kind, number of
    /// obstacles, state and input bounds given or not, free goal components and general
    /// terms). Only values differ: initial and goal states, weights, duration bounds,
    /// obstacle positions and radii, state and input bounds. Errors for an invalid
    /// `problem`. Cheaper than [`Transcription::new`] by the pattern analysis.
    pub fn with_problem(&self, problem: Problem) -> Result<Option<Self>, ProblemError> {
        problem.validate()?;
        let same_model = std::ptr::eq(
            Arc::as_ptr(&self.problem.model) as *const (),
            Arc::as_ptr(&problem.model) as *const (),
        );
        if !same_model
            || self.problem.terminal != problem.terminal
            || self.problem.obstacles.len() != problem.obstacles.len()
            || self.problem.state_bounds.is_some() != problem.state_bounds.is_some()
            || self.problem.input_bounds.is_some() != problem.input_bounds.is_some()
            || self.fixed_goal != problem.fixed_goal()
            || zeros(&self.problem.q_diag) != zeros(&problem.q_diag)
            || zeros(&self.problem.r_diag) != zeros(&problem.r_diag)
            || !self.problem.terms.same_structure(&problem.terms)
        {
            return Ok(None);
        }
        let mut t = Self {
            problem,
            ..self.clone()
        };
        // Values cached for the old problem are not reused.
        t.scratch.nodes_at.level = Level::Nothing;
        t.scratch.mid_at.level = Level::Nothing;
        t.set_bounds();
        Ok(Some(t))
    }

    /// The problem this NLP transcribes.
    pub fn problem(&self) -> &Problem {
        &self.problem
    }

    /// The scheme.
    pub fn scheme(&self) -> Scheme {
        self.scheme
    }

    /// Number of nodes `N`.
    pub fn nodes(&self) -> usize {
        self.nodes
    }

    /// Index of `dT` in `y`.
    pub fn dt_index(&self) -> usize {
        self.n - 1
    }

    /// The primal initial guess of docs/ballbot.md 6.6 / docs/quadrotor.md 5.5.
    pub fn initial_guess(&self, guess: Guess) -> Vec<f64> {
        let (nx, nz, nodes) = (self.nx, self.nz, self.nodes);
        let mut y = vec![0.0; self.n];
        if guess == Guess::Linear {
            let p = &self.problem;
            for k in 0..nodes {
                let s = k as f64 / (nodes - 1) as f64;
                for i in 0..nx {
                    // toward a free (NaN) goal component the guess holds the initial value
                    let goal = if p.x_goal[i].is_nan() {
                        p.x_init[i]
                    } else {
                        p.x_goal[i]
                    };
                    y[k * nz + i] = p.x_init[i] + s * (goal - p.x_init[i]);
                }
            }
        }
        y[self.n - 1] = self.problem.t_init / (nodes - 1) as f64;
        y
    }

    /// Name of constraint row `r`, e.g. `"hermite_simpson defect, interval 17, dphi_p"`.
    pub fn row_name(&self, r: usize) -> String {
        let states = self.problem.model.state_names();
        if r < self.terminal_row0() {
            let (k, i) = (r / self.nx, r % self.nx);
            return format!("{} defect, interval {k}, {}", self.scheme.name(), states[i]);
        }
        if r < self.obstacle_row0() {
            let i = self.fixed_goal[r - self.terminal_row0()];
            return format!("terminal state, node {}, {}", self.nodes - 1, states[i]);
        }
        if r < self.path_row0() {
            let no = self.problem.obstacles.len();
            let q = r - self.obstacle_row0();
            return format!("obstacle {}, node {}", q % no, q / no);
        }
        let nh = self.problem.terms.path_rows();
        let q = r - self.path_row0();
        format!("path constraint {}, node {}", q % nh, q / nh)
    }

    /// Largest absolute defect entry, `max_k ||zeta_k||_inf`; NaN if any entry is NaN.
    pub fn max_defect(&mut self, y: &[f64]) -> f64 {
        let mut g = vec![0.0; self.m];
        self.constraints(y, &mut g);
        g[..self.terminal_row0()]
            .iter()
            .fold(0.0, |a, v| nan_max(a, v.abs()))
    }

    /// `||x_{N-1} - x_goal||_inf` over the fixed goal components; NaN if any entry is NaN.
    pub fn terminal_error(&self, y: &[f64]) -> f64 {
        let base = (self.nodes - 1) * self.nz;
        self.fixed_goal
            .iter()
            .map(|&i| (y[base + i] - self.problem.x_goal[i]).abs())
            .fold(0.0, nan_max)
    }

    /// Violation of every constraint row at `y` (0 where satisfied, NaN where `g` is NaN).
    pub fn row_violations(&mut self, y: &[f64]) -> Vec<f64> {
        let mut g = vec![0.0; self.m];
        self.constraints(y, &mut g);
        (0..self.m)
            .map(|r| violation(self.g_lo[r], g[r], self.g_hi[r]))
            .collect()
    }

    /// Violation of every variable bound at `y` (0 where satisfied, NaN where `y` is NaN).
    pub fn variable_violations(&self, y: &[f64]) -> Vec<f64> {
        (0..self.n)
            .map(|i| violation(self.y_lo[i], y[i], self.y_hi[i]))
            .collect()
    }

    /// Name of variable `i`, e.g. `"node 99, th_x"` or `"dT"`.
    pub fn variable_name(&self, i: usize) -> String {
        if i == self.dt_index() {
            return "dT".into();
        }
        let (k, j) = (i / self.nz, i % self.nz);
        let model = &self.problem.model;
        let name = if j < self.nx {
            model.state_names()[j]
        } else {
            model.input_names()[j - self.nx]
        };
        format!("node {k}, {name}")
    }

    fn z<'a>(&self, y: &'a [f64], k: usize) -> &'a [f64] {
        &y[k * self.nz..(k + 1) * self.nz]
    }

    /// Node `f` (and Jacobians) into the scratch space, unless already there for this `y`.
    fn eval_nodes(&mut self, y: &[f64], with_jac: bool) {
        let need = Level::needed(with_jac);
        if self.scratch.nodes_at.holds(y, need) {
            return;
        }
        let (nx, nz) = (self.nx, self.nz);
        let model = self.problem.model.as_ref();
        let s = &mut self.scratch;
        let zs = &y[..self.nodes * nz];
        if with_jac {
            let ranges = &self.node_tasks;
            let fs = pieces(&mut s.f, ranges, nx);
            let jacs = pieces(&mut s.jac, ranges, nx * nz);
            let tasks: Vec<_> = ranges.iter().zip(fs).zip(jacs).collect();
            parallel::run(tasks, |((r, f), jac)| {
                model.jacobian_many(&zs[r.start * nz..r.end * nz], f, jac)
            });
        } else {
            // Values alone are cheap (all nodes of the ballbot in a few microseconds): one
            // call, on this thread.
            model.f_many(zs, &mut s.f);
        }
        s.nodes_at.record(y, need);
    }

    /// Hermite-Simpson midpoints, their `f` (and Jacobians), unless already there for this
    /// `y`; needs `eval_nodes` at the same `y` first.
    fn eval_midpoints(&mut self, y: &[f64], with_jac: bool) {
        let need = Level::needed(with_jac);
        if self.scratch.mid_at.holds(y, need) {
            return;
        }
        let (nx, nz) = (self.nx, self.nz);
        let mut s = std::mem::take(&mut self.scratch);
        let nodes = NodeValues {
            f: &s.f,
            jac: &s.jac,
        };
        if with_jac {
            let ranges = &self.interval_tasks;
            let zs = pieces(&mut s.mid_z, ranges, nz);
            let fs = pieces(&mut s.mid_f, ranges, nx);
            let jacs = pieces(&mut s.mid_jac, ranges, nx * nz);
            let tasks: Vec<_> = ranges.iter().zip(zs).zip(fs).zip(jacs).collect();
            parallel::run(tasks, |(((r, z), f), jac)| {
                self.midpoints(y, nodes, r.clone(), z, f, Some(jac))
            });
        } else {
            let all = 0..self.nodes - 1;
            self.midpoints(y, nodes, all, &mut s.mid_z, &mut s.mid_f, None);
        }
        s.mid_at.record(y, need);
        self.scratch = s;
    }

    /// Hermite-Simpson midpoints of intervals `range` into `zc`, their `f` into `fc` and,
    /// if given, their Jacobians into `jc` (the parts of those arrays for `range`).
    fn midpoints(
        &self,
        y: &[f64],
        nodes: NodeValues<'_>,
        range: Range<usize>,
        zc: &mut [f64],
        fc: &mut [f64],
        jc: Option<&mut [f64]>,
    ) {
        let (nx, nz) = (self.nx, self.nz);
        let dt = y[self.n - 1];
        let f = nodes.f;
        for (k, zc) in range.zip(zc.chunks_exact_mut(nz)) {
            let (za, zb) = (&y[k * nz..(k + 1) * nz], &y[(k + 1) * nz..(k + 2) * nz]);
            for i in 0..nx {
                zc[i] = 0.5 * (za[i] + zb[i]) + dt / 8.0 * (f[k * nx + i] - f[(k + 1) * nx + i]);
            }
            for i in nx..nz {
                zc[i] = 0.5 * (za[i] + zb[i]);
            }
        }
        let model = self.problem.model.as_ref();
        match jc {
            Some(jc) => model.jacobian_many(zc, fc, jc),
            None => model.f_many(zc, fc),
        }
    }

    /// Quadrature weight of node `k` (times `dT`) and of the midpoints, per scheme.
    fn node_weight(&self, k: usize) -> f64 {
        let last = self.nodes - 1;
        match self.scheme {
            Scheme::Euler => {
                if k < last {
                    1.0
                } else {
                    0.0
                }
            }
            Scheme::Trapezoidal => {
                if k == 0 || k == last {
                    0.5
                } else {
                    1.0
                }
            }
            Scheme::HermiteSimpson => {
                if k == 0 || k == last {
                    1.0 / 6.0
                } else {
                    2.0 / 6.0
                }
            }
        }
    }

    /// `(alpha_a, alpha_b)`: weights of the interval's two nodes in its quadrature.
    fn end_weights(&self) -> (f64, f64) {
        match self.scheme {
            Scheme::Euler => (1.0, 0.0),
            Scheme::Trapezoidal => (0.5, 0.5),
            Scheme::HermiteSimpson => (1.0 / 6.0, 1.0 / 6.0),
        }
    }

    /// `grad psi` at `z`, into `out` (length nz).
    fn cost_gradient(&self, z: &[f64], out: &mut [f64]) {
        let (nx, p) = (self.nx, &self.problem);
        for i in 0..self.nz {
            let w = if i < nx {
                p.q_diag[i]
            } else {
                p.r_diag[i - nx]
            };
            out[i] = 2.0 * w * z[i];
        }
        p.terms.add_running_gradient(z, out);
    }

    fn cost_weight(&self, i: usize) -> f64 {
        if i < self.nx {
            self.problem.q_diag[i]
        } else {
            self.problem.r_diag[i - self.nx]
        }
    }
}

/// Which weights are zero (the Hessian patterns leave out their diagonal terms).
fn zeros(weights: &[f64]) -> Vec<bool> {
    weights.iter().map(|&w| w == 0.0).collect()
}

/// `max(a, b)`, but NaN if either is NaN (`f64::max` drops NaN).
fn nan_max(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

/// How far `v` lies outside `[lo, hi]`: 0 inside, NaN if `v` is NaN.
fn violation(lo: f64, v: f64, hi: f64) -> f64 {
    if v.is_nan() {
        f64::NAN
    } else {
        (lo - v).max(v - hi).max(0.0)
    }
}

/// Pulls a gradient `gc` with respect to the midpoint `(x_c, u_c)` of interval `k` back to
/// the local variables `(z_k, z_{k+1}, dT)`: `out = C^T gc`, using the node values `f` and
/// Jacobians `jac` (`C` is never formed here; the products go by the Jacobians' rows).
#[allow(clippy::too_many_arguments)]
fn pullback(
    nx: usize,
    nz: usize,
    f: &[f64],
    jac: &[f64],
    k: usize,
    dt: f64,
    gc: &[f64],
    out: &mut [f64],
) {
    let ja = &jac[k * nx * nz..(k + 1) * nx * nz];
    let jb = &jac[(k + 1) * nx * nz..(k + 2) * nx * nz];
    let (oa, rest) = out.split_at_mut(nz);
    let (ob, od) = rest.split_at_mut(nz);
    for j in 0..nz {
        oa[j] = 0.5 * gc[j];
        ob[j] = 0.5 * gc[j];
    }
    for i in 0..nx {
        add_scaled(oa, dt / 8.0 * gc[i], &ja[i * nz..(i + 1) * nz]);
        add_scaled(ob, -dt / 8.0 * gc[i], &jb[i * nz..(i + 1) * nz]);
    }
    let (fa, fb) = (&f[k * nx..(k + 1) * nx], &f[(k + 1) * nx..(k + 2) * nx]);
    od[0] = (0..nx).map(|i| gc[i] * (fa[i] - fb[i])).sum::<f64>() / 8.0;
}

/// `out += a * x`, elementwise.
fn add_scaled(out: &mut [f64], a: f64, x: &[f64]) {
    for (o, &v) in out.iter_mut().zip(x) {
        *o += a * v;
    }
}

/// The running cost at `z`: `x'Qx + u'Ru` plus the general `L(x, u)`, if any.
fn psi(p: &Problem, nx: usize, z: &[f64]) -> f64 {
    p.running_cost(&z[..nx], &z[nx..]) + p.terms.running_value(z)
}

impl Nlp for Transcription {
    fn n(&self) -> usize {
        self.n
    }

    fn m(&self) -> usize {
        self.m
    }

    fn variable_bounds(&self) -> (&[f64], &[f64]) {
        (&self.y_lo, &self.y_hi)
    }

    fn constraint_bounds(&self) -> (&[f64], &[f64]) {
        (&self.g_lo, &self.g_hi)
    }

    fn objective(&mut self, y: &[f64]) -> f64 {
        let (nx, dt) = (self.nx, y[self.n - 1]);
        let nodes_sum: f64 = (0..self.nodes)
            .map(|k| self.node_weight(k) * psi(&self.problem, nx, self.z(y, k)))
            .sum();
        let mut total = dt * nodes_sum;
        if self.scheme == Scheme::HermiteSimpson {
            self.eval_nodes(y, false);
            self.eval_midpoints(y, false);
            let nz = self.nz;
            let mids: f64 = (0..self.nodes - 1)
                .map(|k| psi(&self.problem, nx, &self.scratch.mid_z[k * nz..(k + 1) * nz]))
                .sum();
            total += 4.0 / 6.0 * dt * mids;
        }
        total + self.terminal_objective(y)
    }

    fn gradient(&mut self, y: &[f64], grad: &mut [f64]) {
        let (nx, nz, dt) = (self.nx, self.nz, y[self.n - 1]);
        let mut local = std::mem::take(&mut self.scratch.locals[0]);
        let mut d_dt = 0.0;
        for k in 0..self.nodes {
            let w = self.node_weight(k);
            let z = self.z(y, k);
            self.cost_gradient(z, &mut local.vz);
            for i in 0..nz {
                grad[k * nz + i] = dt * w * local.vz[i];
            }
            d_dt += w * psi(&self.problem, nx, z);
        }
        if self.scheme == Scheme::HermiteSimpson {
            self.eval_nodes(y, true);
            self.eval_midpoints(y, false);
            let s = &self.scratch;
            for k in 0..self.nodes - 1 {
                let zc = &s.mid_z[k * nz..(k + 1) * nz];
                d_dt += 4.0 / 6.0 * psi(&self.problem, nx, zc);
                self.cost_gradient(zc, &mut local.vz);
                pullback(nx, nz, &s.f, &s.jac, k, dt, &local.vz, &mut local.vw);
                let scale = 4.0 / 6.0 * dt;
                for l in 0..2 * nz {
                    grad[k * nz + l] += scale * local.vw[l];
                }
                d_dt += scale * local.vw[2 * nz];
            }
        }
        grad[self.n - 1] = d_dt;
        self.scratch.locals[0] = local;
        self.add_terminal_gradient(y, grad);
    }

    fn constraints(&mut self, y: &[f64], g: &mut [f64]) {
        let (nx, nz, dt) = (self.nx, self.nz, y[self.n - 1]);
        self.eval_nodes(y, false);
        if self.scheme == Scheme::HermiteSimpson {
            self.eval_midpoints(y, false);
        }
        let s = &self.scratch;
        for k in 0..self.nodes - 1 {
            let (xa, xb) = (&y[k * nz..k * nz + nx], &y[(k + 1) * nz..(k + 1) * nz + nx]);
            let (fa, fb) = (&s.f[k * nx..(k + 1) * nx], &s.f[(k + 1) * nx..(k + 2) * nx]);
            let row = &mut g[k * nx..(k + 1) * nx];
            for i in 0..nx {
                let step = match self.scheme {
                    Scheme::Euler => dt * fa[i],
                    Scheme::Trapezoidal => dt / 2.0 * (fa[i] + fb[i]),
                    Scheme::HermiteSimpson => {
                        dt / 6.0 * (fa[i] + 4.0 * s.mid_f[k * nx + i] + fb[i])
                    }
                };
                row[i] = xb[i] - xa[i] - step;
            }
        }
        if self.problem.terminal == Terminal::Constraint {
            let base = (self.nodes - 1) * nz;
            let r0 = self.terminal_row0();
            for (r, &i) in self.fixed_goal.iter().enumerate() {
                g[r0 + r] = y[base + i] - self.problem.x_goal[i];
            }
        }
        if let Some([(ix, sx), (iy, sy)]) = self.problem.model.planar_position() {
            let no = self.problem.obstacles.len();
            let r0 = self.obstacle_row0();
            for k in 0..self.nodes {
                let (px, py) = (sx * y[k * nz + ix], sy * y[k * nz + iy]);
                for (o, obs) in self.problem.obstacles.iter().enumerate() {
                    g[r0 + k * no + o] =
                        (px - obs.center[0]).powi(2) + (py - obs.center[1]).powi(2);
                }
            }
        }
        self.path_constraints(y, g);
    }

    fn jacobian_structure(&self) -> (&[usize], &[usize]) {
        (&self.jac_rows, &self.jac_cols)
    }

    fn jacobian_values(&mut self, y: &[f64], values: &mut [f64]) {
        let (nx, nz) = (self.nx, self.nz);
        self.eval_nodes(y, true);
        let hs = self.scheme == Scheme::HermiteSimpson;
        // The midpoints are evaluated in the same tasks as the defects they enter.
        let fresh_midpoints = hs && !self.scratch.mid_at.holds(y, Level::Jacobians);
        let per = self.defect_entries.len();
        let mut s = std::mem::take(&mut self.scratch);
        {
            let nodes = NodeValues {
                f: &s.f,
                jac: &s.jac,
            };
            let ranges = &self.interval_tasks;
            let outs = pieces(&mut values[..(self.nodes - 1) * per], ranges, per);
            let zs = pieces(&mut s.mid_z, ranges, nz);
            let fs = pieces(&mut s.mid_f, ranges, nx);
            let jacs = pieces(&mut s.mid_jac, ranges, nx * nz);
            let locals = s.locals.iter_mut();
            let tasks: Vec<_> = ranges
                .iter()
                .zip(outs)
                .zip(zs.into_iter().zip(fs).zip(jacs))
                .zip(locals)
                .collect();
            parallel::run(tasks, |(((r, out), ((zc, fc), jc)), local)| {
                if fresh_midpoints {
                    self.midpoints(y, nodes, r.clone(), zc, fc, Some(jc));
                }
                for (k, out) in r.clone().zip(out.chunks_exact_mut(per)) {
                    let at = k - r.start;
                    if hs {
                        let mid = NodeValues {
                            f: &fc[at * nx..(at + 1) * nx],
                            jac: &jc[at * nx * nz..(at + 1) * nx * nz],
                        };
                        self.hermite_simpson_defect_values(y, k, nodes, mid, &mut local.jac, out);
                    } else {
                        self.explicit_defect_values(y, k, nodes, &mut local.jac, out);
                    }
                }
            });
        }
        if fresh_midpoints {
            s.mid_at.record(y, Level::Jacobians);
        }
        self.scratch = s;
        let mut idx = (self.nodes - 1) * per;
        let terminal = self.terminal_rows();
        values[idx..idx + terminal]
            .iter_mut()
            .for_each(|v| *v = 1.0);
        idx += terminal;
        if let Some([(ix, sx), (iy, sy)]) = self.problem.model.planar_position() {
            for k in 0..self.nodes {
                let (px, py) = (sx * y[k * nz + ix], sy * y[k * nz + iy]);
                for obs in &self.problem.obstacles {
                    values[idx] = 2.0 * sx * (px - obs.center[0]);
                    values[idx + 1] = 2.0 * sy * (py - obs.center[1]);
                    idx += 2;
                }
            }
        }
        self.path_jacobian_values(y, values);
    }

    fn hessian_structure(&self) -> (&[usize], &[usize]) {
        (&self.hess_rows, &self.hess_cols)
    }

    fn hessian_values(&mut self, y: &[f64], obj_factor: f64, lambda: &[f64], values: &mut [f64]) {
        let (nx, nz) = (self.nx, self.nz);
        self.eval_nodes(y, true);
        if self.scheme == Scheme::HermiteSimpson {
            self.eval_midpoints(y, true);
        }
        let mut s = std::mem::take(&mut self.scratch);
        self.node_multipliers(y, obj_factor, lambda, &mut s);
        let (per, per_node) = (
            self.interval_hess_entries.len(),
            self.node_hess_entries.len(),
        );
        {
            // The node blocks are the first entries (see `build_hessian_structure`): the
            // node tasks write them, the rest starts at zero.
            let (node_values, rest) = values.split_at_mut(self.nodes * per_node);
            rest.iter_mut().for_each(|v| *v = 0.0);
            let nodes = NodeValues {
                f: &s.f,
                jac: &s.jac,
            };
            let (intervals, node_ranges) = (&self.interval_tasks, &self.node_tasks);
            let (interval_locals, node_locals) = s.locals.split_at_mut(intervals.len());
            // The intervals first: with the midpoints' model Hessians they are the larger
            // tasks.
            let tasks: Vec<_> = intervals
                .iter()
                .zip(pieces(&mut s.mid_lam, intervals, nx))
                .zip(pieces(&mut s.mid_hess, intervals, nz * nz))
                .zip(pieces(&mut s.interval_vals, intervals, per))
                .zip(interval_locals)
                .map(
                    |((((range, mid_lam), mid_hess), vals), local)| HessianTask::Intervals {
                        range: range.clone(),
                        mid_lam,
                        mid_hess,
                        vals,
                        local,
                    },
                )
                .chain(
                    node_ranges
                        .iter()
                        .zip(pieces(&mut s.node_hess, node_ranges, nz * nz))
                        .zip(pieces(node_values, node_ranges, per_node))
                        .zip(node_locals)
                        .map(|(((range, node_hess), vals), local)| HessianTask::Nodes {
                            range: range.clone(),
                            node_hess,
                            vals,
                            local,
                        }),
                )
                .collect();
            let (mu, mid_z, mid_grad) = (&s.mu, &s.mid_z, &s.mid_grad);
            parallel::run(tasks, |task| match task {
                HessianTask::Intervals {
                    range,
                    mid_lam,
                    mid_hess,
                    vals,
                    local,
                } => {
                    let mids = (mid_z.as_slice(), mid_grad.as_slice());
                    let out = (mid_lam, mid_hess, vals);
                    self.interval_hessians(y, obj_factor, lambda, nodes, mids, range, out, local)
                }
                HessianTask::Nodes {
                    range,
                    node_hess,
                    vals,
                    local,
                } => self.node_hessians(y, obj_factor, lambda, mu, range, node_hess, vals, local),
            });
        }
        // Blocks share entries (the node blocks, the dT row): the interval blocks are added
        // to the node blocks here, in interval order.
        if per > 0 {
            let blocks = self.interval_hess_map.chunks_exact(per);
            for (map, vals) in blocks.zip(s.interval_vals.chunks_exact(per)) {
                for (&gidx, &v) in map.iter().zip(vals) {
                    values[gidx] += v;
                }
            }
        }
        self.scratch = s;
        self.add_terminal_hessian(y, obj_factor, values);
    }
}

impl Transcription {
    /// The multipliers of the node model Hessians into `s.mu` (each node's sum over its
    /// intervals, in interval order) and, for Hermite-Simpson, the midpoint gradients
    /// `obj_factor grad psi(c) - sigma_k' J_c` into `s.mid_grad`.
    fn node_multipliers(&self, y: &[f64], obj_factor: f64, lambda: &[f64], s: &mut Scratch) {
        let (nx, nz, dt) = (self.nx, self.nz, y[self.n - 1]);
        let (alpha_a, alpha_b) = self.end_weights();
        let hs = self.scheme == Scheme::HermiteSimpson;
        s.mu.iter_mut().for_each(|v| *v = 0.0);
        for k in 0..self.nodes - 1 {
            let sigma = &lambda[k * nx..(k + 1) * nx];
            for (end, alpha) in [(0usize, alpha_a), (1, alpha_b)] {
                if alpha == 0.0 {
                    continue;
                }
                for i in 0..nx {
                    s.mu[(k + end) * nx + i] -= alpha * dt * sigma[i];
                }
            }
            if hs {
                // g(c) = -sigma'f(c) + w psi(c); gc = grad g(c); its state part enters mu.
                let zc = &s.mid_z[k * nz..(k + 1) * nz];
                let jc = &s.mid_jac[k * nx * nz..(k + 1) * nx * nz];
                let gc = &mut s.mid_grad[k * nz..(k + 1) * nz];
                self.cost_gradient(zc, gc);
                gc.iter_mut().for_each(|g| *g *= obj_factor);
                for i in 0..nx {
                    add_scaled(gc, -sigma[i], &jc[i * nz..(i + 1) * nz]);
                }
                for i in 0..nx {
                    s.mu[k * nx + i] += dt * dt / 12.0 * gc[i];
                    s.mu[(k + 1) * nx + i] -= dt * dt / 12.0 * gc[i];
                }
            }
        }
    }

    /// The Lagrangian Hessian blocks of intervals `range` on their entries, into `vals`
    /// (`out = (mid_lam, mid_hess, vals)`, the parts for `range`); `mids` are the
    /// midpoints and their gradients from [`Transcription::node_multipliers`].
    #[allow(clippy::too_many_arguments)]
    fn interval_hessians(
        &self,
        y: &[f64],
        obj_factor: f64,
        lambda: &[f64],
        nodes: NodeValues<'_>,
        mids: (&[f64], &[f64]),
        range: Range<usize>,
        out: (&mut [f64], &mut [f64], &mut [f64]),
        s: &mut Local,
    ) {
        let (nx, nz, dt) = (self.nx, self.nz, y[self.n - 1]);
        let w = 2 * nz + 1;
        let (mid_z, mid_grad) = mids;
        let (mid_lam, mid_hess, vals) = out;
        let hs = self.scheme == Scheme::HermiteSimpson;
        if hs {
            // Midpoint model Hessians of -sigma_k . f, the whole range at once.
            let sigmas = &lambda[range.start * nx..range.end * nx];
            for (m, l) in mid_lam.iter_mut().zip(sigmas) {
                *m = -l;
            }
            let zs = &mid_z[range.start * nz..range.end * nz];
            self.problem.model.hessian_many(zs, mid_lam, mid_hess);
        }
        let (alpha_a, alpha_b) = self.end_weights();
        let per = self.interval_hess_entries.len();
        for k in range.clone() {
            let sigma = &lambda[k * nx..(k + 1) * nx];
            let IntervalEnds { ja, jb, .. } = nodes.interval(k, nx, nz);
            s.hess.iter_mut().for_each(|v| *v = 0.0);
            let dt_row = (w - 1) * w;
            // d/dz (alpha (-sigma'f + w psi)) at both ends: the (z, dT) cross terms. Products
            // with the Jacobians go by rows (J' v = sum_i v_i J[i]), which vectorises.
            for (end, alpha, jac) in [(0usize, alpha_a, ja), (1, alpha_b, jb)] {
                if alpha == 0.0 {
                    continue;
                }
                let z = &y[(k + end) * nz..(k + end + 1) * nz];
                self.cost_gradient(z, &mut s.vz);
                let row = &mut s.hess[dt_row + end * nz..dt_row + (end + 1) * nz];
                for (r, &g) in row.iter_mut().zip(&s.vz) {
                    *r += alpha * obj_factor * g;
                }
                for i in 0..nx {
                    add_scaled(row, -alpha * sigma[i], &jac[i * nz..(i + 1) * nz]);
                }
            }
            if hs {
                // gc = grad g(c), g(c) = -sigma'f(c) + w psi(c); v = its state part.
                let gc = &mid_grad[k * nz..(k + 1) * nz];
                let v = &gc[..nx];
                let (row_a, row_b) = s.hess[dt_row..dt_row + 2 * nz].split_at_mut(nz);
                for i in 0..nx {
                    let a = dt / 12.0 * v[i];
                    add_scaled(row_a, a, &ja[i * nz..(i + 1) * nz]);
                    add_scaled(row_b, -a, &jb[i * nz..(i + 1) * nz]);
                }
                // (4/6)(e_dT grad G' + grad G e_dT'), grad G = C' gc.
                pullback(nx, nz, nodes.f, nodes.jac, k, dt, gc, &mut s.vw);
                for l in 0..w - 1 {
                    s.hess[dt_row + l] += 4.0 / 6.0 * s.vw[l];
                }
                s.hess[dt_row + w - 1] += 2.0 * 4.0 / 6.0 * s.vw[w - 1];
                // (4 dT/6) C' H_g(c) C, H_g(c) = H(-sigma'f)(c) + w 2 diag(Q, R).
                let at = k - range.start;
                s.hz.copy_from_slice(&mid_hess[at * nz * nz..(at + 1) * nz * nz]);
                for i in 0..nz {
                    s.hz[i * nz + i] += obj_factor * 2.0 * self.cost_weight(i);
                }
                let zc = &mid_z[k * nz..(k + 1) * nz];
                self.problem
                    .terms
                    .add_running_hessian(zc, obj_factor, &mut s.hz);
                // (4 dT/6) C' H_g C by rows, SIMD-friendly: T = (4 dT/6) H_g C over H_g's
                // structural entries (a row of C is dense over the interval for a state, two
                // halves for an input), then the lower triangle's row a gathers
                // C[q][a] T[q][..=a] over the non-zeros of C's column a.
                self.fill_c(nodes, k, dt, &mut s.c);
                let scale = 4.0 / 6.0 * dt;
                s.hc.iter_mut().for_each(|v| *v = 0.0);
                for &(q, r) in &self.hg_entries {
                    let h = scale * s.hz[q * nz + r];
                    let tq = &mut s.hc[q * w..(q + 1) * w];
                    if r < nx {
                        for (t, &cr) in tq.iter_mut().zip(&s.c[r * w..(r + 1) * w]) {
                            *t += h * cr;
                        }
                    } else {
                        tq[r] += 0.5 * h;
                        tq[nz + r] += 0.5 * h;
                    }
                }
                for a in 0..w {
                    let row = &mut s.hess[a * w..a * w + a + 1];
                    for &q in &self.c_cols[a] {
                        let cqa = s.c[q * w + a];
                        for (v, &t) in row.iter_mut().zip(&s.hc[q * w..q * w + a + 1]) {
                            *v += cqa * t;
                        }
                    }
                }
            }
            let at = k - range.start;
            let out = &mut vals[at * per..(at + 1) * per];
            for (v, &e) in out.iter_mut().zip(&self.interval_hess_offsets) {
                *v = s.hess[e];
            }
        }
    }

    /// The Lagrangian Hessian blocks of nodes `range` on their entries, into `vals`:
    /// the model Hessians with the accumulated multipliers `mu` (into `node_hess`, the
    /// part for `range`), the cost, obstacles and path constraints.
    #[allow(clippy::too_many_arguments)]
    fn node_hessians(
        &self,
        y: &[f64],
        obj_factor: f64,
        lambda: &[f64],
        mu: &[f64],
        range: Range<usize>,
        node_hess: &mut [f64],
        vals: &mut [f64],
        s: &mut Local,
    ) {
        let (nx, nz, dt) = (self.nx, self.nz, y[self.n - 1]);
        let model = self.problem.model.as_ref();
        let zs = &y[range.start * nz..range.end * nz];
        model.hessian_many(zs, &mu[range.start * nx..range.end * nx], node_hess);
        let per_node = self.node_hess_entries.len();
        // Without a planar position there are no obstacles (validated).
        let [(ix, sx), (iy, sy)] = model.planar_position().unwrap_or([(0, 0.0); 2]);
        let no = self.problem.obstacles.len();
        let r0 = self.obstacle_row0();
        let (hr0, nh) = (self.path_row0(), self.problem.terms.path_rows());
        for k in range.clone() {
            let at = k - range.start;
            s.hz.copy_from_slice(&node_hess[at * nz * nz..(at + 1) * nz * nz]);
            let wk = obj_factor * dt * self.node_weight(k) * 2.0;
            for i in 0..nz {
                s.hz[i * nz + i] += wk * self.cost_weight(i);
            }
            for o in 0..no {
                let l = lambda[r0 + k * no + o];
                s.hz[ix * nz + ix] += 2.0 * sx * sx * l;
                s.hz[iy * nz + iy] += 2.0 * sy * sy * l;
            }
            let z = &y[k * nz..(k + 1) * nz];
            let terms = &self.problem.terms;
            terms.add_running_hessian(z, wk / 2.0, &mut s.hz);
            terms.add_path_hessian(z, &lambda[hr0 + k * nh..hr0 + (k + 1) * nh], &mut s.hz);
            let out = &mut vals[at * per_node..(at + 1) * per_node];
            for (v, &e) in out.iter_mut().zip(&self.node_hess_offsets) {
                *v = s.hz[e];
            }
        }
    }
    /// Interval `k`'s Euler or trapezoidal defect Jacobian on its structural entries, into
    /// `out`, through the dense local block `d` (`nx x W`): `(-I | I | 0)` minus the
    /// quadrature of the node Jacobians, and the dT column.
    fn explicit_defect_values(
        &self,
        y: &[f64],
        k: usize,
        nodes: NodeValues<'_>,
        d: &mut [f64],
        out: &mut [f64],
    ) {
        let (nx, nz, dt) = (self.nx, self.nz, y[self.n - 1]);
        let w = 2 * nz + 1;
        let IntervalEnds { fa, fb, ja, jb } = nodes.interval(k, nx, nz);
        d.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..nx {
            let r = &mut d[i * w..(i + 1) * w];
            r[i] = -1.0;
            r[nz + i] = 1.0;
            if self.scheme == Scheme::Euler {
                for j in 0..nz {
                    r[j] -= dt * ja[i * nz + j];
                }
                r[w - 1] = -fa[i];
            } else {
                for j in 0..nz {
                    r[j] -= dt / 2.0 * ja[i * nz + j];
                    r[nz + j] -= dt / 2.0 * jb[i * nz + j];
                }
                r[w - 1] = -(fa[i] + fb[i]) / 2.0;
            }
        }
        for (v, &e) in out.iter_mut().zip(&self.defect_offsets) {
            *v = d[e];
        }
    }

    /// Interval `k`'s Hermite-Simpson defect Jacobian on its structural entries, into
    /// `out`, through the dense local block `d` (`nx x W`): `(-I | I | 0)`,
    /// `-dT/6 (J_k | J_{k+1} | 0)` and the dT column, and `-(4 dT/6) J_c C` through the
    /// midpoint, whose `f` and Jacobian are `mid`. `C` is used in its block form,
    /// `C = (E/2 + dT/8 J_k | E/2 - dT/8 J_{k+1} | (f_k - f_{k+1})/8)` with the `J` and `f`
    /// terms in the state rows only, so `J_c C` needs the products of `J_c`'s structural
    /// state columns with the node Jacobians' rows, each over that row's span of
    /// structural columns.
    fn hermite_simpson_defect_values(
        &self,
        y: &[f64],
        k: usize,
        nodes: NodeValues<'_>,
        mid: NodeValues<'_>,
        d: &mut [f64],
        out: &mut [f64],
    ) {
        let (nx, nz, dt) = (self.nx, self.nz, y[self.n - 1]);
        let w = 2 * nz + 1;
        let IntervalEnds { fa, fb, ja, jb } = nodes.interval(k, nx, nz);
        let (fc, jc) = (mid.f, mid.jac);
        let scale = 4.0 / 6.0 * dt;
        for i in 0..nx {
            let row = &mut d[i * w..(i + 1) * w];
            let (ra, rb, rc) = (
                &ja[i * nz..(i + 1) * nz],
                &jb[i * nz..(i + 1) * nz],
                &jc[i * nz..(i + 1) * nz],
            );
            let (left, right) = row.split_at_mut(nz);
            for j in 0..nz {
                left[j] = -dt / 6.0 * ra[j] - 0.5 * scale * rc[j];
                right[j] = -dt / 6.0 * rb[j] - 0.5 * scale * rc[j];
            }
            left[i] -= 1.0;
            right[i] += 1.0;
            right[nz] = -(fa[i] + 4.0 * fc[i] + fb[i]) / 6.0;
        }
        let through = scale * dt / 8.0;
        for &(i, q) in &self.jac_state_entries {
            let a = through * jc[i * nz + q];
            let (lo, hi) = self.jac_row_span[q];
            let row = &mut d[i * w..(i + 1) * w];
            let (ra, rb) = (&ja[q * nz + lo..q * nz + hi], &jb[q * nz + lo..q * nz + hi]);
            for (v, &x) in row[lo..hi].iter_mut().zip(ra) {
                *v -= a * x;
            }
            for (v, &x) in row[nz + lo..nz + hi].iter_mut().zip(rb) {
                *v += a * x;
            }
            row[w - 1] -= scale / 8.0 * jc[i * nz + q] * (fa[q] - fb[q]);
        }
        for (v, &e) in out.iter_mut().zip(&self.defect_offsets) {
            *v = d[e];
        }
    }

    /// The explicit `C = d(x_c, u_c)/d(z_k, z_{k+1}, dT)` of interval `k`, row-major
    /// (`nz` rows of `W`), into `c`, from the node values in `s`: a state row is
    /// `(e_i/2 + dT/8 J_k[i] | e_i/2 - dT/8 J_{k+1}[i] | (f_k[i] - f_{k+1}[i])/8)`, an
    /// input row `(e_i/2 | e_i/2 | 0)`.
    fn fill_c(&self, nodes: NodeValues<'_>, k: usize, dt: f64, c: &mut [f64]) {
        let (nx, nz) = (self.nx, self.nz);
        let w = 2 * nz + 1;
        let IntervalEnds { fa, fb, ja, jb } = nodes.interval(k, nx, nz);
        c.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..nz {
            let row = &mut c[i * w..(i + 1) * w];
            if i < nx {
                for j in 0..nz {
                    row[j] = dt / 8.0 * ja[i * nz + j];
                    row[nz + j] = -dt / 8.0 * jb[i * nz + j];
                }
                row[w - 1] = (fa[i] - fb[i]) / 8.0;
            }
            row[i] += 0.5;
            row[nz + i] += 0.5;
        }
    }
}
