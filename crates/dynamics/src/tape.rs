//! Expression tapes: straight-line programs over a register file, run by a small
//! interpreter.
//!
//! A tape is the instruction list of a symbolic expression graph (for user models, a CasADi
//! SX function and its derivative functions): each instruction reads one or two registers
//! and writes one, registers are reused once their value is dead. A tape has numbered
//! arguments (input vectors) and outputs (dense vectors); `input` copies an argument entry
//! into a register, `output` copies a register into an output entry.
//!
//! Raw instructions are `[op, r, a, b]` (an index into [`OP_NAMES`], then the operands)
//! plus one constant each:
//!
//! | op | meaning |
//! |---|---|
//! | `input` | `w[r] = args[a][b]` |
//! | `output` | `outs[a][b] = w[r]` |
//! | `const` | `w[r] = constant` |
//! | unary (`sin`, `sq`, ...) | `w[r] = op(w[a])` |
//! | binary (`add`, `pow`, ...) | `w[r] = op(w[a], w[b])` |
//!
//! [`Tape::new`] checks every index, so evaluating a tape never reads or writes out of range.

use std::cell::RefCell;
use std::fmt;

pub mod kernel;
mod optimise;

/// Bad tape data: the message names the instruction and what was wrong.
#[derive(Debug, Clone, PartialEq)]
pub struct TapeError(pub String);

impl fmt::Display for TapeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for TapeError {}

