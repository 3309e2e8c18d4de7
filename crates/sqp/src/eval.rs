//! Timed calls into the NLP, with non-finite results reported as failures.

use rusttraj_transcription::Nlp;
use std::time::{Duration, Instant};

/// The NLP with a stopwatch around every call.
pub(crate) struct Evaluator<'a, N: Nlp + ?Sized> {
    nlp: &'a mut N,
    /// Time spent in NLP calls.
    pub elapsed: Duration,
}

fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl<'a, N: Nlp + ?Sized> Evaluator<'a, N> {
    /// Wraps `nlp`.
    pub(crate) fn new(nlp: &'a mut N) -> Self {
        Self {
            nlp,
            elapsed: Duration::ZERO,
        }
    }

    fn timed<T>(&mut self, f: impl FnOnce(&mut N) -> T) -> T {
        let start = Instant::now();
        let out = f(self.nlp);
        self.elapsed += start.elapsed();
        out
    }

    /// Objective and constraints at `y`; `None` if any value is not finite.
    pub(crate) fn values(&mut self, y: &[f64], g: &mut [f64]) -> Option<f64> {
        let f = self.timed(|nlp| {
            nlp.constraints(y, g);
            nlp.objective(y)
        });
        (f.is_finite() && all_finite(g)).then_some(f)
    }

    /// Gradient and Jacobian values at `y`; false if any value is not finite.
    pub(crate) fn derivatives(&mut self, y: &[f64], grad: &mut [f64], jac: &mut [f64]) -> bool {
        self.timed(|nlp| {
            nlp.gradient(y, grad);
            nlp.jacobian_values(y, jac);
        });
        all_finite(grad) && all_finite(jac)
    }

    /// Values of the Hessian of `obj_factor J + lambda . g` at `y`; false if not finite.
    pub(crate) fn hessian(
        &mut self,
        y: &[f64],
        obj_factor: f64,
        lambda: &[f64],
        values: &mut [f64],
    ) -> bool {
        self.timed(|nlp| nlp.hessian_values(y, obj_factor, lambda, values));
        all_finite(values)
    }
}
