//! [`Tape::optimised`]: the same values, bit for bit, from fewer instructions.
//!
//! The tape is read into single-assignment form (every instruction writes a value of its
//! own), and then:
//! - an instruction that repeats an earlier one on the same values is dropped, and its
//!   readers read the earlier one (common subexpressions);
//! - values that no output needs are dropped; of repeated writes to one output entry, the
//!   last is kept (the one whose value a run leaves there);
//! - a product whose only reader is a sum, a difference or a negation is fused into it:
//!   `a * b + c`, `a * b - c`, `c - a * b`, `a * b + c * d`, `a * b - c * d`, `-(a * b)`.
//!   A fused instruction rounds the product and the sum as the two instructions did (no
//!   fused multiply-add), so each value is the same, with one dispatch and one register
//!   round trip less;
//! - the instructions are ordered to keep runs of one operation together where the
//!   dependencies allow (the interpreter's dispatch branch is then predictable), and
//!   registers are reused once their value is dead.

use super::{Instr, Tape};
use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};
use std::mem::{discriminant, Discriminant};

/// The order of the optimised instructions.
enum Order {
    /// Runs of one operation where the dependencies allow ([`schedule`]).
    Runs,
    /// The order of the tape's own instructions.
    Tape,
}

/// What makes two instructions compute the same value: the operation, the values read and
/// the argument entry or constant bits.
type Key = (Discriminant<Instr>, [u32; 4], u64);

fn key(ins: &Instr) -> Key {
    let reads = ins.registers().0.map(|q| q.unwrap_or(u32::MAX));
    let extra = match *ins {
        Instr::Input { arg, idx, .. } => (u64::from(arg) << 32) | u64::from(idx),
        Instr::Const { value, .. } => value.to_bits(),
        _ => 0,
    };
    (discriminant(ins), reads, extra)
}

/// The values read by `ins` (value ids, in single-assignment form).
fn reads(ins: &Instr) -> impl Iterator<Item = u32> {
    ins.registers().0.into_iter().flatten()
}

impl Tape {
    /// The tape with merged common subexpressions, without dead code, with products fused
    /// into their single sum, difference or negation, reordered and with reused registers
    /// (see the module documentation). It writes the same output entries with the same
    /// values, bit for bit.
    pub fn optimised(&self) -> Tape {
        self.optimised_in(Order::Runs)
    }

    /// As [`Tape::optimised`], but with the instructions in their order in this tape (each
    /// value computed where the tape computes it first): the shorter lifetimes suit a
    /// compiled kernel ([`crate::tape::kernel`]), which has no dispatch to predict.
    pub fn optimised_for_kernel(&self) -> Tape {
        self.optimised_in(Order::Tape)
    }

    fn optimised_in(&self, order: Order) -> Tape {
        let (values, outputs) = self.single_assignment();
        let values = fuse_products(values, &outputs);
        let order = match order {
            Order::Runs => schedule(&values, &outputs),
            Order::Tape => {
                let uses = use_counts(&values, &outputs);
                (0..values.len() as u32)
                    .filter(|&v| uses[v as usize] > 0)
                    .collect()
            }
        };
        let (code, registers) = allocate(&values, &order, &outputs);
        Tape {
            code,
            registers,
            inputs: self.inputs.clone(),
            outputs: self.outputs.clone(),
        }
    }

    /// The tape's instructions as values (instruction `v` writes value `v` and reads
    /// values), common subexpressions merged, and the output writes as triples (output,
    /// entry, value), the last write of each entry only.
    fn single_assignment(&self) -> (Vec<Instr>, Vec<(u32, u32, u32)>) {
        let mut values: Vec<Instr> = Vec::with_capacity(self.code.len());
        let mut index: HashMap<Key, u32> = HashMap::new();
        let mut value_of = vec![u32::MAX; self.registers];
        let mut outputs: Vec<(u32, u32, u32)> = Vec::new();
        let mut entry_at: HashMap<(u32, u32), usize> = HashMap::new();
        for ins in &self.code {
            if let Instr::Output { r, out, idx } = *ins {
                let v = value_of[r as usize];
                match entry_at.get(&(out, idx)) {
                    Some(&k) => outputs[k].2 = v,
                    None => {
                        entry_at.insert((out, idx), outputs.len());
                        outputs.push((out, idx, v));
                    }
                }
                continue;
            }
            let id = values.len() as u32;
            let v = ins.renamed(|q| value_of[q as usize], id);
            let id = *index.entry(key(&v.renamed(|q| q, 0))).or_insert_with(|| {
                values.push(v);
                id
            });
            let written = ins
                .registers()
                .1
                .expect("every non-output instruction writes");
            value_of[written as usize] = id;
        }
        (values, outputs)
    }
}

