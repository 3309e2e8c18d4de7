//! The trust-region globalisation: Fletcher's Sl1QP.
//!
//! Each step minimises the l1-penalty model of `phi(y) = f(y) + nu theta(y)`,
//! `m(d) = f + grad'd + d'Pd/2 + nu |(c + J d)^-|_1`, subject to `|d|_inf <= radius`, the
//! trust region entering the QP as bounds on `d` (the layout's step rows, intersected with
//! the variable bounds). The QP is the plain one when its linearised constraints are
//! consistent with the box; with `nu` above its multipliers its step is then the model's
//! minimiser. Otherwise it is the elastic QP (the penalty model itself), with `nu` steered
//! as Byrd, Nocedal and Waltz do: raised until the step removes a fixed fraction of the
//! reduction of the linearised violation achievable inside the box.
//!
//! The step is accepted when the ratio of the actual to the predicted reduction of `phi`
//! reaches [`ACCEPT`]; a rejected full step gets one second-order correction (the Maratos
//! effect), tested against the same prediction. The radius shrinks to half the step's
//! length after a poor ratio and doubles after a very good one taken at the boundary.
//!
//! `P` is the Hessian convexified as for the line-search methods. The trust region alone
//! would allow an indefinite `H`, but the QP solvers (the active-set solve and Clarabel)
//! need a convex QP. The prediction uses `d'Pd` without the augmentation term (clipped at
//! 0) and the objective's gradient, so it models `phi`; when the augmented QP's step
//! predicts no reduction of it, the QP is re-solved with the augmentation removed, where
//! the QP's model and the prediction coincide.
//!
//! An infeasibility verdict (a stationary point of the violation) is checked by the
//! restoration phase, as for the merit globalisation; so is a radius that collapses at an
//! infeasible point.

use super::{Direction, Run};
use crate::result::Status;
use rusttraj_transcription::Nlp;
use std::time::Instant;

/// A step is accepted if the ratio of actual to predicted reduction reaches this.
const ACCEPT: f64 = 0.1;
/// Below this ratio the radius shrinks to [`SHRINK`] times the step's length.
const SHRINK_BELOW: f64 = 0.25;
/// See [`SHRINK_BELOW`].
const SHRINK: f64 = 0.5;
/// Above this ratio, a step at the boundary doubles the radius.
const GROW_ABOVE: f64 = 0.75;
/// See [`GROW_ABOVE`].
const GROW: f64 = 2.0;
/// A step is at the boundary if its length is at least this fraction of the radius.
const BOUNDARY: f64 = 0.99;
/// The first radius (of the QP step, in the NLP's variables), and the radius after a
/// restoration phase.
pub(super) const RADIUS_INIT: f64 = 10.0;
/// Largest radius.
const RADIUS_MAX: f64 = 1e4;
/// A radius below this, relative to `1 + |y|_inf`, has collapsed: the model no longer
/// predicts the merit even for short steps.
const RADIUS_MIN: f64 = 1e-10;

/// Plain-QP multipliers up to this raise the penalty (see
/// [`Run::multipliers_exceed_penalty`]). Measured on eight ballbot cases (goto, one_obstacle,
/// two_obstacles, two_obstacles_bounds from linear, zero and incremental guesses), 30 s
/// limit: with 1e4 two of them fail, with 1e2 three, with 1e6 four.
const MULTIPLIER_LIMIT: f64 = 1e4;
/// The penalty raised by multipliers exceeds them by this factor.
const PENALTY_MARGIN: f64 = 1.1;

/// The trust-region radius and its update from the reduction ratio.
#[derive(Debug, Clone, Copy)]
pub(crate) struct TrustRegion {
    radius: f64,
}

impl TrustRegion {
    /// A trust region of radius `radius`.
    pub(crate) fn new(radius: f64) -> Self {
        Self { radius }
    }

    /// The current radius.
    pub(crate) fn radius(&self) -> f64 {
        self.radius
    }

