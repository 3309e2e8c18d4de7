//! The KKT factorisation alone, on matrices the SQP's QP solvers built: QDLDL (Clarabel's,
//! AMD ordering) against faer's sparse `LDL'` (simplicial and supernodal), each with AMD
//! and with the transcription's stage-wise ordering. Numeric refactorisation and one
//! back-solve; nnz(L) and flops of each ordering are printed first.
//! Run: `cargo bench -p rusttraj-sqp --bench kkt_factor`.
//!
//! The matrices (`benches/kkt/*.txt`: dimension, rows, nnz, whether dynamically
//! regularised; then the upper triangle's column pointers, row indices and values) are the
//! active-set solve's KKT matrices `[P, A'; A, -D]` in the middle of three solves from the
//! zero guess: ballbot one_obstacle trapezoidal N = 180 and Hermite-Simpson N = 190, and the
//! quadrotor Hermite-Simpson N = 75.

use clarabel::algebra::CscMatrix;
use clarabel::qdldl::{QDLDLFactorisation, QDLDLSettings};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::ldlt::factor::LdltRegularization;
use faer::perm::PermRef;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LdltRef, SymbolicCholesky,
    SymbolicCholeskyRaw, SymmetricOrdering,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};
use std::hint::black_box;

const CASES: [&str; 3] = [
    "one_obstacle_trapezoidal_n180",
    "one_obstacle_hermite_simpson_n190",
    "quadrotor_hermite_simpson_n75",
];

/// A KKT matrix as dumped: upper triangle, `rows` rows after the `n` variables.
struct Kkt {
    m: CscMatrix<f64>,
    rows: usize,
    regularize: bool,
}

fn load(name: &str) -> Kkt {
    let path = format!("{}/benches/kkt/{name}.txt", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).expect("KKT matrix file");
    let mut lines = text.lines();
    let head: Vec<usize> = parse(lines.next().unwrap());
    let (dim, rows, regularize) = (head[0], head[1], head[3] == 1);
    let colptr: Vec<usize> = parse(lines.next().unwrap());
    let rowval: Vec<usize> = parse(lines.next().unwrap());
    let nzval: Vec<f64> = parse(lines.next().unwrap());
    Kkt {
        m: CscMatrix::new(dim, dim, colptr, rowval, nzval),
        rows,
        regularize,
    }
}

fn parse<T: std::str::FromStr>(line: &str) -> Vec<T> {
    line.split_whitespace()
        .map(|t| t.parse().ok().unwrap())
        .collect()
}

impl Kkt {
    fn signs(&self) -> Vec<i8> {
        let n = self.m.n - self.rows;
        (0..self.m.n).map(|i| if i < n { 1 } else { -1 }).collect()
    }

    /// The stage-wise ordering: the variables in the transcription's node-major order, each
    /// row right after the last variable it touches (the free final time aside), the final
    /// time (the densest variable column) and the rows touching nothing else last.
    fn stage_order(&self) -> Vec<usize> {
        let (dim, n) = (self.m.n, self.m.n - self.rows);
        let mut count = vec![0_usize; n];
        for &i in &self.m.rowval[self.m.colptr[n]..] {
            if i < n {
                count[i] += 1;
            }
        }
        let free = (0..n).max_by_key(|&i| count[i]).unwrap();
        let mut by_var: Vec<Vec<usize>> = vec![Vec::new(); n + 1];
        for r in 0..self.rows {
            let cols = &self.m.rowval[self.m.colptr[n + r]..self.m.colptr[n + r + 1]];
            let key = cols
                .iter()
                .filter(|&&i| i < n && i != free)
                .max()
                .copied()
                .unwrap_or(n);
            by_var[key].push(n + r);
        }
        let mut order = Vec::with_capacity(dim);
        for (j, rows) in by_var.iter().enumerate().take(n) {
            if j != free {
                order.push(j);
                order.extend(rows);
            }
        }
        order.push(free);
        order.extend(&by_var[n]);
        order
    }
}

fn qdldl(kkt: &Kkt, perm: Option<Vec<usize>>) -> QDLDLFactorisation<f64> {
    let settings = QDLDLSettings {
        Dsigns: Some(kkt.signs()),
        regularize_enable: kkt.regularize,
        perm,
        ..QDLDLSettings::default()
    };
    QDLDLFactorisation::new(&kkt.m, Some(settings)).expect("QDLDL")
}

