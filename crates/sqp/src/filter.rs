//! The filter step-acceptance test (Wächter & Biegler's line-search filter, as in IPOPT,
//! with the SQP step in place of the barrier step).
//!
//! The filter is a set of pairs `(theta_j, f_j)` of constraint violation (l1 norm) and
//! objective, each stored with its margins: a trial point `(theta_t, f_t)` is acceptable to
//! the filter if, against every entry, it has `theta_t <= theta_j` or `f_t <= f_j`, and it is
//! never acceptable above `theta_max`. Along the SQP step `d` with slope `grad'd`:
//! - **switching condition**: the step is *f-type* at step length `alpha` if
//!   `grad'd < 0` and `alpha (-grad'd)^S_F > DELTA theta^S_THETA`, i.e. the predicted objective
//!   decrease dominates the violation;
//! - an f-type step at a nearly feasible iterate (`theta <= theta_min`) must decrease the
//!   objective by the Armijo fraction of `alpha grad'd`;
//! - every other step must reduce the violation or the objective by a margin relative to
//!   the current iterate: `theta_t <= (1 - GAMMA_THETA) theta` or `f_t <= f - GAMMA_F theta`;
//! - after a step that is not an f-type Armijo step (an *h-type* step), the current iterate
//!   enters the filter, so the iterates can never return to it.
//!
//! The step length is not reduced below [`Filter::alpha_min`]: past it no step length can
//! be acceptable for a step that only reduces the linearised violation, and the solver
//! enters its restoration phase. On entry the current iterate joins the filter; the phase
//! ends at a point acceptable to the filter.

/// `theta_max = max(1, theta_0) * THETA_MAX_FACTOR` (IPOPT's `theta_max_fact`).
const THETA_MAX_FACTOR: f64 = 1e4;
/// `theta_min = max(1, theta_0) * THETA_MIN_FACTOR` (IPOPT's `theta_min_fact`).
const THETA_MIN_FACTOR: f64 = 1e-4;
/// Margin of the violation in a filter entry and in the sufficient-reduction test.
const GAMMA_THETA: f64 = 1e-5;
/// Margin of the objective in a filter entry and in the sufficient-reduction test.
const GAMMA_F: f64 = 1e-8;
/// Switching condition `alpha (-grad'd)^S_F > DELTA theta^S_THETA`.
const DELTA: f64 = 1.0;
/// See [`DELTA`].
const S_THETA: f64 = 1.1;
/// See [`DELTA`]; `S_F > 2 S_THETA`, so that near a solution the full step is f-type
/// (IPOPT's `s_phi` and `s_theta`).
const S_F: f64 = 2.3;
/// Safety factor of the smallest step length (IPOPT's `alpha_min_frac`).
const ALPHA_MIN_FRACTION: f64 = 0.05;
/// A trial objective more than `10^OBJECTIVE_MAX_INCREASE max(1, |f|)` above the current
/// one is rejected (IPOPT's `obj_max_inc`): such a point is not worth the evaluation.
const OBJECTIVE_MAX_INCREASE: f64 = 5.0;
/// Rounding allowance of the violation comparisons, relative to the values compared.
const ROUNDING: f64 = 10.0 * f64::EPSILON;

use crate::funnel::Prediction;

/// How a trial point was accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum StepKind {
    /// An f-type step satisfying the Armijo condition on the objective: the filter stays.
    Objective,
    /// Any other accepted step: the current iterate enters the filter.
    Violation,
}

/// The filter entries and the bounds on the violation.
#[derive(Debug, Clone)]
pub(crate) struct Filter {
    armijo: f64,
    theta_max: f64,
    theta_min: f64,
    /// `(theta_j, f_j)` with margins applied; no entry dominates another.
    entries: Vec<(f64, f64)>,
}

impl Filter {
    /// An empty filter for a solve starting at violation `theta0`, with Armijo constant
    /// `armijo`.
    pub(crate) fn new(theta0: f64, armijo: f64) -> Self {
        let scale = theta0.max(1.0);
        Self {
            armijo,
            theta_max: THETA_MAX_FACTOR * scale,
            theta_min: THETA_MIN_FACTOR * scale,
            entries: Vec::new(),
        }
    }

    /// Whether the step is f-type at step length `alpha` (the switching condition).
    fn is_f_type(p: &Prediction, alpha: f64) -> bool {
        p.grad_d < 0.0 && alpha * (-p.grad_d).powf(S_F) > DELTA * p.theta.powf(S_THETA)
    }