/// How many readers each value has (an output write counts as one), zero for the values
/// no output needs.
fn use_counts(values: &[Instr], outputs: &[(u32, u32, u32)]) -> Vec<u32> {
    let mut live = vec![false; values.len()];
    for &(_, _, v) in outputs {
        live[v as usize] = true;
    }
    for v in (0..values.len()).rev() {
        if live[v] {
            for q in reads(&values[v]) {
                live[q as usize] = true;
            }
        }
    }
    let mut uses = vec![0u32; values.len()];
    for v in (0..values.len()).filter(|&v| live[v]) {
        for q in reads(&values[v]) {
            uses[q as usize] += 1;
        }
    }
    for &(_, _, v) in outputs {
        uses[v as usize] += 1;
    }
    uses
}

/// Fuses every product whose only reader is a sum, difference or negation into that
/// reader; the fused products are left without readers (dead).
fn fuse_products(mut values: Vec<Instr>, outputs: &[(u32, u32, u32)]) -> Vec<Instr> {
    let uses = use_counts(&values, outputs);
    for v in 0..values.len() {
        if uses[v] == 0 {
            continue;
        }
        let product = |q: u32| match values[q as usize] {
            Instr::Mul { a, b, .. } if uses[q as usize] == 1 => Some((a, b)),
            _ => None,
        };
        let r = v as u32;
        let fused = match values[v] {
            // `c + a * b` is `a * b + c`: IEEE addition is commutative.
            Instr::Add { a: x, b: y, .. } => match (product(x), product(y)) {
                (Some((a, b)), Some((c, d))) => Some(Instr::Mul2Add { r, a, b, c, d }),
                (Some((a, b)), None) => Some(Instr::MulAdd { r, a, b, c: y }),
                (None, Some((a, b))) => Some(Instr::MulAdd { r, a, b, c: x }),
                (None, None) => None,
            },
            Instr::Sub { a: x, b: y, .. } => match (product(x), product(y)) {
                (Some((a, b)), Some((c, d))) => Some(Instr::Mul2Sub { r, a, b, c, d }),
                (Some((a, b)), None) => Some(Instr::MulSub { r, a, b, c: y }),
                (None, Some((b, c))) => Some(Instr::SubMul { r, a: x, b, c }),
                (None, None) => None,
            },
            Instr::Neg { a: x, .. } => product(x).map(|(a, b)| Instr::NegMul { r, a, b }),
            _ => None,
        };
        if let Some(f) = fused {
            values[v] = f;
        }
    }
    values
}

/// A topological order of the values the outputs need that keeps values of one operation
/// together where the dependencies allow: among the ready values, the next one does the
/// previous one's operation if any does, else it is the earliest ready value. The values
/// computed are the same in any topological order.
fn schedule(values: &[Instr], outputs: &[(u32, u32, u32)]) -> Vec<u32> {
    let uses = use_counts(values, outputs);
    let count = values.len();
    let live = |v: usize| uses[v] > 0;
    let distinct = |v: usize| {
        let mut r: Vec<u32> = reads(&values[v]).collect();
        r.sort_unstable();
        r.dedup();
        r
    };
    let mut users: Vec<Vec<u32>> = vec![Vec::new(); count];
    let mut pending = vec![0usize; count];
    for v in (0..count).filter(|&v| live(v)) {
        for q in distinct(v) {
            users[q as usize].push(v as u32);
            pending[v] += 1;
        }
    }
    let kind = |v: u32| discriminant(&values[v as usize]);
    let mut ready: HashMap<Discriminant<Instr>, BinaryHeap<Reverse<u32>>> = HashMap::new();
    for v in (0..count).filter(|&v| live(v) && pending[v] == 0) {
        ready
            .entry(kind(v as u32))
            .or_default()
            .push(Reverse(v as u32));
    }
    let mut order = Vec::with_capacity(count);
    let mut last = None;
    loop {
        let earliest = ready
            .iter()
            .filter_map(|(k, h)| h.peek().map(|&Reverse(v)| (v, *k)))
            .min_by_key(|&(v, _)| v);
        let Some((_, first_kind)) = earliest else {
            break;
        };
        let same = last.filter(|k| ready.get(k).is_some_and(|h| !h.is_empty()));
        let k = same.unwrap_or(first_kind);
        let Some(Reverse(v)) = ready.get_mut(&k).and_then(|h| h.pop()) else {
            break;
        };
        order.push(v);
        last = Some(k);
        for &u in &users[v as usize] {
            pending[u as usize] -= 1;
            if pending[u as usize] == 0 {
                ready.entry(kind(u)).or_default().push(Reverse(u));
            }
        }
    }
    order
}

