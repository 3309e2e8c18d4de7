//! Exact second derivatives of a model's generic `eval` as a [`Tape`], by tracing `eval`
//! once into an expression graph and differentiating the graph symbolically.
//!
//! [`Traced`] is a [`Scalar`] whose operations record nodes of a graph (with constant
//! folding, algebraic identities such as `x * 0 = 0`, and common-subexpression merging),
//! so one call of `eval` gives `f` as a graph over the inputs `(x, u)`. The Hessian of
//! `lam . f` is then built forward-over-reverse: a reverse sweep gives the gradient of
//! `lam . f` as graph nodes, and one forward sweep per input direction `j` differentiates
//! those nodes along `z_j`. Zeros are structural (a node that does not depend on `z_j` has
//! no tangent), so only the non-zero entries get code: for a control-affine model no
//! `u x u` entry is ever formed. The lower triangle is computed and mirrored. The graph is
//! emitted as a tape and optimised ([`Tape::optimised`]: dead nodes dropped, products
//! fused into their sums, runs of one operation, reused registers), and the interpreter
//! runs it on many points at once ([`Tape::eval_many`]).
//!
//! This replaces hyper-dual numbers, whose cost grows with the square of the seeded
//! variables at every operation: here each operation of the gradient costs one tangent
//! per direction it depends on. The model's parameters are constants of the traced graph.

use crate::scalar::Scalar;
use crate::tape::kernel::Compiled;
use crate::tape::{Strided, Tape, OP_NAMES};
use std::cell::RefCell;
use std::collections::HashMap;
use std::ops::{Add, AddAssign, Div, Mul, Neg, Sub, SubAssign};
use std::sync::OnceLock;

/// One node of the expression graph; operands are node ids (always smaller than the
/// node's own id, so ids are a topological order).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Node {
    /// Entry `idx` of argument `arg`.
    Input(u32, u32),
    /// A constant, by its bits.
    Const(u64),
    Neg(u32),
    Sin(u32),
    Cos(u32),
    Inv(u32),
    Add(u32, u32),
    Sub(u32, u32),
    Mul(u32, u32),
    Div(u32, u32),
}

/// An expression graph with merged common subexpressions.
#[derive(Debug, Default)]
struct Graph {
    nodes: Vec<Node>,
    index: HashMap<Node, u32>,
}

impl Graph {
    fn node(&mut self, n: Node) -> u32 {
        if let Some(&id) = self.index.get(&n) {
            return id;
        }
        let id = self.nodes.len() as u32;
        self.nodes.push(n);
        self.index.insert(n, id);
        id
    }

    fn constant(&mut self, c: f64) -> u32 {
        // One zero: -0.0 and 0.0 are the same constant for the identities below.
        let c = if c == 0.0 { 0.0 } else { c };
        self.node(Node::Const(c.to_bits()))
    }

    fn value(&self, a: u32) -> Option<f64> {
        match self.nodes[a as usize] {
            Node::Const(bits) => Some(f64::from_bits(bits)),
            _ => None,
        }
    }

    fn is(&self, a: u32, c: f64) -> bool {
        self.value(a) == Some(c)
    }

    fn neg(&mut self, a: u32) -> u32 {
        match self.nodes[a as usize] {
            Node::Const(bits) => self.constant(-f64::from_bits(bits)),
            Node::Neg(b) => b,
            _ => self.node(Node::Neg(a)),
        }
    }

    fn sin(&mut self, a: u32) -> u32 {
        match self.value(a) {
            Some(c) => self.constant(c.sin()),
            None => self.node(Node::Sin(a)),
        }
    }

    fn cos(&mut self, a: u32) -> u32 {
        match self.value(a) {
            Some(c) => self.constant(c.cos()),
            None => self.node(Node::Cos(a)),
        }
    }

    fn inv(&mut self, a: u32) -> u32 {
        match self.value(a) {
            Some(c) => self.constant(c.recip()),
            None => self.node(Node::Inv(a)),
        }
    }

    fn add(&mut self, a: u32, b: u32) -> u32 {
        match (self.value(a), self.value(b)) {
            (Some(x), Some(y)) => self.constant(x + y),
            (Some(0.0), _) => b,
            (_, Some(0.0)) => a,
            _ => match (self.nodes[a as usize], self.nodes[b as usize]) {
                (_, Node::Neg(nb)) => self.sub(a, nb),
                (Node::Neg(na), _) => self.sub(b, na),
                _ => self.node(Node::Add(a.min(b), a.max(b))),
            },
        }
    }

