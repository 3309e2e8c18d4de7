//! The funnel step-acceptance test (Kiessling, Leyffer & Diehl's funnel method, with the
//! l1-penalty fallback used by acados' SQP).
//!
//! The funnel is one upper bound `tau` on the constraint violation `theta` (l1 norm). A
//! trial point outside the funnel (`theta > tau`) is always rejected. Inside it:
//! - **f-type step**: if the step's predicted objective decrease `pred_f` dominates the
//!   violation (`alpha pred_f >= SWITCHING * theta`), the trial point must decrease the
//!   objective by the Armijo fraction of `alpha pred_f`; the funnel is unchanged.
//! - **h-type step**: otherwise it must reduce the violation below `BETA * tau`; the funnel
//!   then shrinks to `(1 - KAPPA) theta_trial + KAPPA tau`.
//! - **penalty step**: if neither holds, the l1 merit `sigma f + theta` (with `sigma <= 1`
//!   reduced whenever the step is not a descent direction for it) must decrease by the
//!   Armijo fraction of its predicted reduction. The solver then stays in this penalty
//!   mode until a penalty step also shrinks the funnel by `BETA`.
//!
//! No penalty has to grow for the step to be accepted, so an iterate that has become
//! feasible cannot trade objective for tiny reductions of the violation; the funnel's
//! shrinking forces the violation to zero.

/// Initial funnel width: `max(INIT_MIN, INIT_FACTOR * theta_0)` (Uno's funnel default;
/// acados uses 15). Measured on the quadrotor from the linear guess with the cylinder
/// moved by 5 cm steps near that guess's straight line (10 moves, N = 25 and 50,
/// Hermite-Simpson): with 15, h-type steps may raise the violation to 0.9 of the wide
/// initial funnel (9.8 to 580 in one step), and 5 of 20 solves failed (iteration limit,
/// time limit or a false infeasibility verdict) while 6 more ended at local minima 40-90 %
/// above IPOPT's; with 3, all solved but one at such a minimum; with 1.5, all 20 reached
/// IPOPT's minima. The ballbot and quadrotor rows of `rusttraj bench sqp` kept their
/// minima and iteration counts within 4 (two_obstacles from the linear guess: 3-4 more
/// iterations but fewer restoration phases and Clarabel solves).
const INIT_FACTOR: f64 = 1.5;
/// See [`INIT_FACTOR`].
const INIT_MIN: f64 = 1.0;
/// Sufficient-reduction factor of an h-type step relative to the funnel width.
const BETA: f64 = 0.9;
/// Weight of the old funnel width in the update after an h-type step.
const KAPPA: f64 = 0.9;
/// Switching-condition fraction: an f-type step needs `alpha pred_f >= SWITCHING theta`.
const SWITCHING: f64 = 1e-3;
/// The penalty `sigma` is reduced until `sigma pred_f + pred_h >= PENALTY_ETA pred_h`.
const PENALTY_ETA: f64 = 1e-6;
/// Factor of a penalty reduction.
const PENALTY_CONTRACTION: f64 = 0.5;
/// Smallest `sigma`: below it the objective no longer matters to the merit.
const SIGMA_MIN: f64 = 1e-12;

/// What the QP predicts for its step `d`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Prediction {
    /// Objective at the current iterate.
    pub f: f64,
    /// l1 constraint violation at the current iterate.
    pub theta: f64,
    /// Predicted objective decrease `-(grad'd + d'Hd/2)` (may be negative).
    pub pred_f: f64,
    /// Directional derivative `grad'd` of the objective.
    pub grad_d: f64,
    /// Reduction of the linearised violation, `theta - theta_lin(d)` (>= 0).
    pub pred_h: f64,
    /// Rounding allowance in the decrease tests.
    pub allowance: f64,
}

/// How a trial point was accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum StepKind {
    /// Objective decrease inside the funnel.
    Objective,
    /// Violation decrease shrinking the funnel.
    Violation,
    /// Decrease of the l1 merit `sigma f + theta`.
    Penalty,
}

/// The funnel width, the merit weight of the objective and the penalty mode.
#[derive(Debug, Clone)]
pub(crate) struct Funnel {
    armijo: f64,
    width: f64,
    sigma: f64,
    penalty_mode: bool,
}

impl Funnel {
    /// The funnel around the starting violation `theta0`, with Armijo constant `armijo`.
    pub(crate) fn new(theta0: f64, armijo: f64) -> Self {
        Self {
            armijo,
            width: INIT_MIN.max(INIT_FACTOR * theta0),
            sigma: 1.0,
            penalty_mode: false,
        }
    }

    /// The funnel width `tau`.
    pub(crate) fn width(&self) -> f64 {
        self.width
    }

    /// Lowers `sigma` so that the step is a descent direction of the merit
    /// `sigma f + theta` whenever it reduces the linearised violation.
    pub(crate) fn update_sigma(&mut self, p: &Prediction) {
        if p.pred_h > 0.0 && self.sigma * p.pred_f + p.pred_h < PENALTY_ETA * p.pred_h {
            let bound = (1.0 - PENALTY_ETA) * p.pred_h / (-p.pred_f);
            self.sigma = (PENALTY_CONTRACTION * self.sigma).min(bound).max(SIGMA_MIN);
        }
    }

    /// Upper bound on the directional derivative of the merit `sigma f + theta` along `d`.
    pub(crate) fn merit_slope(&self, p: &Prediction) -> f64 {
        self.sigma * p.grad_d - p.pred_h
    }