    /// The smallest step length worth trying (IPOPT's estimate of where the switching
    /// condition and the sufficient-reduction test both fail for a linear model).
    pub(crate) fn alpha_min(&self, p: &Prediction) -> f64 {
        let mut alpha = GAMMA_THETA;
        if p.grad_d < 0.0 {
            let slope = -p.grad_d;
            alpha = alpha.min(GAMMA_F * p.theta / slope);
            if p.theta <= self.theta_min {
                alpha = alpha.min(DELTA * p.theta.powf(S_THETA) / slope.powf(S_F));
            }
        }
        ALPHA_MIN_FRACTION * alpha
    }

    /// Whether `(theta_t, f_t)` is acceptable to the filter (not to the current iterate).
    pub(crate) fn admits(&self, f_t: f64, theta_t: f64) -> bool {
        theta_t.is_finite()
            && f_t.is_finite()
            && theta_t <= self.theta_max
            && self
                .entries
                .iter()
                .all(|&(theta_j, f_j)| theta_t <= theta_j || f_t <= f_j)
    }

    /// Decides on the trial point `(f_t, theta_t)` at step length `alpha` without changing
    /// the filter; see [`Filter::accept`].
    pub(crate) fn test(
        &self,
        p: &Prediction,
        alpha: f64,
        f_t: f64,
        theta_t: f64,
    ) -> Option<StepKind> {
        if !self.admits(f_t, theta_t) {
            return None;
        }
        let increase = f_t - p.f;
        if increase > 0.0 && increase.log10() > OBJECTIVE_MAX_INCREASE + p.f.abs().max(1.0).log10()
        {
            return None;
        }
        let f_type = Self::is_f_type(p, alpha);
        let armijo = f_t <= p.f + self.armijo * alpha * p.grad_d + p.allowance;
        let acceptable = if f_type && p.theta <= self.theta_min {
            armijo
        } else {
            theta_t <= (1.0 - GAMMA_THETA) * p.theta + ROUNDING * p.theta
                || f_t <= p.f - GAMMA_F * p.theta + p.allowance
        };
        acceptable.then_some(if f_type && armijo {
            StepKind::Objective
        } else {
            StepKind::Violation
        })
    }

    /// Records the accepted step of kind `kind` from the iterate of `p`.
    pub(crate) fn accept(&mut self, kind: StepKind, p: &Prediction) {
        if kind == StepKind::Violation {
            self.augment(p.f, p.theta);
        }
    }