    fn sub(&mut self, a: u32, b: u32) -> u32 {
        if a == b {
            return self.constant(0.0);
        }
        match (self.value(a), self.value(b)) {
            (Some(x), Some(y)) => self.constant(x - y),
            (Some(0.0), _) => self.neg(b),
            (_, Some(0.0)) => a,
            _ => match self.nodes[b as usize] {
                Node::Neg(nb) => self.add(a, nb),
                _ => self.node(Node::Sub(a, b)),
            },
        }
    }

    fn mul(&mut self, a: u32, b: u32) -> u32 {
        match (self.value(a), self.value(b)) {
            (Some(x), Some(y)) => self.constant(x * y),
            (Some(0.0), _) | (_, Some(0.0)) => self.constant(0.0),
            (Some(1.0), _) => b,
            (_, Some(1.0)) => a,
            (Some(-1.0), _) => self.neg(b),
            (_, Some(-1.0)) => self.neg(a),
            _ => match (self.nodes[a as usize], self.nodes[b as usize]) {
                // Signs move out of products, so -a * b and a * -b merge with a * b.
                (Node::Neg(na), _) => {
                    let p = self.mul(na, b);
                    self.neg(p)
                }
                (_, Node::Neg(nb)) => {
                    let p = self.mul(a, nb);
                    self.neg(p)
                }
                _ => self.node(Node::Mul(a.min(b), a.max(b))),
            },
        }
    }

    fn div(&mut self, a: u32, b: u32) -> u32 {
        match (self.value(a), self.value(b)) {
            (Some(x), Some(y)) => self.constant(x / y),
            (Some(0.0), _) => self.constant(0.0),
            (_, Some(1.0)) => a,
            // A division by a constant stays one (not a product with its reciprocal): the
            // traced values of `f` are then bit for bit those of `eval` in `f64`.
            _ => self.node(Node::Div(a, b)),
        }
    }

    /// `acc + term`, where `acc` may be absent (zero).
    fn accumulate(&mut self, acc: Option<u32>, term: u32) -> Option<u32> {
        Some(match acc {
            Some(a) => self.add(a, term),
            None => term,
        })
    }

    /// The adjoints of every node for the output weights `seeds` (pairs of output node and
    /// weight node): `adjoint[n]` is `d (sum w_i out_i) / d n`, absent where zero.
    fn reverse(&mut self, seeds: &[(u32, u32)]) -> Vec<Option<u32>> {
        let count = self.nodes.len();
        let mut adj: Vec<Option<u32>> = vec![None; count];
        for &(out, w) in seeds {
            if self.value(out).is_none() {
                adj[out as usize] = self.accumulate(adj[out as usize], w);
            }
        }
        for n in (0..count).rev() {
            let Some(g) = adj[n] else { continue };
            let mut push = |graph: &mut Graph, target: u32, term: u32| {
                adj[target as usize] = graph.accumulate(adj[target as usize], term);
            };
            match self.nodes[n] {
                Node::Input(..) | Node::Const(_) => {}
                Node::Neg(a) => {
                    let t = self.neg(g);
                    push(self, a, t);
                }
                Node::Sin(a) => {
                    let c = self.cos(a);
                    let t = self.mul(g, c);
                    push(self, a, t);
                }
                Node::Cos(a) => {
                    let s = self.sin(a);
                    let t = self.mul(g, s);
                    let t = self.neg(t);
                    push(self, a, t);
                }
                Node::Inv(a) => {
                    let r = n as u32;
                    let r2 = self.mul(r, r);
                    let t = self.mul(g, r2);
                    let t = self.neg(t);
                    push(self, a, t);
                }
                Node::Add(a, b) => {
                    push(self, a, g);
                    push(self, b, g);
                }
                Node::Sub(a, b) => {
                    push(self, a, g);
                    let t = self.neg(g);
                    push(self, b, t);
                }
                Node::Mul(a, b) => {
                    let ta = self.mul(g, b);
                    push(self, a, ta);
                    let tb = self.mul(g, a);
                    push(self, b, tb);
                }
                Node::Div(a, b) => {
                    // c = a / b: dc/da = 1 / b, dc/db = -c / b.
                    let ta = self.div(g, b);
                    push(self, a, ta);
                    let q = self.div(n as u32, b);
                    let tb = self.mul(g, q);
                    let tb = self.neg(tb);
                    push(self, b, tb);
                }
            }
        }
        adj
    }

