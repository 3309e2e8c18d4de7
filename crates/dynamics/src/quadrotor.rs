//! The 3D quadrotor of docs/quadrotor.md: 12 states, 4 rotor thrusts, "+" layout.

use crate::facts::{owned, ModelFacts};
use crate::params::{define_parameters, ParamError, Parameters};
use crate::scalar::Scalar;
use crate::trace::LazyHessian;

define_parameters! {
    /// Physical parameters of the quadrotor (docs/quadrotor.md section 2). Provenance: mass,
    /// inertia, arm length, moment/thrust ratio and maximum thrust of the quadrotor model
    /// of ETH ADRL's Control Toolbox (some rounded there); `F_min = 0` is the spec's choice.
    QuadrotorParams {
        /// Mass [kg].
        m = 0.546,
        /// Inertia about body x [kg m^2].
        Ixx = 2.32e-3,
        /// Inertia about body y [kg m^2].
        Iyy = 2.32e-3,
        /// Inertia about body z [kg m^2].
        Izz = 3.0e-4,
        /// Rotor axis to centre of mass [m].
        L = 0.175,
        /// Drag torque / thrust ratio [m].
        c_M = 0.02134,
        /// Gravity [m/s^2].
        g = 9.81,
        /// Maximum thrust per rotor [N] (used by the task's input bounds).
        F_max = 3.75,
    }
}

/// State names, in order (docs/quadrotor.md 1.1).
pub const QUADROTOR_STATES: &[&str] = &[
    "px", "py", "pz", "roll", "pitch", "yaw", "vx", "vy", "vz", "p", "q", "r",
];
/// Input names, in order.
pub const QUADROTOR_INPUTS: &[&str] = &["F1", "F2", "F3", "F4"];

/// The quadrotor model.
#[derive(Debug, Clone, Default)]
pub struct Quadrotor {
    params: QuadrotorParams,
    hessian_tape: LazyHessian,
}

impl Quadrotor {
    /// A quadrotor with the given parameters.
    pub fn new(params: QuadrotorParams) -> Self {
        Quadrotor {
            params,
            hessian_tape: LazyHessian::default(),
        }
    }

    /// The physical parameters (fixed at construction: the derivative tapes are traced
    /// with them).
    pub fn params(&self) -> &QuadrotorParams {
        &self.params
    }

    /// A quadrotor with the default parameters except the named overrides.
    pub fn with_overrides(overrides: &[(&str, f64)]) -> Result<Self, ParamError> {
        Ok(Self::new(QuadrotorParams::with_overrides(overrides)?))
    }

    /// Hover thrust per rotor, `m g / 4`.
    pub fn hover_thrust(&self) -> f64 {
        self.params.m * self.params.g / 4.0
    }

    fn position_map(&self) -> [(usize, f64); 2] {
        [(0, 1.0), (1, 1.0)]
    }

    /// Units; TVLQR weights of docs/quadrotor.md 7; rest at hover thrust; the Euler angles;
    /// the task's 0.25 m safety margin as clearance.
    fn model_facts(&self) -> ModelFacts {
        let (m, a, v, w) = ("m", "rad", "m/s", "rad/s");
        ModelFacts {
            state_units: owned(&[m, m, m, a, a, a, v, v, v, w, w, w]),
            input_units: owned(&["N"; 4]),
            lqr_q: vec![
                10.0, 10.0, 10.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.1, 0.1, 0.1,
            ],
            lqr_r: vec![1.0; 4],
            rest_input: vec![self.hover_thrust(); 4],
            wrapped_states: vec![3, 4, 5],
            tilt_states: vec![3, 4],
            heading_state: Some(5),
            height: Some((2, 1.0)),
            clearance: 0.25,
        }
    }

    /// The state derivative, generic over the scalar type, evaluated in the order of
    /// docs/quadrotor.md 3.2 so that the check values match to the last bit or two.
    pub fn eval<D: Scalar>(&self, x: &[D], u: &[D], out: &mut [D]) {
        let p = &self.params;
        let (sphi, cphi) = x[3].sin_cos();
        let (sth, cth) = x[4].sin_cos();
        let (spsi, cpsi) = x[5].sin_cos();
        let tth = sth / cth;
        let (wp, wq, wr) = (x[9], x[10], x[11]);
        let thrust = ((u[0] + u[1]) + u[2]) + u[3];
        let a = thrust / p.m;
        let tau_x = (u[1] - u[3]) * p.L;
        let tau_y = (u[2] - u[0]) * p.L;
        let tau_z = (u[0] - u[1] + u[2] - u[3]) * p.c_M;
        let s_term = sphi * wq + cphi * wr;
        out[0] = x[6];
        out[1] = x[7];
        out[2] = x[8];
        out[3] = wp + s_term * tth;
        out[4] = cphi * wq - sphi * wr;
        out[5] = s_term / cth;
        out[6] = a * (cpsi * sth * cphi + spsi * sphi);
        out[7] = a * (spsi * sth * cphi - cpsi * sphi);
        out[8] = a * (cth * cphi) - p.g;
        out[9] = (wq * (p.Iyy - p.Izz) * wr + tau_x) / p.Ixx;
        out[10] = (wp * (p.Izz - p.Ixx) * wr + tau_y) / p.Iyy;
        out[11] = (wp * (p.Ixx - p.Iyy) * wq + tau_z) / p.Izz;
    }
}

// f depends on everything but the position (0..3); it is nonlinear in the attitude
// (3..6), the body rates (9..12: products with each other and with the attitude) and the
// thrusts (12..16, through products with the attitude only: control-affine); the
// velocities enter linearly. Hence the traced Hessian has the blocks attitude x attitude,
// rates x rates and attitude x (rates, thrusts); rates x thrusts and thrusts x thrusts
// are zero. The
// Jacobian is one column group: the terms are cheap, and a split measured slower.
crate::impl_dynamics_by_autodiff!(
    Quadrotor,
    nx = 12,
    nu = 4,
    jac_groups = [[3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15](13)],
    // a traced tape is slower here: 132 against 103 ns a point at 100 points
    many_jacobians = packed,
    name = "quadrotor",
    states = QUADROTOR_STATES,
    inputs = QUADROTOR_INPUTS
);