    /// Whether the step can be accepted for some small `alpha`: it predicts a decrease of
    /// the objective or of the violation, or changes below the QP's accuracy (near a
    /// solution, where rejecting the step would only distort the next QP).
    pub(crate) fn is_useful(&self, p: &Prediction) -> bool {
        p.pred_f > -p.allowance || self.merit_slope(p) < p.allowance
    }

    /// Decides on the trial point `(f_t, theta_t)` at step length `alpha` without changing
    /// the funnel; see [`Funnel::accept`].
    pub(crate) fn test(
        &self,
        p: &Prediction,
        alpha: f64,
        f_t: f64,
        theta_t: f64,
    ) -> Option<StepKind> {
        if !(f_t.is_finite() && theta_t.is_finite()) || theta_t > self.width {
            return None;
        }
        let merit_ok = || {
            self.sigma * f_t + theta_t
                <= self.sigma * p.f
                    + p.theta
                    + self.armijo * alpha * self.merit_slope(p)
                    + self.sigma * p.allowance
        };
        if self.penalty_mode {
            return merit_ok().then_some(StepKind::Penalty);
        }
        if p.pred_f > 0.0 && alpha * p.pred_f >= SWITCHING * p.theta {
            let armijo = f_t <= p.f - self.armijo * alpha * p.pred_f + p.allowance;
            return armijo.then_some(StepKind::Objective);
        }
        if theta_t <= BETA * self.width {
            return Some(StepKind::Violation);
        }
        merit_ok().then_some(StepKind::Penalty)
    }

    /// Records the accepted step of kind `kind` to violation `theta_t`.
    pub(crate) fn accept(&mut self, kind: StepKind, theta_t: f64) {
        let shrink = match kind {
            StepKind::Objective => false,
            StepKind::Violation => true,
            StepKind::Penalty => {
                let sufficient = theta_t <= BETA * self.width;
                self.penalty_mode = !sufficient;
                sufficient
            }
        };
        if shrink {
            self.width = (1.0 - KAPPA) * theta_t + KAPPA * self.width;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn prediction(pred_f: f64, pred_h: f64, theta: f64) -> Prediction {
        Prediction {
            f: 10.0,
            theta,
            pred_f,
            grad_d: -pred_f,
            pred_h,
            allowance: 0.0,
        }
    }

    #[test]
    fn trial_points_outside_the_funnel_are_rejected() {
        let funnel = Funnel::new(10.0, 1e-4);
        assert_eq!(funnel.width(), 15.0);
        let p = prediction(1.0, 1.0, 1.0);
        assert_eq!(funnel.test(&p, 1.0, 0.0, 15.1), None);
        assert_eq!(funnel.test(&p, 1.0, f64::NAN, 0.0), None);
    }

    #[test]
    fn objective_steps_need_armijo_decrease_and_keep_the_funnel() {
        let mut funnel = Funnel::new(0.0, 0.1);
        let p = prediction(1.0, 0.0, 0.0);
        assert_eq!(funnel.test(&p, 1.0, 9.95, 0.5), None);
        assert_eq!(funnel.test(&p, 1.0, 9.85, 0.5), Some(StepKind::Objective));
        funnel.accept(StepKind::Objective, 0.5);
        assert_eq!(funnel.width(), 1.0);
    }

    #[test]
    fn violation_steps_shrink_the_funnel() {
        let mut funnel = Funnel::new(20.0, 1e-4);
        // The objective would increase: no switching, an h-type step.
        let p = prediction(-1.0, 2.0, 2.0);
        assert_eq!(funnel.test(&p, 1.0, 20.0, 27.5), None, "above BETA * tau");
        assert_eq!(funnel.test(&p, 1.0, 20.0, 26.5), Some(StepKind::Violation));
        funnel.accept(StepKind::Violation, 1.0);
        assert!((funnel.width() - (0.1 + 27.0)).abs() < 1e-12);
    }

    #[test]
    fn the_penalty_makes_a_violation_reducing_step_a_merit_descent_direction() {
        let mut funnel = Funnel::new(10.0, 1e-4);
        let p = prediction(-100.0, 1.0, 1.0);
        assert!(funnel.merit_slope(&p) > 0.0);
        funnel.update_sigma(&p);
        assert!(funnel.sigma < 0.01);
        assert!(funnel.merit_slope(&p) < 0.0);
    }

    #[test]
    fn penalty_mode_lasts_until_the_funnel_shrinks_sufficiently() {
        let mut funnel = Funnel::new(10.0, 1e-4);
        let p = prediction(-1e-3, 1.0, 1.0);
        // Above BETA * width but the merit decreases: a penalty step, penalty mode on.
        let kind = funnel.test(&p, 1.0, 10.0, 13.9);
        assert_eq!(kind, None, "merit 23.9 > 11: rejected");
        let p = prediction(-1e-3, 14.0, 14.5);
        let kind = funnel.test(&p, 1.0, 10.0, 14.0);
        assert_eq!(kind, Some(StepKind::Penalty));
        funnel.accept(StepKind::Penalty, 14.0);
        assert_eq!(funnel.width(), 15.0);
        let kind = funnel.test(&prediction(1.0, 0.0, 14.0), 1.0, 0.0, 5.0);
        assert_eq!(
            kind,
            Some(StepKind::Penalty),
            "penalty mode ignores switching"
        );
        funnel.accept(StepKind::Penalty, 5.0);
        assert!((funnel.width() - (0.5 + 13.5)).abs() < 1e-12);
        let kind = funnel.test(&prediction(1.0, 0.0, 5.0), 1.0, 8.0, 5.0);
        assert_eq!(kind, Some(StepKind::Objective));
    }
}