    /// The derivatives of the nodes `0..count` along the input node `dir`: `tangent[n]` is
    /// `d n / d dir`, absent where zero.
    fn forward(&mut self, count: usize, dir: u32) -> Vec<Option<u32>> {
        let mut tan: Vec<Option<u32>> = vec![None; count];
        let one = self.constant(1.0);
        tan[dir as usize] = Some(one);
        for n in dir as usize + 1..count {
            let t = |a: u32| tan[a as usize];
            tan[n] = match self.nodes[n] {
                Node::Input(..) | Node::Const(_) => None,
                Node::Neg(a) => t(a).map(|ta| self.neg(ta)),
                Node::Sin(a) => t(a).map(|ta| {
                    let c = self.cos(a);
                    self.mul(ta, c)
                }),
                Node::Cos(a) => t(a).map(|ta| {
                    let s = self.sin(a);
                    let p = self.mul(ta, s);
                    self.neg(p)
                }),
                Node::Inv(a) => t(a).map(|ta| {
                    let r = n as u32;
                    let r2 = self.mul(r, r);
                    let p = self.mul(ta, r2);
                    self.neg(p)
                }),
                Node::Add(a, b) => match (t(a), t(b)) {
                    (Some(x), Some(y)) => Some(self.add(x, y)),
                    (x, y) => x.or(y),
                },
                Node::Sub(a, b) => match (t(a), t(b)) {
                    (Some(x), Some(y)) => Some(self.sub(x, y)),
                    (x, None) => x,
                    (None, Some(y)) => Some(self.neg(y)),
                },
                Node::Mul(a, b) => {
                    let ta = t(a).map(|x| self.mul(x, b));
                    let tb = t(b).map(|y| self.mul(a, y));
                    match (ta, tb) {
                        (Some(x), Some(y)) => Some(self.add(x, y)),
                        (x, y) => x.or(y),
                    }
                }
                Node::Div(a, b) => {
                    // c = a / b: dc = (da - c db) / b.
                    let cb = t(b).map(|y| self.mul(n as u32, y));
                    let num = match (t(a), cb) {
                        (Some(x), Some(y)) => Some(self.sub(x, y)),
                        (x, None) => x,
                        (None, Some(y)) => Some(self.neg(y)),
                    };
                    num.map(|x| self.div(x, b))
                }
            };
        }
        tan
    }

    /// Emits the graph as a tape that writes `outputs` (triples: output number, entry,
    /// node), with arguments of sizes `inputs` and outputs of sizes `out_sizes`: every
    /// node in id order, in a register of its own (optimise it with [`Tape::optimised`]).
    fn emit(&self, outputs: &[(u32, u32, u32)], inputs: &[usize], out_sizes: &[usize]) -> Tape {
        let mut outs_of: Vec<Vec<(u32, u32)>> = vec![Vec::new(); self.nodes.len()];
        for &(o, idx, n) in outputs {
            outs_of[n as usize].push((o, idx));
        }
        // Node ids are a topological order: register `n` holds node `n`.
        let code = |name: &str| OP_NAMES.iter().position(|&op| op == name).unwrap() as i64;
        let (mut raw, mut constants) = (Vec::new(), Vec::new());
        for (n, node) in self.nodes.iter().enumerate() {
            let (op, a, b, c) = match *node {
                Node::Input(arg, idx) => ("input", arg as i64, idx as i64, 0.0),
                Node::Const(bits) => ("const", 0, 0, f64::from_bits(bits)),
                Node::Neg(a) => ("neg", a as i64, 0, 0.0),
                Node::Sin(a) => ("sin", a as i64, 0, 0.0),
                Node::Cos(a) => ("cos", a as i64, 0, 0.0),
                Node::Inv(a) => ("inv", a as i64, 0, 0.0),
                Node::Add(a, b) => ("add", a as i64, b as i64, 0.0),
                Node::Sub(a, b) => ("sub", a as i64, b as i64, 0.0),
                Node::Mul(a, b) => ("mul", a as i64, b as i64, 0.0),
                Node::Div(a, b) => ("div", a as i64, b as i64, 0.0),
            };
            raw.push([code(op), n as i64, a, b]);
            constants.push(c);
            for &(o, idx) in &outs_of[n] {
                raw.push([code("output"), n as i64, o as i64, idx as i64]);
                constants.push(0.0);
            }
        }
        Tape::new(&raw, &constants, self.nodes.len(), inputs, out_sizes)
            .expect("emitted tapes index their own registers and arguments")
    }
}

thread_local! {
    /// The graph that [`Traced`] operations record into, while [`trace`] runs.
    static GRAPH: RefCell<Graph> = RefCell::new(Graph::default());
}

fn record(op: impl FnOnce(&mut Graph) -> u32) -> Traced {
    Traced(GRAPH.with_borrow_mut(op))
}

