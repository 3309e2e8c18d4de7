//! Backtracking (Armijo) line search on the merit function, with safeguarded quadratic
//! interpolation. The caller evaluates trial points; this only decides.

/// Rounding allowance in the sufficient-decrease test, relative to `|phi(0)|`.
const ROUNDING: f64 = 10.0 * f64::EPSILON;

/// State of one backtracking search.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Backtracking {
    phi0: f64,
    slope: f64,
    eta: f64,
    min_step: f64,
    allowance: f64,
    alpha: f64,
}

impl Backtracking {
    /// A search from `phi(0) = phi0` with directional derivative (bound) `slope <= 0`;
    /// trial values may exceed the Armijo bound by `allowance` (at least the rounding
    /// level of `phi0`).
    pub(crate) fn new(phi0: f64, slope: f64, eta: f64, min_step: f64, allowance: f64) -> Self {
        Self {
            phi0,
            slope,
            eta,
            min_step,
            allowance: allowance.max(ROUNDING * phi0.abs()),
            alpha: 1.0,
        }
    }

    /// The step length to try.
    pub(crate) fn alpha(&self) -> f64 {
        self.alpha
    }

    /// Sufficient decrease: `phi <= phi0 + eta * alpha * slope + allowance`.
    pub(crate) fn accepts(&self, phi: f64) -> bool {
        phi.is_finite() && phi <= self.phi0 + self.eta * self.alpha * self.slope + self.allowance
    }

    /// Moves to a shorter step after the trial value `phi` was rejected: the minimiser of
    /// the quadratic interpolant, kept in `[0.1, 0.5] * alpha`. False once below the
    /// smallest step.
    pub(crate) fn backtrack(&mut self, phi: f64) -> bool {
        let a = self.alpha;
        let next = if phi.is_finite() {
            let curvature = phi - self.phi0 - self.slope * a;
            if curvature > 0.0 {
                -self.slope * a * a / (2.0 * curvature)
            } else {
                0.5 * a
            }
        } else {
            0.1 * a
        };
        self.alpha = next.clamp(0.1 * a, 0.5 * a);
        self.alpha >= self.min_step
    }
}