/// A faer `LDL'` of a KKT matrix: symbolic analysis once, values and workspace reused.
struct Faer<'a> {
    kkt: &'a Kkt,
    symbolic: SymbolicCholesky<usize>,
    values: Vec<f64>,
    signs: Vec<i8>,
    mem: MemBuffer,
}

impl<'a> Faer<'a> {
    fn new(kkt: &'a Kkt, supernodal: bool, order: Option<&[usize]>) -> Self {
        let m = &kkt.m;
        let pattern = SymbolicSparseColMatRef::new_checked(m.n, m.n, &m.colptr, None, &m.rowval);
        let inverse = order.map(|o| {
            let mut inv = vec![0; o.len()];
            for (k, &i) in o.iter().enumerate() {
                inv[i] = k;
            }
            inv
        });
        let ordering = match (order, inverse.as_deref()) {
            (Some(fwd), Some(inv)) => {
                SymmetricOrdering::Custom(PermRef::new_checked(fwd, inv, m.n))
            }
            _ => SymmetricOrdering::Amd,
        };
        let params = CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: if supernodal {
                SupernodalThreshold::FORCE_SUPERNODAL
            } else {
                SupernodalThreshold::FORCE_SIMPLICIAL
            },
            ..Default::default()
        };
        let symbolic =
            factorize_symbolic_cholesky(pattern, Side::Upper, ordering, params).expect("symbolic");
        let req = StackReq::any_of(&[
            symbolic.factorize_numeric_ldlt_scratch::<f64>(Par::Seq, Default::default()),
            symbolic.solve_in_place_scratch::<f64>(1, Par::Seq),
        ]);
        Self {
            values: vec![0.0; symbolic.len_val()],
            symbolic,
            signs: kkt.signs(),
            mem: MemBuffer::new(req),
            kkt,
        }
    }

    fn factor(&mut self) {
        let m = &self.kkt.m;
        let pattern = SymbolicSparseColMatRef::new_checked(m.n, m.n, &m.colptr, None, &m.rowval);
        let a = SparseColMatRef::new(pattern, &m.nzval);
        let regularization = if self.kkt.regularize {
            LdltRegularization {
                dynamic_regularization_signs: Some(&self.signs),
                dynamic_regularization_delta: 1e-7,
                dynamic_regularization_epsilon: 1e-12,
            }
        } else {
            LdltRegularization::default()
        };
        self.symbolic
            .factorize_numeric_ldlt(
                &mut self.values,
                a,
                Side::Upper,
                regularization,
                Par::Seq,
                MemStack::new(&mut self.mem),
                Default::default(),
            )
            .expect("faer LDL'");
    }

    fn solve(&mut self, x: &mut [f64]) {
        let n = x.len();
        LdltRef::new(&self.symbolic, &self.values).solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(x, n, 1),
            Par::Seq,
            MemStack::new(&mut self.mem),
        );
    }

    /// nnz of `L` below the diagonal and the factorisation's multiply-adds `sum c_j^2`.
    fn counts(&self) -> (usize, f64) {
        match self.symbolic.raw() {
            SymbolicCholeskyRaw::Simplicial(s) => {
                let cols: Vec<usize> = s.col_ptr().windows(2).map(|w| w[1] - w[0] - 1).collect();
                (
                    cols.iter().sum(),
                    cols.iter().map(|&c| (c as f64).powi(2)).sum(),
                )
            }
            SymbolicCholeskyRaw::Supernodal(s) => {
                let (mut nnz, mut flops) = (0, 0.0);
                for k in 0..s.n_supernodes() {
                    let w = s.supernode_end()[k] - s.supernode_begin()[k];
                    let below = s.supernode(k).pattern().len();
                    nnz += w * (w - 1) / 2 + w * below;
                    for j in 0..w {
                        flops += ((w - 1 - j + below) as f64).powi(2);
                    }
                }
                (nnz, flops)
            }
        }
    }
}

