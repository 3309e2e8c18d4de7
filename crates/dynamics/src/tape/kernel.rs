//! Tapes compiled to Rust. [`Tape::kernel_source`] writes a tape's instructions as one
//! straight-line Rust function over lanes of points (a kernel); the kernels of the
//! built-in models' tapes are checked in beside this file (a test regenerates them and
//! compares). [`Compiled::of`] finds the kernel of a tape's shape (its instructions, but
//! not the values of its constants, which the kernel reads from a table), so a model whose
//! parameters trace to the same shape runs it too; any other tape stays interpreted.
//!
//! A kernel does each instruction's arithmetic as the interpreter does, so its values are
//! the interpreter's, bit for bit. It runs faster because the values live in machine
//! registers and the stack instead of the interpreter's register file, with no dispatch.

use super::{check_many, Instr, Strided, Tape};
use std::cell::RefCell;
use std::fmt::Write;

#[rustfmt::skip]
mod ballbot_hessian;
#[rustfmt::skip]
mod ballbot_jacobian;
#[rustfmt::skip]
mod quadrotor_hessian;

/// Every built-in kernel, by the shape of the tape it runs.
const KERNELS: &[(u64, KernelFn)] = &[
    (ballbot_hessian::SHAPE, ballbot_hessian::run::<KERNEL_LANES>),
    (
        ballbot_jacobian::SHAPE,
        ballbot_jacobian::run::<KERNEL_LANES>,
    ),
    (
        quadrotor_hessian::SHAPE,
        quadrotor_hessian::run::<KERNEL_LANES>,
    ),
];

/// Points a kernel evaluates at once: two make one SSE2 vector of each value. The
/// ballbot's Hessian kernel at 201 points: 70 µs at 2 lanes, 192 µs at 4 (where much of
/// the code came out scalar, with many spills); the interpreter 140 µs.
pub const KERNEL_LANES: usize = 2;

/// A kernel: the tape's constants in order, its argument entries (all arguments'
/// entries, in order) and the output entries it writes (in the order of
/// [`Tape::written_entries`]), each entry for [`KERNEL_LANES`] points.
pub(crate) type KernelFn = fn(&[f64], &[Lanes], &mut [Lanes]);

/// One entry at [`KERNEL_LANES`] points.
type Lanes = [f64; KERNEL_LANES];

/// FNV-1a, 64 bits.
fn fnv1a(bytes: &[u8], mut hash: u64) -> u64 {
    for &b in bytes {
        hash ^= u64::from(b);
        hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
    }
    hash
}

impl Tape {
    /// A hash of the tape's shape: its instructions with their registers and entries, the
    /// argument and output sizes, but not the values of its constants.
    pub fn shape(&self) -> u64 {
        let mut hash = 0xcbf2_9ce4_8422_2325;
        let sizes = format!("{:?} {:?} {};", self.inputs, self.outputs, self.code.len());
        hash = fnv1a(sizes.as_bytes(), hash);
        for ins in &self.code {
            let ins = match *ins {
                Instr::Const { r, .. } => Instr::Const { r, value: 0.0 },
                other => other,
            };
            hash = fnv1a(format!("{ins:?};").as_bytes(), hash);
        }
        hash
    }

    /// The values of the tape's constants, in the order of their instructions.
    fn constants(&self) -> Vec<f64> {
        self.code
            .iter()
            .filter_map(|ins| match *ins {
                Instr::Const { value, .. } => Some(value),
                _ => None,
            })
            .collect()
    }

    /// The output entries the tape writes, `(output, entry)`, in the order of their first
    /// write.
    fn written_entries(&self) -> Vec<(u32, u32)> {
        let mut entries = Vec::new();
        for ins in &self.code {
            if let Instr::Output { out, idx, .. } = *ins {
                if !entries.contains(&(out, idx)) {
                    entries.push((out, idx));
                }
            }
        }
        entries
    }