    /// The ratio of the actual to the predicted reduction; both are offset by `allowance`
    /// (the QP's accuracy), so that changes at the rounding level count as agreement.
    pub(crate) fn ratio(actual: f64, predicted: f64, allowance: f64) -> f64 {
        let ratio = (actual + allowance) / (predicted + allowance);
        if ratio.is_nan() {
            f64::NEG_INFINITY
        } else {
            ratio
        }
    }

    /// Updates the radius after a step of length `step` (inf-norm) with reduction ratio
    /// `ratio`; returns whether the step is accepted.
    pub(crate) fn update(&mut self, ratio: f64, step: f64) -> bool {
        if ratio < SHRINK_BELOW {
            self.radius = SHRINK * step.min(self.radius);
        } else if ratio > GROW_ABOVE && step >= BOUNDARY * self.radius {
            self.radius = (GROW * self.radius).min(RADIUS_MAX);
        }
        ratio >= ACCEPT
    }

    /// Whether the radius has collapsed at a point of size `y_max` (largest magnitude).
    pub(crate) fn collapsed(&self, y_max: f64) -> bool {
        self.radius < RADIUS_MIN * (1.0 + y_max)
    }
}

impl<N: Nlp + ?Sized> Run<'_, N> {
    /// Restarts the trust region at [`RADIUS_INIT`] (after a restoration phase, or to give
    /// the restoration phase room).
    pub(super) fn reset_trust_region(&mut self) {
        self.trust = TrustRegion::new(RADIUS_INIT);
        self.layout.set_step_radius(RADIUS_INIT);
    }

    /// One accepted trust-region step (the convexified Hessian is in the QP): QP steps
    /// inside shrinking radii until one passes the ratio test, or the status ending the
    /// solve. A QP failure or a step predicting no reduction raises the regularisation, as
    /// in the line-search methods.
    pub(super) fn trust_region_iteration(&mut self) -> Result<(), Status> {
        let mut retries = 0;
        loop {
            if self.deadline.is_some_and(|t| Instant::now() >= t) {
                return Err(Status::TimeLimit);
            }
            self.layout.set_step_radius(self.trust.radius());
            let (prediction, elastic, stalled) = match self.direction(false) {
                Direction::Step {
                    prediction,
                    elastic,
                    stalled,
                    ..
                } => (prediction, elastic, stalled),
                Direction::Retry => {
                    retries += 1;
                    if retries > self.settings.max_retries || !self.increase_hessian() {
                        return Err(Status::NumericalFailure);
                    }
                    continue;
                }
                Direction::Restore { .. } => return self.restore_from_trust_region(),
                Direction::Infeasible => return self.infeasible_verdict(),
            };
            let step = self.d.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
            if self.ratio_test(prediction.pred_f, prediction.pred_h, elastic, step) {
                self.accept(1.0, true)?;
                return self.track_stall(stalled);
            }
            let y_max = self.y.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
            if self.trust.collapsed(y_max) {
                if stalled {
                    return self.infeasible_verdict();
                }
                return self.restore_from_trust_region();
            }
        }
    }

    /// Whether the plain QP's step is replaced by the elastic QP's (its multipliers are
    /// extracted into `lambda_qp`): multipliers up to [`MULTIPLIER_LIMIT`] raise the
    /// penalty above them, so that the plain step minimises the l1 model; larger ones
    /// (a nearly degenerate linearisation) leave the penalty to the elastic QP's steering.
    pub(super) fn multipliers_exceed_penalty(&mut self) -> bool {
        self.load_qp_multipliers();
        let lambda_max = super::max_abs(&self.lambda_qp);
        if lambda_max <= MULTIPLIER_LIMIT {
            self.penalty.raise_to(PENALTY_MARGIN * lambda_max);
        }
        lambda_max > self.penalty.nu()
    }

    /// The ratio test of the step in `d` predicting the objective decrease `pred_f` and
    /// the violation reduction `pred_h`, with one second-order correction after a
    /// rejection (not for elastic steps); updates the radius. On acceptance the trial
    /// buffers hold the accepted point and `d` its step.
    fn ratio_test(&mut self, pred_f: f64, pred_h: f64, elastic: bool, step: f64) -> bool {
        let start = Instant::now();
        let nested = self.eval.elapsed + self.qp.elapsed;
        let nu = self.penalty.nu();
        let phi = self.f + nu * self.theta;
        let predicted = pred_f + nu * pred_h;
        let allowance = super::QP_NOISE * self.settings.qp_tol * (1.0 + phi.abs());
        let mut ratio = TrustRegion::ratio(phi - self.trial(1.0, false), predicted, allowance);
        if ratio < ACCEPT
            && self.settings.second_order_correction
            && !elastic
            && self.solve_correction()
        {
            let corrected = TrustRegion::ratio(phi - self.trial(1.0, true), predicted, allowance);
            if corrected >= ACCEPT {
                self.d.copy_from_slice(&self.d_soc);
                ratio = corrected;
            }
        }
        let inner = (self.eval.elapsed + self.qp.elapsed).saturating_sub(nested);
        self.line_search_time += start.elapsed().saturating_sub(inner);
        self.trust.update(ratio, step)
    }

    /// The restoration phase from the trust-region method, with a fresh radius; at a
    /// feasible point (the model fails at the rounding level) a numerical failure.
    fn restore_from_trust_region(&mut self) -> Result<(), Status> {
        self.reset_trust_region();
        if self.layout.max_violation(&self.g) <= self.settings.tol {
            return Err(Status::NumericalFailure);
        }
        self.enter_restoration(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ratio_compares_actual_and_predicted_reductions() {
        assert_eq!(TrustRegion::ratio(0.5, 1.0, 0.0), 0.5);
        assert_eq!(TrustRegion::ratio(-1.0, 2.0, 0.0), -0.5);
        // Changes at the rounding level agree with any prediction at that level.
        let r = TrustRegion::ratio(-1e-14, 1e-14, 1e-9);
        assert!((r - 1.0).abs() <= 1e-4, "{r}");
        // An unevaluable trial point (infinite merit) is rejected.
        assert_eq!(
            TrustRegion::ratio(f64::NEG_INFINITY, 1.0, 0.0),
            f64::NEG_INFINITY
        );
        assert_eq!(TrustRegion::ratio(f64::NAN, 1.0, 0.0), f64::NEG_INFINITY);
    }

    #[test]
    fn poor_ratios_shrink_the_radius_to_half_the_step() {
        let mut tr = TrustRegion::new(4.0);
        assert!(!tr.update(0.05, 3.0), "below ACCEPT: rejected");
        assert_eq!(tr.radius(), 1.5);
        assert!(tr.update(0.2, 1.0), "accepted, but below SHRINK_BELOW");
        assert_eq!(tr.radius(), 0.5);
        assert!(!tr.update(f64::NEG_INFINITY, 0.5));
        assert_eq!(tr.radius(), 0.25);
    }

    #[test]
    fn good_ratios_grow_the_radius_only_at_the_boundary() {
        let mut tr = TrustRegion::new(1.0);
        assert!(tr.update(0.9, 0.5), "interior step");
        assert_eq!(tr.radius(), 1.0);
        assert!(tr.update(0.5, 1.0), "boundary step, moderate ratio");
        assert_eq!(tr.radius(), 1.0);
        assert!(tr.update(0.9, 0.995));
        assert_eq!(tr.radius(), 2.0);
        let mut tr = TrustRegion::new(0.75 * RADIUS_MAX);
        assert!(tr.update(1.0, 0.75 * RADIUS_MAX));
        assert_eq!(tr.radius(), RADIUS_MAX, "capped");
    }

    #[test]
    fn the_radius_collapses_relative_to_the_iterate() {
        let tr = TrustRegion::new(1e-9);
        assert!(!tr.collapsed(0.0));
        assert!(tr.collapsed(100.0));
    }
}
