//! The l1 exact-penalty merit function `phi(y) = J(y) + nu * theta(y)`, `theta` the l1 norm
//! of the constraint violation, and the penalty update.

use crate::layout::Layout;

/// Required fraction of the model decrease coming from the constraints (N&W eq. 18.36).
const RHO: f64 = 0.1;
/// Safety factor applied when the penalty has to grow.
const GROWTH_MARGIN: f64 = 1.1;

/// l1 norm of the constraint violation at values `g`.
pub(crate) fn violation(layout: &Layout, g: &[f64]) -> f64 {
    g.iter()
        .enumerate()
        .map(|(i, &v)| layout.g_violation(i, v))
        .sum()
}

/// l1 norm of the violation of the linearised constraints `g + J d` (with `jd = J d`).
pub(crate) fn linearized_violation(layout: &Layout, g: &[f64], jd: &[f64]) -> f64 {
    g.iter()
        .zip(jd)
        .enumerate()
        .map(|(i, (&v, &dv))| layout.g_violation(i, v + dv))
        .sum()
}

/// Upper bound on the directional derivative of `phi` along `d`:
/// `grad'd - nu (theta - theta_lin(d))`.
pub(crate) fn slope(grad_d: f64, nu: f64, theta: f64, theta_lin: f64) -> f64 {
    grad_d - nu * (theta - theta_lin)
}

/// The penalty parameter `nu`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Penalty {
    nu: f64,
    max: f64,
}

impl Penalty {
    /// Starts at `init`, capped at `max`.
    pub(crate) fn new(init: f64, max: f64) -> Self {
        Self { nu: init, max }
    }

    /// Current `nu`.
    pub(crate) fn nu(&self) -> f64 {
        self.nu
    }

    /// Largest allowed `nu`.
    pub(crate) fn max(&self) -> f64 {
        self.max
    }

    /// Raises `nu` to at least `value` (capped).
    pub(crate) fn raise_to(&mut self, value: f64) {
        self.nu = self.nu.max(value).min(self.max);
    }

    /// Makes `nu` exceed the multipliers' largest magnitude and satisfy
    /// `nu >= (grad'd + d'Pd/2) / ((1 - rho) * reduction)` (N&W eq. 18.36), where
    /// `reduction = theta - theta_lin(d)`, so that the QP step is a descent direction.
    /// A penalty well above this requirement is halved towards it (Powell's rule), so
    /// that large transient multipliers do not freeze a large penalty for the whole solve.
    pub(crate) fn update(&mut self, grad_d: f64, dpd: f64, reduction: f64, multiplier_max: f64) {
        let mut required = multiplier_max;
        if reduction > 0.0 {
            required = required.max((grad_d + 0.5 * dpd) / ((1.0 - RHO) * reduction));
        }
        if !required.is_finite() {
            return;
        }
        let target = GROWTH_MARGIN * required;
        self.nu = if self.nu < required {
            target
        } else {
            self.nu.min(0.5 * (self.nu + target))
        }
        .min(self.max);
    }
}