    /// The tape as the Rust source of a kernel module (see the module documentation);
    /// `about` says which tape it is, in the module's first line.
    pub fn kernel_source(&self, about: &str) -> String {
        let written = self.written_entries();
        let arg_start: Vec<usize> = self
            .inputs
            .iter()
            .scan(0, |at, &n| {
                let start = *at;
                *at += n;
                Some(start)
            })
            .collect();
        let mut body = String::new();
        let mut constants = 0;
        for ins in &self.code {
            let line = match *ins {
                Instr::Input { r, arg, idx } => {
                    format!(
                        "let r{r} = input[{}];",
                        arg_start[arg as usize] + idx as usize
                    )
                }
                Instr::Output { r, out, idx } => {
                    let at = written.iter().position(|&e| e == (out, idx)).unwrap();
                    format!("output[{at}] = r{r};")
                }
                Instr::Const { r, .. } => {
                    constants += 1;
                    format!("let r{r} = [c[{}]; L];", constants - 1)
                }
                other => {
                    let (expr, names) = other.expression().expect("arithmetic");
                    let reads = other.registers().0;
                    let operands: Vec<String> =
                        reads.iter().flatten().map(|q| format!("r{q}[l]")).collect();
                    let r = other.registers().1.expect("arithmetic writes");
                    format!(
                        "let r{r}: [f64; L] = std::array::from_fn(|l| {{ let ({},) = ({},); {expr} }});",
                        names.join(", "),
                        operands.join(", ")
                    )
                }
            };
            body.push_str("    ");
            body.push_str(&line);
            body.push('\n');
        }
        let mut src = String::new();
        let inputs: usize = self.inputs.iter().sum();
        let _ = writeln!(
            src,
            "//! Kernel of {about} (generated by `Tape::kernel_source`; do not edit)."
        );
        src.push('\n');
        if body.contains("truth(") {
            src.push_str("use crate::tape::truth;\n\n");
        }
        let _ = writeln!(src, "/// The shape of the tape ([`crate::Tape::shape`]).");
        let _ = writeln!(src, "pub(crate) const SHAPE: u64 = {:#018x};", self.shape());
        src.push('\n');
        src.push_str("/// The tape at `L` points: constants `c`, argument entries `input`, written entries `output`.\n");
        src.push_str("#[allow(clippy::all, unused_parens)]\n");
        src.push_str(
            "pub(crate) fn run<const L: usize>(c: &[f64], input: &[[f64; L]], output: &mut [[f64; L]]) {\n",
        );
        let _ = writeln!(
            src,
            "    let (c, input, output) = (&c[..{constants}], &input[..{inputs}], &mut output[..{}]);",
            written.len()
        );
        src.push_str(&body);
        src.push_str("}\n");
        src
    }
}

thread_local! {
    /// One group's argument and written entries in [`Compiled::eval_many`] (grown on
    /// demand, so evaluations allocate nothing once they are large enough).
    static BUFFERS: RefCell<(Vec<Lanes>, Vec<Lanes>)> =
        const { RefCell::new((Vec::new(), Vec::new())) };
}

/// A tape run by its kernel.
#[derive(Debug, Clone)]
pub struct Compiled {
    run: KernelFn,
    constants: Vec<f64>,
    inputs: Vec<usize>,
    outputs: Vec<usize>,
    written: Vec<(u32, u32)>,
}

impl Compiled {
    /// `tape` run by the built-in kernel of its shape, if there is one.
    pub fn of(tape: &Tape) -> Option<Compiled> {
        let shape = tape.shape();
        let &(_, run) = KERNELS.iter().find(|(s, _)| *s == shape)?;
        Some(Compiled {
            run,
            constants: tape.constants(),
            inputs: tape.inputs.clone(),
            outputs: tape.outputs.clone(),
            written: tape.written_entries(),
        })
    }

    /// As [`Tape::eval_many`], with the same values bit for bit.
    ///
    /// # Panics
    /// If an argument or output slice is too short for `count` points.
    pub fn eval_many(&self, count: usize, args: &[Strided<'_>], outs: &mut [&mut [f64]]) {
        if count == 0 {
            return;
        }
        check_many(&self.inputs, &self.outputs, count, args, outs);
        const L: usize = KERNEL_LANES;
        BUFFERS.with_borrow_mut(|(input, output)| {
            input.resize(self.inputs.iter().sum(), [0.0; L]);
            output.resize(self.written.len(), [0.0; L]);
            self.run_groups(count, args, outs, input, output);
        });
    }

    /// [`Compiled::eval_many`] after its checks, with buffers for one group's argument and
    /// written entries.
    fn run_groups(
        &self,
        count: usize,
        args: &[Strided<'_>],
        outs: &mut [&mut [f64]],
        input: &mut [Lanes],
        output: &mut [Lanes],
    ) {
        const L: usize = KERNEL_LANES;
        for p0 in (0..count).step_by(L) {
            // Lanes past the last point repeat it (and rewrite its identical outputs).
            let points: [usize; L] = std::array::from_fn(|l| (p0 + l).min(count - 1));
            let mut at = 0;
            for (a, &n) in args.iter().zip(&self.inputs) {
                for idx in 0..n {
                    input[at] =
                        std::array::from_fn(|l| a.data[a.offset + points[l] * a.stride + idx]);
                    at += 1;
                }
            }
            (self.run)(&self.constants, input, output);
            for (&(out, idx), v) in self.written.iter().zip(output.iter()) {
                let (o, size) = (&mut outs[out as usize], self.outputs[out as usize]);
                for l in 0..L {
                    o[points[l] * size + idx as usize] = v[l];
                }
            }
        }
    }
}