/// Declares the operations once: the instruction enum, the name list, the decoder and the
/// interpreter loop.
macro_rules! operations {
    (unary: [$($un:ident $uname:literal |$ua:ident| $ue:expr;)*]
     binary: [$($bn:ident $bname:literal |$ba:ident, $bb:ident| $be:expr;)*]
     fused2: [$($f2:ident |$f2a:ident, $f2b:ident| $f2e:expr;)*]
     fused3: [$($f3:ident |$f3a:ident, $f3b:ident, $f3c:ident| $f3e:expr;)*]
     fused4: [$($f4:ident |$f4a:ident, $f4b:ident, $f4c:ident, $f4d:ident| $f4e:expr;)*]) => {
        /// One decoded instruction; registers and indices are checked by [`Tape::new`].
        /// The fused operations (two or more raw operations in one instruction, with the
        /// same roundings) come only from [`Tape::optimised`].
        #[derive(Debug, Clone, Copy, PartialEq)]
        enum Instr {
            Input { r: u32, arg: u32, idx: u32 },
            Output { r: u32, out: u32, idx: u32 },
            Const { r: u32, value: f64 },
            $($un { r: u32, a: u32 },)*
            $($bn { r: u32, a: u32, b: u32 },)*
            $($f2 { r: u32, a: u32, b: u32 },)*
            $($f3 { r: u32, a: u32, b: u32, c: u32 },)*
            $($f4 { r: u32, a: u32, b: u32, c: u32, d: u32 },)*
        }

        /// The operation names, in the order of their codes in raw instructions.
        pub const OP_NAMES: &[&str] = &["input", "output", "const", $($uname,)* $($bname,)*];

        /// The operations that read two registers.
        const BINARY: &[&str] = &[$($bname,)*];

        impl Instr {
            /// Decodes a raw instruction whose operands are already range-checked as `u32`.
            fn decode(op: &str, r: u32, a: u32, b: u32, constant: f64) -> Option<Instr> {
                Some(match op {
                    "input" => Instr::Input { r, arg: a, idx: b },
                    "output" => Instr::Output { r, out: a, idx: b },
                    "const" => Instr::Const { r, value: constant },
                    $($uname => Instr::$un { r, a },)*
                    $($bname => Instr::$bn { r, a, b },)*
                    _ => return None,
                })
            }

            /// The registers the instruction reads and the one it writes.
            fn registers(&self) -> ([Option<u32>; 4], Option<u32>) {
                match *self {
                    Instr::Input { r, .. } | Instr::Const { r, .. } => ([None; 4], Some(r)),
                    Instr::Output { r, .. } => ([Some(r), None, None, None], None),
                    $(Instr::$un { r, a } => ([Some(a), None, None, None], Some(r)),)*
                    $(Instr::$bn { r, a, b } => ([Some(a), Some(b), None, None], Some(r)),)*
                    $(Instr::$f2 { r, a, b } => ([Some(a), Some(b), None, None], Some(r)),)*
                    $(Instr::$f3 { r, a, b, c } => ([Some(a), Some(b), Some(c), None], Some(r)),)*
                    $(Instr::$f4 { r, a, b, c, d } => ([Some(a), Some(b), Some(c), Some(d)], Some(r)),)*
                }
            }

            /// The instruction's arithmetic as Rust source over named operands (`None` for
            /// inputs, outputs and constants): the expression and the names, in the order of
            /// the registers it reads.
            fn expression(&self) -> Option<(&'static str, &'static [&'static str])> {
                Some(match self {
                    Instr::Input { .. } | Instr::Output { .. } | Instr::Const { .. } => {
                        return None
                    }
                    $(Instr::$un { .. } => (stringify!($ue), &[stringify!($ua)]),)*
                    $(Instr::$bn { .. } => (stringify!($be), &[stringify!($ba), stringify!($bb)]),)*
                    $(Instr::$f2 { .. } => (stringify!($f2e), &[stringify!($f2a), stringify!($f2b)]),)*
                    $(Instr::$f3 { .. } => (
                        stringify!($f3e),
                        &[stringify!($f3a), stringify!($f3b), stringify!($f3c)],
                    ),)*
                    $(Instr::$f4 { .. } => (
                        stringify!($f4e),
                        &[stringify!($f4a), stringify!($f4b), stringify!($f4c), stringify!($f4d)],
                    ),)*
                })
            }

            /// The instruction with every register it reads mapped by `read` and the one it
            /// writes (if any) replaced by `write`.
            fn renamed(self, mut read: impl FnMut(u32) -> u32, write: u32) -> Instr {
                let mut rd = |q: &mut u32| *q = read(*q);
                let mut ins = self;
                match &mut ins {
                    Instr::Input { r, .. } | Instr::Const { r, .. } => *r = write,
                    Instr::Output { r, .. } => rd(r),
                    $(Instr::$un { r, a } => { rd(a); *r = write; })*
                    $(Instr::$bn { r, a, b } => { rd(a); rd(b); *r = write; })*
                    $(Instr::$f2 { r, a, b } => { rd(a); rd(b); *r = write; })*
                    $(Instr::$f3 { r, a, b, c } => { rd(a); rd(b); rd(c); *r = write; })*
                    $(Instr::$f4 { r, a, b, c, d } => { rd(a); rd(b); rd(c); rd(d); *r = write; })*
                }
                ins
            }
        }

        /// Runs `code` on the register file `w`.
        #[inline]
        fn run(code: &[Instr], w: &mut [f64], args: &[&[f64]], outs: &mut [&mut [f64]]) {
            for ins in code {
                match *ins {
                    Instr::Input { r, arg, idx } => w[r as usize] = args[arg as usize][idx as usize],
                    Instr::Output { r, out, idx } => outs[out as usize][idx as usize] = w[r as usize],
                    Instr::Const { r, value } => w[r as usize] = value,
                    $(Instr::$un { r, a } => {
                        let $ua = w[a as usize];
                        w[r as usize] = $ue;
                    })*
                    $(Instr::$bn { r, a, b } => {
                        let ($ba, $bb) = (w[a as usize], w[b as usize]);
                        w[r as usize] = $be;
                    })*
                    $(Instr::$f2 { r, a, b } => {
                        let ($f2a, $f2b) = (w[a as usize], w[b as usize]);
                        w[r as usize] = $f2e;
                    })*
                    $(Instr::$f3 { r, a, b, c } => {
                        let ($f3a, $f3b, $f3c) = (w[a as usize], w[b as usize], w[c as usize]);
                        w[r as usize] = $f3e;
                    })*
                    $(Instr::$f4 { r, a, b, c, d } => {
                        let ($f4a, $f4b, $f4c, $f4d) =
                            (w[a as usize], w[b as usize], w[c as usize], w[d as usize]);
                        w[r as usize] = $f4e;
                    })*
                }
            }
        }

        /// Runs `code` on `L` points at once (register `r` of lane `l` is `w[r][l]`),
        /// lane `l` reading and writing point `points[l]`.
        #[inline]
        fn run_lanes<const L: usize>(
            code: &[Instr],
            w: &mut [[f64; L]],
            args: &[Strided<'_>],
            outs: &mut [&mut [f64]],
            out_sizes: &[usize],
            points: [usize; L],
        ) {
            for ins in code {
                match *ins {
                    Instr::Input { r, arg, idx } => {
                        let a = &args[arg as usize];
                        w[r as usize] = std::array::from_fn(|l| {
                            a.data[a.offset + points[l] * a.stride + idx as usize]
                        });
                    }
                    Instr::Output { r, out, idx } => {
                        let (o, size) = (&mut outs[out as usize], out_sizes[out as usize]);
                        for l in 0..L {
                            o[points[l] * size + idx as usize] = w[r as usize][l];
                        }
                    }
                    Instr::Const { r, value } => w[r as usize] = [value; L],
                    $(Instr::$un { r, a } => {
                        let v = w[a as usize];
                        w[r as usize] = std::array::from_fn(|l| {
                            let $ua = v[l];
                            $ue
                        });
                    })*
                    $(Instr::$bn { r, a, b } => {
                        let (va, vb) = (w[a as usize], w[b as usize]);
                        w[r as usize] = std::array::from_fn(|l| {
                            let ($ba, $bb) = (va[l], vb[l]);
                            $be
                        });
                    })*
                    $(Instr::$f2 { r, a, b } => {
                        let (va, vb) = (w[a as usize], w[b as usize]);
                        w[r as usize] = std::array::from_fn(|l| {
                            let ($f2a, $f2b) = (va[l], vb[l]);
                            $f2e
                        });
                    })*
                    $(Instr::$f3 { r, a, b, c } => {
                        let (va, vb, vc) = (w[a as usize], w[b as usize], w[c as usize]);
                        w[r as usize] = std::array::from_fn(|l| {
                            let ($f3a, $f3b, $f3c) = (va[l], vb[l], vc[l]);
                            $f3e
                        });
                    })*
                    $(Instr::$f4 { r, a, b, c, d } => {
                        let (va, vb, vc, vd) =
                            (w[a as usize], w[b as usize], w[c as usize], w[d as usize]);
                        w[r as usize] = std::array::from_fn(|l| {
                            let ($f4a, $f4b, $f4c, $f4d) = (va[l], vb[l], vc[l], vd[l]);
                            $f4e
                        });
                    })*
                }
            }
        }
    };
}

/// Points evaluated together by [`Tape::eval_many`]: one instruction dispatch serves them
/// all, and the arithmetic of the lanes vectorises. The ballbot's optimised Hessian tape
/// (2384 instructions) at 201 points: 0.77 µs a point at 8 lanes, 0.78 at 16, 0.70 at 32;
/// its Jacobian tape 0.42, 0.34, 0.30 µs.
pub const LANES: usize = 32;

/// The narrower groups for the last points of [`Tape::eval_many`] (fewer repeated points).
const TAIL_LANES: [usize; 2] = [8, 16];

/// One argument of [`Tape::eval_many`] for every point: point `p`'s vector starts at
/// `data[offset + p * stride]` (`stride = 0`: the same vector for every point).
#[derive(Debug, Clone, Copy)]
pub struct Strided<'a> {
    /// The values.
    pub data: &'a [f64],
    /// Start of point 0's vector.
    pub offset: usize,
    /// Distance between consecutive points' vectors.
    pub stride: usize,
}

impl<'a> Strided<'a> {
    /// The `x` and `u` parts of the points of `zs`, rows `z = (x, u)` of `nz` values of
    /// which the first `nx` are `x`.
    pub fn state_and_input(zs: &'a [f64], nx: usize, nz: usize) -> [Strided<'a>; 2] {
        [
            Strided {
                data: zs,
                offset: 0,
                stride: nz,
            },
            Strided {
                data: zs,
                offset: nx,
                stride: nz,
            },
        ]
    }
}

/// 1 for true, 0 for false (the comparisons' results).
pub(crate) fn truth(v: bool) -> f64 {
    if v {
        1.0
    } else {
        0.0
    }
}

operations! {
    unary: [
        Assign "assign" |x| x;
        Neg "neg" |x| -x;
        Exp "exp" |x| x.exp();
        Log "log" |x| x.ln();
        Sqrt "sqrt" |x| x.sqrt();
        Sq "sq" |x| x * x;
        Twice "twice" |x| 2.0 * x;
        Sin "sin" |x| x.sin();
        Cos "cos" |x| x.cos();
        Tan "tan" |x| x.tan();
        Asin "asin" |x| x.asin();
        Acos "acos" |x| x.acos();
        Atan "atan" |x| x.atan();
        Not "not" |x| truth(x == 0.0);
        Floor "floor" |x| x.floor();
        Ceil "ceil" |x| x.ceil();
        Fabs "fabs" |x| x.abs();
        Sign "sign" |x| if x > 0.0 { 1.0 } else if x < 0.0 { -1.0 } else { x * 0.0 };
        Inv "inv" |x| 1.0 / x;
        Sinh "sinh" |x| x.sinh();
        Cosh "cosh" |x| x.cosh();
        Tanh "tanh" |x| x.tanh();
        Asinh "asinh" |x| x.asinh();
        Acosh "acosh" |x| x.acosh();
        Atanh "atanh" |x| x.atanh();
        Log1p "log1p" |x| x.ln_1p();
        Expm1 "expm1" |x| x.exp_m1();
    ]
    binary: [
        Add "add" |x, y| x + y;
        Sub "sub" |x, y| x - y;
        Mul "mul" |x, y| x * y;
        Div "div" |x, y| x / y;
        Pow "pow" |x, y| x.powf(y);
        ConstPow "constpow" |x, y| x.powf(y);
        Lt "lt" |x, y| truth(x < y);
        Le "le" |x, y| truth(x <= y);
        Eq "eq" |x, y| truth(x == y);
        Ne "ne" |x, y| truth(x != y);
        And "and" |x, y| truth(x != 0.0 && y != 0.0);
        Or "or" |x, y| truth(x != 0.0 || y != 0.0);
        Fmod "fmod" |x, y| x % y;
        Copysign "copysign" |x, y| x.copysign(y);
        IfElseZero "if_else_zero" |x, y| if x != 0.0 { y } else { 0.0 };
        Fmin "fmin" |x, y| x.min(y);
        Fmax "fmax" |x, y| x.max(y);
        Atan2 "atan2" |x, y| x.atan2(y);
        Hypot "hypot" |x, y| x.hypot(y);
    ]
    fused2: [
        NegMul |x, y| -(x * y);
    ]
    fused3: [
        MulAdd |x, y, z| x * y + z;
        MulSub |x, y, z| x * y - z;
        SubMul |x, y, z| x - y * z;
    ]
    fused4: [
        Mul2Add |x, y, z, t| x * y + z * t;
        Mul2Sub |x, y, z, t| x * y - z * t;
    ]
}

thread_local! {
    /// The register file, shared by every tape evaluated on this thread (grown on demand,
    /// so evaluations allocate nothing once it is large enough).
    static REGISTERS: RefCell<Vec<f64>> = const { RefCell::new(Vec::new()) };
    /// The register file of [`Tape::eval_many`], `LANES` values per register (read with
    /// `TAIL_LANES` values per register for the last points).
    static LANE_REGISTERS: RefCell<Vec<f64>> = const { RefCell::new(Vec::new()) };
}

/// A checked tape with its argument and output sizes.
#[derive(Debug, Clone, PartialEq)]
pub struct Tape {
    code: Vec<Instr>,
    registers: usize,
    inputs: Vec<usize>,
    outputs: Vec<usize>,
}

fn operand(k: usize, what: &str, v: i64, limit: usize) -> Result<u32, TapeError> {
    if v < 0 || v as u64 >= limit as u64 {
        return Err(TapeError(format!(
            "instruction {k}: {what} {v} out of range 0..{limit}"
        )));
    }
    Ok(v as u32)
}

impl Tape {
    /// A tape from raw instructions `[op, r, a, b]` (see the module documentation) and one
    /// constant per instruction, `registers` registers, argument sizes `inputs` and output
    /// sizes `outputs`. Every register read must have been written before.
    pub fn new(
        raw: &[[i64; 4]],
        constants: &[f64],
        registers: usize,
        inputs: &[usize],
        outputs: &[usize],
    ) -> Result<Tape, TapeError> {
        if constants.len() != raw.len() {
            return Err(TapeError(format!(
                "constants: expected one per instruction ({}), got {}",
                raw.len(),
                constants.len()
            )));
        }
        if registers > u32::MAX as usize {
            return Err(TapeError(format!("registers: {registers} is too many")));
        }
        let mut written = vec![false; registers];
        let mut code = Vec::with_capacity(raw.len());
        for (k, (&[op, r, a, b], &constant)) in raw.iter().zip(constants).enumerate() {
            let name = usize::try_from(op)
                .ok()
                .and_then(|i| OP_NAMES.get(i))
                .ok_or_else(|| {
                    TapeError(format!(
                        "instruction {k}: unknown operation code {op} (0..{})",
                        OP_NAMES.len()
                    ))
                })?;
            let r = operand(k, "register", r, registers)?;
            let (a, b) = match *name {
                "input" => {
                    let arg = operand(k, "argument", a, inputs.len())?;
                    (arg, operand(k, "argument entry", b, inputs[arg as usize])?)
                }
                "output" => {
                    let out = operand(k, "output", a, outputs.len())?;
                    (out, operand(k, "output entry", b, outputs[out as usize])?)
                }
                "const" => (0, 0),
                _ => {
                    let a = operand(k, "register", a, registers)?;
                    let binary = BINARY.contains(name);
                    (
                        a,
                        if binary {
                            operand(k, "register", b, registers)?
                        } else {
                            0
                        },
                    )
                }
            };
            let ins = Instr::decode(name, r, a, b, constant)
                .ok_or_else(|| TapeError(format!("instruction {k}: unknown operation {name}")))?;
            let (reads, write) = ins.registers();
            if let Some(reg) = reads.into_iter().flatten().find(|&q| !written[q as usize]) {
                return Err(TapeError(format!(
                    "instruction {k}: register {reg} is read before it is written"
                )));
            }
            if let Some(w) = write {
                written[w as usize] = true;
            }
            code.push(ins);
        }
        Ok(Tape {
            code,
            registers,
            inputs: inputs.to_vec(),
            outputs: outputs.to_vec(),
        })
    }

    /// Argument sizes.
    pub fn inputs(&self) -> &[usize] {
        &self.inputs
    }

    /// Output sizes.
    pub fn outputs(&self) -> &[usize] {
        &self.outputs
    }

    /// Number of instructions.
    pub fn len(&self) -> usize {
        self.code.len()
    }

    /// Whether the tape has no instructions.
    pub fn is_empty(&self) -> bool {
        self.code.is_empty()
    }

    /// Which entries of output `out` the tape writes.
    pub fn written(&self, out: usize) -> Vec<bool> {
        let mut w = vec![false; self.outputs.get(out).copied().unwrap_or(0)];
        for ins in &self.code {
            if let Instr::Output { out: o, idx, .. } = *ins {
                if o as usize == out {
                    w[idx as usize] = true;
                }
            }
        }
        w
    }

    /// Runs the tape. `args[i]` must have length `inputs()[i]` and `outs[j]` length
    /// `outputs()[j]`; entries of an output the tape does not write are left as they are.
    pub fn eval(&self, args: &[&[f64]], outs: &mut [&mut [f64]]) {
        debug_assert!(args.iter().map(|a| a.len()).eq(self.inputs.iter().copied()));
        debug_assert!(outs
            .iter()
            .map(|o| o.len())
            .eq(self.outputs.iter().copied()));
        REGISTERS.with_borrow_mut(|w| {
            if w.len() < self.registers {
                w.resize(self.registers, 0.0);
            }
            run(&self.code, w, args, outs);
        });
    }

    /// Runs the tape at `count` points: argument `i` of point `p` is read from `args[i]`
    /// (see [`Strided`]), output `j` of point `p` is written to
    /// `outs[j][p * outputs()[j]..(p + 1) * outputs()[j]]`.
    ///
    /// # Panics
    /// If an argument or output slice is too short for `count` points.
    pub fn eval_many(&self, count: usize, args: &[Strided<'_>], outs: &mut [&mut [f64]]) {
        if count == 0 {
            return;
        }
        check_many(&self.inputs, &self.outputs, count, args, outs);
        LANE_REGISTERS.with_borrow_mut(|w| {
            if w.len() < self.registers * LANES {
                w.resize(self.registers * LANES, 0.0);
            }
            let wide = count - count % LANES;
            let (regs, _) = w.as_chunks_mut::<LANES>();
            for p0 in (0..wide).step_by(LANES) {
                let points = std::array::from_fn(|l| p0 + l);
                run_lanes(&self.code, regs, args, outs, &self.outputs, points);
            }
            // The last points run as one group of the fewest lanes that holds them (a group
            // costs about its dispatch at these widths); lanes past the last point repeat it
            // (and rewrite its identical outputs).
            let rest = count - wide;
            let last = |l: usize| (wide + l).min(count - 1);
            if rest > TAIL_LANES[1] {
                let (regs, _) = w.as_chunks_mut::<LANES>();
                let points = std::array::from_fn(last);
                run_lanes(&self.code, regs, args, outs, &self.outputs, points);
            } else if rest > TAIL_LANES[0] {
                let (regs, _) = w.as_chunks_mut::<{ TAIL_LANES[1] }>();
                let points = std::array::from_fn(last);
                run_lanes(&self.code, regs, args, outs, &self.outputs, points);
            } else if rest > 0 {
                let (regs, _) = w.as_chunks_mut::<{ TAIL_LANES[0] }>();
                let points = std::array::from_fn(last);
                run_lanes(&self.code, regs, args, outs, &self.outputs, points);
            }
        });
    }
}

/// The argument checks of an evaluation at `count` points (`eval_many`): one argument per
/// entry of `inputs` and one output per entry of `outputs`, each long enough.
///
/// # Panics
/// If a count differs or a slice is too short for `count > 0` points.
fn check_many(
    inputs: &[usize],
    outputs: &[usize],
    count: usize,
    args: &[Strided<'_>],
    outs: &[&mut [f64]],
) {
    assert_eq!(args.len(), inputs.len(), "eval_many: argument count");
    assert_eq!(outs.len(), outputs.len(), "eval_many: output count");
    for (i, (a, &n)) in args.iter().zip(inputs).enumerate() {
        assert!(
            a.offset + (count - 1) * a.stride + n <= a.data.len(),
            "eval_many: argument {i} is too short for {count} points"
        );
    }
    for (j, (o, &n)) in outs.iter().zip(outputs).enumerate() {
        assert!(
            count * n <= o.len(),
            "eval_many: output {j} is too short for {count} points"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::{Strided, Tape, OP_NAMES};

    fn op(name: &str) -> i64 {
        OP_NAMES.iter().position(|n| *n == name).unwrap() as i64
    }

    /// `out0 = [sin(x0) * x1 + 2]`.
    fn sample() -> (Vec<[i64; 4]>, Vec<f64>) {
        let code = vec![
            [op("input"), 0, 0, 0],
            [op("input"), 1, 0, 1],
            [op("sin"), 0, 0, 0],
            [op("mul"), 0, 0, 1],
            [op("const"), 1, 0, 0],
            [op("add"), 0, 0, 1],
            [op("output"), 0, 0, 0],
        ];
        let consts = vec![0.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0];
        (code, consts)
    }

    #[test]
    fn evaluates_a_small_program() {
        let (code, consts) = sample();
        let tape = Tape::new(&code, &consts, 2, &[2], &[1]).unwrap();
        let mut out = [0.0];
        tape.eval(&[&[0.3, -1.5]], &mut [&mut out]);
        assert_eq!(out[0], 0.3f64.sin() * -1.5 + 2.0);
        assert_eq!(tape.written(0), vec![true]);
    }

    #[test]
    fn many_points_equal_single_evaluations() {
        let (code, consts) = sample();
        let tape = Tape::new(&code, &consts, 2, &[2], &[1]).unwrap();
        // every way the last points are grouped: 8, 16 or 32 lanes, after full groups or not
        for count in [1, 3, 7, 13, 16, 21, 29, 32, 37, 45, 64, 75] {
            // points (x0, x1) interleaved with a padding entry: stride 3, offset 1
            let data: Vec<f64> = (0..3 * count).map(|i| 0.1 * i as f64 - 0.8).collect();
            let mut many = vec![f64::NAN; count];
            let arg = Strided {
                data: &data,
                offset: 1,
                stride: 3,
            };
            tape.eval_many(count, &[arg], &mut [&mut many]);
            for (p, got) in many.iter().enumerate() {
                let mut one = [0.0];
                tape.eval(&[&data[1 + 3 * p..3 + 3 * p]], &mut [&mut one]);
                assert_eq!(*got, one[0], "{count} points, point {p}");
            }
        }
    }

    #[test]
    fn rejects_bad_indices() {
        let (code, consts) = sample();
        let err = |code: &[[i64; 4]], regs, inputs: &[usize], outputs: &[usize]| {
            Tape::new(code, &consts, regs, inputs, outputs)
                .unwrap_err()
                .to_string()
        };
        assert!(err(&code, 1, &[2], &[1]).contains("register 1 out of range"));
        assert!(err(&code, 2, &[1], &[1]).contains("argument entry 1 out of range"));
        assert!(err(&code, 2, &[2], &[0]).contains("output entry 0 out of range"));
        let mut bad = code.clone();
        bad[2][0] = 999;
        assert!(err(&bad, 2, &[2], &[1]).contains("unknown operation code 999"));
        let mut bad = code.clone();
        bad[3] = [op("mul"), 0, 0, 1];
        bad.swap(1, 3);
        assert!(err(&bad, 2, &[2], &[1]).contains("read before it is written"));
        assert!(Tape::new(&code, &consts[1..], 2, &[2], &[1])
            .unwrap_err()
            .to_string()
            .contains("constants"));
    }
}