/// A scalar that records the operations done on it (a node of the graph being traced).
#[derive(Debug, Clone, Copy)]
pub struct Traced(u32);

impl From<f64> for Traced {
    fn from(c: f64) -> Self {
        record(|g| g.constant(c))
    }
}

macro_rules! traced_binary {
    ($tr:ident, $f:ident, $method:ident) => {
        impl $tr for Traced {
            type Output = Traced;
            fn $f(self, b: Traced) -> Traced {
                record(|g| g.$method(self.0, b.0))
            }
        }
        impl $tr<f64> for Traced {
            type Output = Traced;
            fn $f(self, b: f64) -> Traced {
                record(|g| {
                    let c = g.constant(b);
                    g.$method(self.0, c)
                })
            }
        }
    };
}

traced_binary!(Add, add, add);
traced_binary!(Sub, sub, sub);
traced_binary!(Mul, mul, mul);
traced_binary!(Div, div, div);

impl Neg for Traced {
    type Output = Traced;
    fn neg(self) -> Traced {
        record(|g| g.neg(self.0))
    }
}

impl AddAssign for Traced {
    fn add_assign(&mut self, b: Traced) {
        *self = *self + b;
    }
}

impl SubAssign for Traced {
    fn sub_assign(&mut self, b: Traced) {
        *self = *self - b;
    }
}

impl Scalar for Traced {
    fn sin_cos(self) -> (Self, Self) {
        (record(|g| g.sin(self.0)), record(|g| g.cos(self.0)))
    }
    fn recip(self) -> Self {
        record(|g| g.inv(self.0))
    }
    /// The value of a constant; NaN for anything that depends on the inputs (a traced
    /// `eval` must not branch on values).
    fn re(&self) -> f64 {
        GRAPH.with_borrow(|g| g.value(self.0).unwrap_or(f64::NAN))
    }
}

/// The Hessian of `lam . f(x, u)` in `z = (x, u)` as a tape, and its structural pattern.
#[derive(Debug, Clone)]
pub struct HessianTape {
    /// Arguments `(x, u, lam)`, output the `nz x nz` row-major Hessian (both triangles of
    /// the structural entries; the others are not written).
    pub tape: Tape,
    /// `true` at the structural entries (row-major, `nz x nz`, symmetric).
    pub pattern: Vec<bool>,
    /// The tape's built-in kernel, if its shape has one (it then runs `eval_many`).
    pub compiled: Option<Compiled>,
}

impl HessianTape {
    /// `hess` (`nz x nz`, row-major) = the Hessian of `lam . f` at `(x, u)`.
    pub fn eval(&self, x: &[f64], u: &[f64], lam: &[f64], hess: &mut [f64]) {
        let [nx, nu, _] = self.sizes();
        let hess = &mut hess[..(nx + nu) * (nx + nu)];
        hess.iter_mut().for_each(|v| *v = 0.0);
        self.tape.eval(&[x, u, lam], &mut [hess]);
    }

    /// The Hessians at every point of `zs` (rows `z = (x, u)`) with the multiplier rows
    /// `lams` (`nx` each), one `nz x nz` block per point into `hess`.
    pub fn eval_many(&self, zs: &[f64], lams: &[f64], hess: &mut [f64]) {
        let [nx, nu, _] = self.sizes();
        let nz = nx + nu;
        let count = zs.len() / nz;
        let hess = &mut hess[..count * nz * nz];
        hess.iter_mut().for_each(|v| *v = 0.0);
        let [x, u] = Strided::state_and_input(zs, nx, nz);
        let lam = Strided {
            data: lams,
            offset: 0,
            stride: nx,
        };
        let args = [x, u, lam];
        match &self.compiled {
            Some(kernel) => kernel.eval_many(count, &args, &mut [hess]),
            None => self.tape.eval_many(count, &args, &mut [hess]),
        }
    }

    fn sizes(&self) -> [usize; 3] {
        let s = self.tape.inputs();
        [s[0], s[1], s[2]]
    }
}

/// `f(x, u)` and its Jacobian `[df/dx | df/du]` as a tape, and the Jacobian's structural
/// pattern.
#[derive(Debug, Clone)]
pub struct JacobianTape {
    /// Arguments `(x, u)`; outputs `f` (`nx`) and the row-major `nx x nz` Jacobian (its
    /// structural entries; the others are not written).
    pub tape: Tape,
    /// `true` where `d f_i / d z_j` can be non-zero (row-major, `nx x nz`).
    pub pattern: Vec<bool>,
    /// The tape's built-in kernel, if its shape has one (it then runs `eval_many`).
    pub compiled: Option<Compiled>,
}