/// `max |K x - b| / max |b|` for the full symmetric `K` of the upper triangle `m`.
fn residual(m: &CscMatrix<f64>, x: &[f64], b: &[f64]) -> f64 {
    let mut r = b.to_vec();
    for j in 0..m.n {
        for k in m.colptr[j]..m.colptr[j + 1] {
            let (i, v) = (m.rowval[k], m.nzval[k]);
            r[i] -= v * x[j];
            if i != j {
                r[j] -= v * x[i];
            }
        }
    }
    let scale = b.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    r.iter().fold(0.0_f64, |a, v| a.max(v.abs())) / scale
}

/// `sum c_j^2` over the column counts `c_j` of a factor with column pointers `colptr`
/// (diagonal not stored): an up-looking `LDL'`'s multiply-adds, as QDLDL does them.
fn column_flops(colptr: &[usize]) -> f64 {
    colptr
        .windows(2)
        .map(|w| ((w[1] - w[0]) as f64).powi(2))
        .sum()
}

fn rhs(dim: usize) -> Vec<f64> {
    (0..dim)
        .map(|i| ((i * 7919) % 1013) as f64 / 1013.0 - 0.5)
        .collect()
}

fn report(name: &str, kkt: &Kkt) {
    let b = rhs(kkt.m.n);
    let stage = kkt.stage_order();
    for (label, perm) in [("amd", None), ("stage", Some(stage.clone()))] {
        let mut q = qdldl(kkt, perm);
        let mut x = b.clone();
        q.solve(&mut x);
        let flops = column_flops(&q.L.colptr);
        eprintln!(
            "{name} qdldl/{label}: dim {} nnz(L) {} flops {:.3e} residual {:.1e} positive {} \
             regularised pivots {} smallest |pivot| {:.1e}",
            kkt.m.n,
            q.L.nnz(),
            flops,
            residual(&kkt.m, &x, &b),
            q.positive_inertia(),
            q.regularize_count(),
            q.D.iter().fold(f64::INFINITY, |m, d| m.min(d.abs()))
        );
    }
    for scale in [0.3, 3.0, 100.0] {
        let settings = QDLDLSettings {
            Dsigns: Some(kkt.signs()),
            regularize_enable: kkt.regularize,
            amd_dense_scale: scale,
            ..QDLDLSettings::default()
        };
        let q = QDLDLFactorisation::new(&kkt.m, Some(settings)).expect("QDLDL");
        eprintln!(
            "{name} qdldl/amd dense scale {scale}: nnz(L) {} flops {:.3e}",
            q.L.nnz(),
            column_flops(&q.L.colptr)
        );
    }
    for supernodal in [false, true] {
        for (label, order) in [("amd", None), ("stage", Some(stage.as_slice()))] {
            let mut f = Faer::new(kkt, supernodal, order);
            f.factor();
            let mut x = b.clone();
            f.solve(&mut x);
            let (nnz, flops) = f.counts();
            let kind = if supernodal {
                "supernodal"
            } else {
                "simplicial"
            };
            eprintln!(
                "{name} faer-{kind}/{label}: nnz(L) {nnz} flops {flops:.3e} residual {:.1e}",
                residual(&kkt.m, &x, &b)
            );
        }
    }
}

/// Solves `K x = b` for the `k <= 8` right-hand sides in `cols` at once with QDLDL's
/// factors (`P K P' = L D L'`), reading `L` once: the right-hand sides interleaved by row.
fn solve_many(q: &QDLDLFactorisation<f64>, cols: &mut [Vec<f64>], work: &mut Vec<f64>) {
    let k = cols.len();
    let dim = q.D.len();
    work.resize(dim * k, 0.0);
    for (i, &p) in q.perm.iter().enumerate() {
        for (c, col) in cols.iter().enumerate() {
            work[i * k + c] = col[p];
        }
    }
    let (lp, li, lx) = (&q.L.colptr, &q.L.rowval, &q.L.nzval);
    let mut xi = [0.0; 8];
    for i in 0..dim {
        xi[..k].copy_from_slice(&work[i * k..i * k + k]);
        for (&r, &v) in li[lp[i]..lp[i + 1]].iter().zip(&lx[lp[i]..lp[i + 1]]) {
            let row = &mut work[r * k..r * k + k];
            for c in 0..k {
                row[c] -= v * xi[c];
            }
        }
    }
    for i in (0..dim).rev() {
        let mut s = [0.0; 8];
        for (&r, &v) in li[lp[i]..lp[i + 1]].iter().zip(&lx[lp[i]..lp[i + 1]]) {
            let row = &work[r * k..r * k + k];
            for c in 0..k {
                s[c] += v * row[c];
            }
        }
        let d = q.Dinv[i];
        for c in 0..k {
            work[i * k + c] = work[i * k + c] * d - s[c];
        }
    }
    for (i, &p) in q.perm.iter().enumerate() {
        for (c, col) in cols.iter_mut().enumerate() {
            col[p] = work[i * k + c];
        }
    }
}