/// The instructions of `values` in `order`, each output write right after its value, with
/// registers reused once their value is dead; and the number of registers.
fn allocate(values: &[Instr], order: &[u32], outputs: &[(u32, u32, u32)]) -> (Vec<Instr>, usize) {
    const NO_USE: usize = usize::MAX;
    let count = values.len();
    let mut outs_of: Vec<Vec<(u32, u32)>> = vec![Vec::new(); count];
    for &(o, idx, v) in outputs {
        outs_of[v as usize].push((o, idx));
    }
    // Position in `order` of each value's last reader (`NO_USE` for none).
    let mut last_use = vec![NO_USE; count];
    for (p, &v) in order.iter().enumerate() {
        for q in reads(&values[v as usize]) {
            let u = &mut last_use[q as usize];
            *u = if *u == NO_USE { p } else { (*u).max(p) };
        }
    }
    let mut reg = vec![u32::MAX; count];
    let mut free: Vec<u32> = Vec::new();
    let mut registers = 0u32;
    let mut code = Vec::with_capacity(order.len() + outputs.len());
    for (p, &v) in order.iter().enumerate() {
        let ins = values[v as usize];
        let mut operands: Vec<u32> = reads(&ins).collect();
        operands.sort_unstable();
        operands.dedup();
        // Operands whose last use is this instruction free their registers first: the
        // interpreter reads operands before it writes the result.
        for q in operands {
            if last_use[q as usize] == p {
                free.push(reg[q as usize]);
            }
        }
        let r = free.pop().unwrap_or_else(|| {
            registers += 1;
            registers - 1
        });
        reg[v as usize] = r;
        code.push(ins.renamed(|q| reg[q as usize], r));
        for &(out, idx) in &outs_of[v as usize] {
            code.push(Instr::Output { r, out, idx });
        }
        if last_use[v as usize] == NO_USE {
            free.push(r);
        }
    }
    (code, registers as usize)
}

#[cfg(test)]
mod tests {
    use crate::tape::{Instr, Strided, Tape, OP_NAMES};

    fn op(name: &str) -> i64 {
        OP_NAMES.iter().position(|n| *n == name).unwrap() as i64
    }

    fn tape(code: &[[i64; 4]], consts: &[f64], regs: usize, outputs: usize) -> Tape {
        Tape::new(code, consts, regs, &[3], &[outputs]).unwrap()
    }

    fn eval(t: &Tape, x: &[f64]) -> Vec<f64> {
        let mut out = vec![f64::NAN; t.outputs()[0]];
        t.eval(&[x], &mut [&mut out]);
        out
    }