impl JacobianTape {
    /// `f` and the Jacobian at every point of `zs` (rows `z = (x, u)`), as
    /// [`crate::Dynamics::jacobian_many`].
    ///
    /// # Panics
    /// If `out` or `jac` is too short for the points of `zs`.
    pub fn eval_many(&self, zs: &[f64], out: &mut [f64], jac: &mut [f64]) {
        let s = self.tape.inputs();
        let (nx, nz) = (s[0], s[0] + s[1]);
        let count = zs.len() / nz;
        let jac = &mut jac[..count * nx * nz];
        jac.iter_mut().for_each(|v| *v = 0.0);
        let args = Strided::state_and_input(zs, nx, nz);
        let outs = &mut [&mut out[..count * nx], jac];
        match &self.compiled {
            Some(kernel) => kernel.eval_many(count, &args, outs),
            None => self.tape.eval_many(count, &args, outs),
        }
    }
}

/// Traces `eval` once and builds the tape of `f` and its Jacobian: one forward sweep per
/// input, structural zeros skipped; the tape is optimised ([`Tape::optimised`]).
pub fn jacobian_tape(
    nx: usize,
    nu: usize,
    eval: impl FnOnce(&[Traced], &[Traced], &mut [Traced]),
) -> JacobianTape {
    let emitted = emitted_jacobian_tape(nx, nu, eval);
    let tape = emitted.tape.optimised();
    JacobianTape {
        compiled: Compiled::of(&emitted.tape.optimised_for_kernel()),
        tape,
        ..emitted
    }
}

/// [`jacobian_tape`] as emitted from the graph, before [`Tape::optimised`] (no kernel).
fn emitted_jacobian_tape(
    nx: usize,
    nu: usize,
    eval: impl FnOnce(&[Traced], &[Traced], &mut [Traced]),
) -> JacobianTape {
    let nz = nx + nu;
    let Trace { mut graph, z, f } = Trace::new(nx, nu, eval);
    let count = graph.nodes.len();
    let mut outputs: Vec<(u32, u32, u32)> = f
        .iter()
        .enumerate()
        .map(|(i, &n)| (0, i as u32, n))
        .collect();
    let mut pattern = vec![false; nx * nz];
    for (j, &dir) in z.iter().enumerate() {
        let tangent = graph.forward(count, dir);
        for (i, &fi) in f.iter().enumerate() {
            if let Some(d) = tangent[fi as usize].filter(|&d| !graph.is(d, 0.0)) {
                pattern[i * nz + j] = true;
                outputs.push((1, (i * nz + j) as u32, d));
            }
        }
    }
    let tape = graph.emit(&outputs, &[nx, nu], &[nx, nx * nz]);
    JacobianTape {
        tape,
        pattern,
        compiled: None,
    }
}

/// A model's Hessian tape, traced on first use (a model built for `f` alone never pays
/// for the trace).
#[derive(Debug, Clone, Default)]
pub struct LazyHessian(OnceLock<HessianTape>);

impl LazyHessian {
    /// The tape of `eval` (see [`hessian_tape`]), traced on the first call.
    pub fn get(
        &self,
        nx: usize,
        nu: usize,
        eval: impl FnOnce(&[Traced], &[Traced], &mut [Traced]),
    ) -> &HessianTape {
        self.0.get_or_init(|| hessian_tape(nx, nu, eval))
    }
}

/// A model's Jacobian tape, traced on first use.
#[derive(Debug, Clone, Default)]
pub struct LazyJacobian(OnceLock<JacobianTape>);

impl LazyJacobian {
    /// The tape of `eval` (see [`jacobian_tape`]), traced on the first call.
    pub fn get(
        &self,
        nx: usize,
        nu: usize,
        eval: impl FnOnce(&[Traced], &[Traced], &mut [Traced]),
    ) -> &JacobianTape {
        self.0.get_or_init(|| jacobian_tape(nx, nu, eval))
    }
}

/// `eval` traced once: the graph, the input nodes `z = (x, u)` and the output nodes `f`.
struct Trace {
    graph: Graph,
    z: Vec<u32>,
    f: Vec<u32>,
}