/// Border columns of the Schur complement come in groups (about 3 per bordering on the
/// solves these matrices come from): `k` right-hand sides solved at once against `k`
/// single solves, and the batched solution checked against the single one.
fn kkt_many(c: &mut Criterion) {
    let mut group = c.benchmark_group("kkt_many");
    group.sample_size(30);
    for name in CASES {
        let kkt = load(name);
        let mut q = qdldl(&kkt, None);
        let b = rhs(kkt.m.n);
        let mut work = Vec::new();
        for k in [1, 2, 3, 4, 8] {
            let columns: Vec<Vec<f64>> = (0..k)
                .map(|c| b.iter().map(|v| v * (c + 1) as f64).collect())
                .collect();
            let mut batched = columns.clone();
            solve_many(&q, &mut batched, &mut work);
            for (col, want) in batched.iter().zip(&columns) {
                let mut single = want.clone();
                q.solve(&mut single);
                let scale = single.iter().fold(1.0_f64, |m, v| m.max(v.abs()));
                let err = col
                    .iter()
                    .zip(&single)
                    .fold(0.0_f64, |m, (a, b)| m.max((a - b).abs()));
                assert!(err <= 1e-12 * scale, "{name} k {k}: {err:e} of {scale:e}");
            }
            group.bench_function(BenchmarkId::new(format!("batched/{k}"), name), |bn| {
                bn.iter(|| {
                    let mut x = columns.clone();
                    solve_many(&q, &mut x, &mut work);
                    black_box(x)
                })
            });
            group.bench_function(BenchmarkId::new(format!("single/{k}"), name), |bn| {
                bn.iter(|| {
                    let mut x = columns.clone();
                    for col in x.iter_mut() {
                        q.solve(col);
                    }
                    black_box(x)
                })
            });
        }
    }
    group.finish();
}

fn kkt_factor(c: &mut Criterion) {
    let mut group = c.benchmark_group("kkt");
    group.sample_size(30);
    for name in CASES {
        let kkt = load(name);
        report(name, &kkt);
        let b = rhs(kkt.m.n);
        let stage = kkt.stage_order();
        let all: Vec<usize> = (0..kkt.m.nzval.len()).collect();
        for (label, perm) in [("amd", None), ("stage", Some(stage.clone()))] {
            let mut q = qdldl(&kkt, perm);
            group.bench_function(
                BenchmarkId::new(format!("qdldl/{label}/factor"), name),
                |bn| {
                    bn.iter(|| {
                        q.update_values(&all, &kkt.m.nzval);
                        q.refactor().unwrap();
                    })
                },
            );
            group.bench_function(
                BenchmarkId::new(format!("qdldl/{label}/solve"), name),
                |bn| {
                    bn.iter(|| {
                        let mut x = b.clone();
                        q.solve(&mut x);
                        black_box(x)
                    })
                },
            );
        }
        for supernodal in [false, true] {
            let kind = if supernodal {
                "supernodal"
            } else {
                "simplicial"
            };
            for (label, order) in [("amd", None), ("stage", Some(stage.as_slice()))] {
                let mut f = Faer::new(&kkt, supernodal, order);
                group.bench_function(
                    BenchmarkId::new(format!("faer-{kind}/{label}/factor"), name),
                    |bn| bn.iter(|| f.factor()),
                );
                f.factor();
                group.bench_function(
                    BenchmarkId::new(format!("faer-{kind}/{label}/solve"), name),
                    |bn| {
                        bn.iter(|| {
                            let mut x = b.clone();
                            f.solve(&mut x);
                            black_box(x)
                        })
                    },
                );
            }
        }
    }
    group.finish();
}

criterion_group!(benches, kkt_factor, kkt_many);
criterion_main!(benches);