    #[test]
    fn merges_repeats_drops_dead_code_and_fuses_products() {
        // out0 = x0 * x1 + x2, out1 = x2 - x0 * x1 (the product again: merged, then it has
        // two readers and is not fused), a dead sin, out2 = -(x1 * x2)
        let code = [
            [op("input"), 0, 0, 0],
            [op("input"), 1, 0, 1],
            [op("input"), 2, 0, 2],
            [op("mul"), 3, 0, 1],
            [op("add"), 4, 3, 2],
            [op("output"), 4, 0, 0],
            [op("mul"), 4, 0, 1],
            [op("sub"), 4, 2, 4],
            [op("output"), 4, 0, 1],
            [op("sin"), 5, 0, 0],
            [op("mul"), 5, 1, 2],
            [op("neg"), 5, 5, 0],
            [op("output"), 5, 0, 2],
        ];
        let t = tape(&code, &[0.0; 13], 6, 3);
        let o = t.optimised();
        let ops: Vec<_> = o.code.iter().map(std::mem::discriminant).collect();
        let count = |ins: Instr| {
            ops.iter()
                .filter(|&&d| d == std::mem::discriminant(&ins))
                .count()
        };
        assert_eq!(count(Instr::Mul { r: 0, a: 0, b: 0 }), 1, "{:?}", o.code);
        assert_eq!(count(Instr::Sin { r: 0, a: 0 }), 0);
        assert_eq!(count(Instr::NegMul { r: 0, a: 0, b: 0 }), 1);
        // 3 inputs, the shared product, add, sub, the fused negation, 3 outputs
        assert_eq!(o.len(), 10, "{:?}", o.code);
        assert!(o.registers <= 4);
        let x = [0.3, -1.7, 2.9];
        assert_eq!(eval(&o, &x), eval(&t, &x));
        assert_eq!(
            eval(&o, &x),
            vec![x[0] * x[1] + x[2], x[2] - x[0] * x[1], -(x[1] * x[2])]
        );
    }

    #[test]
    fn keeps_the_last_write_of_an_output_entry() {
        let code = [
            [op("input"), 0, 0, 0],
            [op("output"), 0, 0, 0],
            [op("sq"), 1, 0, 0],
            [op("output"), 1, 0, 0],
            [op("output"), 0, 0, 1],
        ];
        let t = tape(&code, &[0.0; 5], 2, 3);
        let o = t.optimised();
        let x = [1.5, 0.0, 0.0];
        let mut out = [7.0; 3];
        o.eval(&[&x], &mut [&mut out]);
        assert_eq!(out, [2.25, 1.5, 7.0]);
        assert_eq!(o.written(0), [true, true, false]);
    }

    /// Random programs over every raw operation, with registers reused at random:
    /// the optimised tape gives the same values bit for bit (NaN where the original
    /// gives NaN), one point at a time and many at once.
    #[test]
    fn random_tapes_keep_their_values() {
        let mut state = 12345u64;
        let mut next = |n: usize| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 33) as usize) % n
        };
        let same = |a: f64, b: f64| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
        for _ in 0..200 {
            let regs = 2 + next(6);
            let mut code = Vec::new();
            let mut consts = Vec::new();
            for r in 0..regs {
                code.push([op("input"), r as i64, 0, next(3) as i64]);
                consts.push(0.0);
            }
            for _ in 0..40 {
                let k = 2 + next(OP_NAMES.len() - 2);
                let (name, r) = (OP_NAMES[k], next(regs) as i64);
                let (a, b) = (next(regs) as i64, next(regs) as i64);
                let ins = match name {
                    "output" => [op("output"), r, 0, next(4) as i64],
                    "const" => [op("const"), r, 0, 0],
                    _ => [k as i64, r, a, b],
                };
                code.push(ins);
                consts.push([0.0, 1.0, -2.5, 0.5][next(4)]);
                // products and their sums often: the fused forms
                if next(3) == 0 {
                    code.push([op("mul"), r, a, b]);
                    code.push([op(["add", "sub", "neg"][next(3)]), next(regs) as i64, r, a]);
                    consts.extend([0.0, 0.0]);
                }
            }
            let t = tape(&code, &consts, regs, 4);
            let o = t.optimised();
            assert!(o.len() <= t.len() + 1);
            assert_eq!(o.written(0), t.written(0));
            let points = 37;
            let data: Vec<f64> = (0..3 * points)
                .map(|_| 0.25 * next(17) as f64 - 2.0)
                .collect();
            for p in 0..points {
                let x = &data[3 * p..3 * p + 3];
                let (want, got) = (eval(&t, x), eval(&o, x));
                assert!(
                    want.iter().zip(&got).all(|(&a, &b)| same(a, b)),
                    "{want:?} {got:?} {:?}",
                    t.code
                );
            }
            let arg = Strided {
                data: &data,
                offset: 0,
                stride: 3,
            };
            let many = |t: &Tape| {
                let mut out = vec![f64::NAN; 4 * points];
                t.eval_many(points, &[arg], &mut [&mut out]);
                out
            };
            let (want, got) = (many(&t), many(&o));
            assert!(want.iter().zip(&got).all(|(&a, &b)| same(a, b)));
        }
    }
}