impl Trace {
    fn new(nx: usize, nu: usize, eval: impl FnOnce(&[Traced], &[Traced], &mut [Traced])) -> Self {
        GRAPH.set(Graph::default());
        let inputs = |arg: u32, n: usize| -> Vec<Traced> {
            (0..n as u32)
                .map(|i| record(|g| g.node(Node::Input(arg, i))))
                .collect()
        };
        let (x, u) = (inputs(0, nx), inputs(1, nu));
        let mut out = vec![Traced::from(0.0); nx];
        eval(&x, &u, &mut out);
        Trace {
            graph: GRAPH.take(),
            z: x.iter().chain(&u).map(|t| t.0).collect(),
            f: out.iter().map(|t| t.0).collect(),
        }
    }
}

/// Traces `eval` (a model's `f` over `nx` states and `nu` inputs) once and builds the
/// Hessian tape of `lam . f`, optimised ([`Tape::optimised`]).
pub fn hessian_tape(
    nx: usize,
    nu: usize,
    eval: impl FnOnce(&[Traced], &[Traced], &mut [Traced]),
) -> HessianTape {
    let emitted = emitted_hessian_tape(nx, nu, eval);
    let tape = emitted.tape.optimised();
    HessianTape {
        compiled: Compiled::of(&emitted.tape.optimised_for_kernel()),
        tape,
        ..emitted
    }
}

/// [`hessian_tape`] as emitted from the graph, before [`Tape::optimised`] (no kernel).
fn emitted_hessian_tape(
    nx: usize,
    nu: usize,
    eval: impl FnOnce(&[Traced], &[Traced], &mut [Traced]),
) -> HessianTape {
    let nz = nx + nu;
    let Trace { mut graph, z, f } = Trace::new(nx, nu, eval);
    let seeds: Vec<(u32, u32)> = (0..nx as u32)
        .map(|i| (f[i as usize], graph.node(Node::Input(2, i))))
        .collect();
    let adjoint = graph.reverse(&seeds);
    let count = graph.nodes.len();
    let mut outputs = Vec::new();
    let mut pattern = vec![false; nz * nz];
    for (j, &dir) in z.iter().enumerate() {
        let tangent = graph.forward(count, dir);
        for (i, &zi) in z.iter().enumerate().skip(j) {
            let entry = adjoint[zi as usize].and_then(|g| tangent[g as usize]);
            if let Some(h) = entry.filter(|&h| !graph.is(h, 0.0)) {
                for e in [i * nz + j, j * nz + i] {
                    if !pattern[e] {
                        pattern[e] = true;
                        outputs.push((0, e as u32, h));
                    }
                }
            }
        }
    }
    let tape = graph.emit(&outputs, &[nx, nu, nx], &[nz * nz]);
    HessianTape {
        tape,
        pattern,
        compiled: None,
    }
}

#[cfg(test)]
mod tests {
    use super::{emitted_hessian_tape, emitted_jacobian_tape, hessian_tape, jacobian_tape};
    use crate::scalar::Scalar;
    use crate::tape::Strided;
    use crate::{Ballbot, Quadrotor};
    use nalgebra::{Const, U1};
    use num_dual::{Derivative, Dual2SVec64, DualSVec64};

    /// Every operation of `Scalar`, `nx = 2`, `nu = 1`: control-affine in `u`.
    fn toy<D: Scalar>(x: &[D], u: &[D], out: &mut [D]) {
        let (s, c) = x[0].sin_cos();
        out[0] = x[0] * x[0] * x[1] + s * u[0] - (x[1] + 2.5).recip() / 3.0;
        out[1] = -(x[1] * x[1] * x[1]) + c * u[0] / (x[0] * x[0] + 1.0) - x[1] * 0.0;
    }