    /// Adds the iterate `(theta, f)` to the filter with its margins, dropping the entries
    /// it dominates.
    pub(crate) fn augment(&mut self, f: f64, theta: f64) {
        let entry = ((1.0 - GAMMA_THETA) * theta, f - GAMMA_F * theta);
        if !(entry.0.is_finite() && entry.1.is_finite()) {
            return;
        }
        self.entries
            .retain(|&(theta_j, f_j)| theta_j < entry.0 || f_j < entry.1);
        self.entries.push(entry);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn prediction(f: f64, theta: f64, grad_d: f64) -> Prediction {
        Prediction {
            f,
            theta,
            pred_f: -grad_d,
            grad_d,
            pred_h: theta,
            allowance: 0.0,
        }
    }

    #[test]
    fn the_bounds_scale_with_the_starting_violation() {
        let small = Filter::new(0.5, 1e-4);
        assert_eq!((small.theta_max, small.theta_min), (1e4, 1e-4));
        let large = Filter::new(20.0, 1e-4);
        assert_eq!(large.theta_max, 2e5);
        assert!((large.theta_min - 2e-3).abs() < 1e-18);
        let p = prediction(0.0, 0.0, -1.0);
        assert!(large.admits(0.0, 2e5) && !large.admits(0.0, 2.0001e5));
        assert_eq!(large.test(&p, 1.0, -1.0, 2.1e5), None);
        assert_eq!(large.test(&p, 1.0, f64::NAN, 0.0), None);
    }

    #[test]
    fn filter_entries_reject_points_they_dominate() {
        let mut filter = Filter::new(10.0, 1e-4);
        filter.augment(5.0, 2.0);
        let (theta_j, f_j) = filter.entries[0];
        assert!((theta_j - 2.0 * (1.0 - 1e-5)).abs() < 1e-15);
        assert!((f_j - (5.0 - 2e-8)).abs() < 1e-15);
        // Worse in both measures, even within the margins: rejected.
        assert!(!filter.admits(5.0, 2.0));
        assert!(!filter.admits(6.0, 3.0));
        // Better in one measure: acceptable.
        assert!(filter.admits(100.0, 1.9));
        assert!(filter.admits(4.9, 100.0));
    }

    #[test]
    fn a_new_entry_drops_the_entries_it_dominates() {
        let mut filter = Filter::new(10.0, 1e-4);
        filter.augment(5.0, 2.0);
        filter.augment(1.0, 4.0);
        assert_eq!(filter.entries.len(), 2, "neither dominates the other");
        filter.augment(0.5, 1.0);
        assert_eq!(filter.entries.len(), 1, "(1, 0.5) dominates both");
        assert!(filter.admits(0.4, 3.0) && !filter.admits(0.6, 1.5));
    }

    #[test]
    fn switching_condition_compares_the_slope_with_the_violation() {
        // (-grad'd)^2.3 = 2^2.3 = 4.92; theta^1.1 = 4^1.1 = 4.59.
        let p = prediction(0.0, 4.0, -2.0);
        assert!(Filter::is_f_type(&p, 1.0));
        assert!(!Filter::is_f_type(&p, 0.9));
        assert!(!Filter::is_f_type(&prediction(0.0, 0.0, 0.0), 1.0));
        assert!(Filter::is_f_type(&prediction(0.0, 0.0, -1e-6), 1e-3));
    }

    #[test]
    fn f_type_steps_at_nearly_feasible_points_need_armijo_and_keep_the_filter() {
        let mut filter = Filter::new(0.0, 0.1);
        let p = prediction(10.0, 0.0, -1.0);
        // Armijo bound: 10 - 0.1 * 1 * 1 = 9.9.
        assert_eq!(filter.test(&p, 1.0, 9.95, 0.0), None);
        assert_eq!(filter.test(&p, 1.0, 9.85, 0.0), Some(StepKind::Objective));
        // Halved step: the bound is 9.95.
        assert_eq!(filter.test(&p, 0.5, 9.94, 0.0), Some(StepKind::Objective));
        filter.accept(StepKind::Objective, &p);
        assert_eq!(filter.entries.len(), 0);
    }

    #[test]
    fn h_type_steps_need_a_margin_and_augment_the_filter() {
        let mut filter = Filter::new(1.0, 1e-4);
        // The objective would increase along d: not f-type.
        let p = prediction(10.0, 1.0, 2.0);
        assert_eq!(filter.test(&p, 1.0, 12.0, 1.0), None, "no reduction");
        assert_eq!(
            filter.test(&p, 1.0, 12.0, 1.0 - 2e-5),
            Some(StepKind::Violation)
        );
        assert_eq!(
            filter.test(&p, 1.0, 10.0 - 2e-8, 1.5),
            Some(StepKind::Violation),
            "objective reduced by more than GAMMA_F theta"
        );
        filter.accept(StepKind::Violation, &p);
        assert_eq!(filter.entries.len(), 1);
        // The old iterate is now in the filter: returning to it is rejected.
        let q = prediction(12.0, 0.5, 2.0);
        assert_eq!(filter.test(&q, 1.0, 10.5, 1.0), None);
        assert_eq!(filter.test(&q, 1.0, 9.0, 1.0), Some(StepKind::Violation));
    }

    #[test]
    fn f_type_steps_far_from_feasibility_may_pass_without_armijo_but_then_augment() {
        let filter = Filter::new(100.0, 0.1);
        // theta = 1 > theta_min = 0.01; (-grad'd)^2.3 = 10^2.3 > 1: f-type.
        let p = prediction(10.0, 1.0, -10.0);
        assert!(Filter::is_f_type(&p, 1.0));
        // Violation reduced, objective up: acceptable as an h-type step.
        assert_eq!(filter.test(&p, 1.0, 11.0, 0.5), Some(StepKind::Violation));
        // Armijo holds (10 - 0.1 * 10 = 9): an f-type step, the filter stays.
        assert_eq!(filter.test(&p, 1.0, 8.0, 0.9), Some(StepKind::Objective));
    }

    #[test]
    fn huge_objective_increases_are_rejected() {
        let filter = Filter::new(1.0, 1e-4);
        let p = prediction(10.0, 1.0, 2.0);
        assert_eq!(
            filter.test(&p, 1.0, 10.0 + 9e5, 0.5),
            Some(StepKind::Violation)
        );
        assert_eq!(filter.test(&p, 1.0, 10.0 + 2e6, 0.5), None);
    }

    #[test]
    fn alpha_min_follows_the_linear_model() {
        let filter = Filter::new(1.0, 1e-4);
        // No descent: only the violation margin can be met.
        assert_eq!(filter.alpha_min(&prediction(0.0, 1.0, 1.0)), 0.05 * 1e-5);
        // Descent at theta > theta_min: GAMMA_F theta / slope = 1e-8.
        let a = filter.alpha_min(&prediction(0.0, 1.0, -1.0));
        assert!((a - 0.05 * 1e-8).abs() < 1e-24);
        // A feasible iterate with descent: any step length can become acceptable.
        assert_eq!(filter.alpha_min(&prediction(0.0, 0.0, -1.0)), 0.0);
    }
}