    #[test]
    fn hessian_tape_equals_num_dual_and_skips_zero_entries() {
        let ht = hessian_tape(2, 1, toy);
        // u x u is structurally zero (affine in u), and so is x1 x u (u multiplies
        // functions of x0 only); everything else is not.
        let want_pattern = [true, true, true, true, true, false, true, false, false];
        assert_eq!(ht.pattern, want_pattern);
        for (z, lam) in [
            ([0.3, -0.7, 1.9], [0.6, -1.3]),
            ([-1.1, 0.4, -0.2], [2.0, 0.5]),
        ] {
            let mut zd: [Dual2SVec64<3>; 3] = std::array::from_fn(|i| Dual2SVec64::from_re(z[i]));
            for (k, zk) in zd.iter_mut().enumerate() {
                zk.v1 = Derivative::derivative_generic(U1, Const::<3>, k);
            }
            let mut fz = [Dual2SVec64::<3>::from_re(0.0); 2];
            toy(&zd[..2], &zd[2..], &mut fz);
            let mut hess = [f64::NAN; 9];
            ht.eval(&z[..2], &z[2..], &lam, &mut hess);
            for i in 0..3 {
                for j in 0..3 {
                    let want: f64 = (0..2)
                        .map(|r| lam[r] * fz[r].v2.unwrap_generic(Const::<3>, Const::<3>)[(i, j)])
                        .sum();
                    let got = hess[i * 3 + j];
                    assert!(
                        (got - want).abs() <= 1e-14 * want.abs().max(1.0),
                        "{i} {j}: {got} {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn jacobian_tape_equals_num_dual_and_skips_zero_entries() {
        let jt = jacobian_tape(2, 1, toy);
        // f0 depends on every variable, f1 too (the x1 * 0 term folds away, x1^3 stays)
        assert_eq!(jt.pattern, [true; 6]);
        let zs = [0.3, -0.7, 1.9, -1.1, 0.4, -0.2, 0.8, 1.3, 0.1];
        let (mut f, mut jac) = ([f64::NAN; 6], [f64::NAN; 18]);
        jt.eval_many(&zs, &mut f, &mut jac);
        for (p, z) in zs.chunks(3).enumerate() {
            let mut zd: [DualSVec64<3>; 3] = std::array::from_fn(|i| DualSVec64::from_re(z[i]));
            for (k, zk) in zd.iter_mut().enumerate() {
                zk.eps = Derivative::derivative_generic(Const::<3>, U1, k);
            }
            let mut fz = [DualSVec64::<3>::from_re(0.0); 2];
            toy(&zd[..2], &zd[2..], &mut fz);
            for i in 0..2 {
                assert!((f[2 * p + i] - fz[i].re).abs() <= 1e-15 * fz[i].re.abs().max(1.0));
                let eps = fz[i].eps.unwrap_generic(Const::<3>, U1);
                for j in 0..3 {
                    let (got, want) = (jac[(2 * p + i) * 3 + j], eps[j]);
                    assert!(
                        (got - want).abs() <= 1e-14 * want.abs().max(1.0),
                        "point {p} df{i}/dz{j}: {got} {want}"
                    );
                }
            }
        }
        // an input f does not depend on has no entries
        let linear = jacobian_tape(1, 1, |x: &[_], _u: &[_], out: &mut [_]| out[0] = x[0] * 2.0);
        assert_eq!(linear.pattern, [true, false]);
    }

    /// Random points: `count` rows of `n` values in [-2, 2] (a fixed linear congruential
    /// sequence).
    fn random_rows(count: usize, n: usize, seed: u64) -> Vec<f64> {
        let mut state = seed;
        (0..count * n)
            .map(|_| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                4.0 * ((state >> 11) as f64 / (1u64 << 53) as f64) - 2.0
            })
            .collect()
    }

    /// The optimised model tapes write the same entries as the emitted ones, with the
    /// same values bit for bit, at random points, and are shorter.
    #[test]
    fn optimised_model_tapes_equal_the_emitted_ones() {
        let ballbot = Ballbot::default();
        let quadrotor = Quadrotor::default();
        type Eval<'a> = Box<dyn Fn(&[super::Traced], &[super::Traced], &mut [super::Traced]) + 'a>;
        let models: [(&str, usize, usize, Eval); 2] = [
            ("ballbot", 10, 3, Box::new(|x, u, o| ballbot.eval(x, u, o))),
            (
                "quadrotor",
                12,
                4,
                Box::new(|x, u, o| quadrotor.eval(x, u, o)),
            ),
        ];
        for (name, nx, nu, eval) in &models {
            let (nx, nu, nz) = (*nx, *nu, nx + nu);
            let count = 45;
            let zs = random_rows(count, nz, 7);
            let lams = random_rows(count, nx, 11);
            let [x, u] = Strided::state_and_input(&zs, nx, nz);
            let lam = Strided {
                data: &lams,
                offset: 0,
                stride: nx,
            };
            let hessians = [
                emitted_hessian_tape(nx, nu, eval).tape,
                hessian_tape(nx, nu, eval).tape,
            ];
            let jacobians = [
                emitted_jacobian_tape(nx, nu, eval).tape,
                jacobian_tape(nx, nu, eval).tape,
            ];
            let hess = hessians.each_ref().map(|t| {
                let mut h = vec![f64::NAN; count * nz * nz];
                t.eval_many(count, &[x, u, lam], &mut [&mut h]);
                h
            });
            let jac = jacobians.each_ref().map(|t| {
                let (mut f, mut j) = (vec![f64::NAN; count * nx], vec![f64::NAN; count * nx * nz]);
                t.eval_many(count, &[x, u], &mut [&mut f, &mut j]);
                [f, j]
            });
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&hess[0]), bits(&hess[1]), "{name} Hessian");
            assert_eq!(bits(&jac[0][0]), bits(&jac[1][0]), "{name} f");
            assert_eq!(bits(&jac[0][1]), bits(&jac[1][1]), "{name} Jacobian");
            for [emitted, optimised] in [&hessians, &jacobians] {
                assert!(optimised.len() < emitted.len(), "{name}");
                assert_eq!(optimised.written(0), emitted.written(0));
            }
        }
    }

    /// The checked-in kernels are the ones the models' tapes generate now (after a change
    /// of the model or of the tape passes, regenerate them with
    /// `RUSTTRAJ_WRITE_KERNELS=1 cargo test -p rusttraj-dynamics --lib kernels`), the
    /// models run them, and they give the interpreter's values bit for bit.
    #[test]
    fn kernels_are_generated_from_the_current_tapes() {
        let ballbot = Ballbot::default();
        let eval = |x: &[_], u: &[_], o: &mut [_]| ballbot.eval(x, u, o);
        let (hessian, jacobian) = (hessian_tape(10, 3, eval), jacobian_tape(10, 3, eval));
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/tape/kernel");
        let quadrotor = Quadrotor::default();
        let quad_eval = |x: &[_], u: &[_], o: &mut [_]| quadrotor.eval(x, u, o);
        let kernel_tapes = [
            emitted_hessian_tape(10, 3, eval)
                .tape
                .optimised_for_kernel(),
            emitted_jacobian_tape(10, 3, eval)
                .tape
                .optimised_for_kernel(),
            emitted_hessian_tape(12, 4, quad_eval)
                .tape
                .optimised_for_kernel(),
        ];
        for (file, tape, about) in [
            (
                "ballbot_hessian",
                &kernel_tapes[0],
                "the ballbot's Hessian tape",
            ),
            (
                "ballbot_jacobian",
                &kernel_tapes[1],
                "the ballbot's Jacobian tape",
            ),
            (
                "quadrotor_hessian",
                &kernel_tapes[2],
                "the quadrotor's Hessian tape",
            ),
        ] {
            let path = dir.join(format!("{file}.rs"));
            let source = tape.kernel_source(about);
            if std::env::var_os("RUSTTRAJ_WRITE_KERNELS").is_some() {
                std::fs::write(&path, &source).unwrap();
            }
            let stored = std::fs::read_to_string(&path).unwrap();
            assert!(stored == source, "{file}.rs is out of date: regenerate it");
        }
        assert!(hessian.compiled.is_some() && jacobian.compiled.is_some());
        let (nx, nz, count) = (10, 13, 23);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let quad = hessian_tape(12, 4, quad_eval);
        for (what, h, nx, nz) in [("ballbot", &hessian, nx, nz), ("quadrotor", &quad, 12, 16)] {
            let zs = random_rows(count, nz, 3);
            let lams = random_rows(count, nx, 4);
            let [x, u] = Strided::state_and_input(&zs, nx, nz);
            let lam = Strided {
                data: &lams,
                offset: 0,
                stride: nx,
            };
            let mut want = vec![f64::NAN; count * nz * nz];
            h.tape.eval_many(count, &[x, u, lam], &mut [&mut want]);
            let mut got = vec![f64::NAN; count * nz * nz];
            let kernel = h.compiled.as_ref().unwrap();
            kernel.eval_many(count, &[x, u, lam], &mut [&mut got]);
            assert_eq!(bits(&got), bits(&want), "{what} Hessian kernel");
        }
        let zs = random_rows(count, nz, 5);
        let [x, u] = Strided::state_and_input(&zs, nx, nz);
        let mut want = [vec![f64::NAN; count * nx], vec![f64::NAN; count * nx * nz]];
        let [wf, wj] = &mut want;
        jacobian.tape.eval_many(count, &[x, u], &mut [wf, wj]);
        let mut got = [vec![f64::NAN; count * nx], vec![f64::NAN; count * nx * nz]];
        let [gf, gj] = &mut got;
        let kernel = jacobian.compiled.as_ref().unwrap();
        kernel.eval_many(count, &[x, u], &mut [gf, gj]);
        assert_eq!(bits(&got.concat()), bits(&want.concat()), "Jacobian kernel");
        // other parameters trace to other constants of the same shape: the same kernel
        let heavier = Ballbot::new(crate::BallbotParams {
            m_b: 3.0,
            ..Default::default()
        });
        let eval = |x: &[_], u: &[_], o: &mut [_]| heavier.eval(x, u, o);
        assert!(hessian_tape(10, 3, eval).compiled.is_some());
    }
}
