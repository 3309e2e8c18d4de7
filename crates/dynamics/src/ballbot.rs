//! The ballbot (Rezero) of docs/ballbot.md: a torso balancing on a ball driven
//! by three omniwheels. 10 states, 3 wheel torques.

// Small fixed-size matrix algebra reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

use crate::facts::{owned, ModelFacts};
use crate::params::{define_parameters, ParamError, Parameters};
use crate::scalar::Scalar;
use crate::trace::{LazyHessian, LazyJacobian};

define_parameters! {
    /// Physical parameters of the ballbot (docs/ballbot.md section 2). Provenance: masses, ball
    /// inertia, torso inertias and CoM height from OCS2's `ocs2_ballbot` description; wheel
    /// and ball radius from its parameter header; the 3 mm horizontal CoM offsets are
    /// neglected.
    BallbotParams {
        /// Ball mass [kg].
        m_b = 2.65,
        /// Ball radius [m].
        r_b = 0.125,
        /// Ball moment of inertia about its centre [kg m^2].
        I_b = 0.0166,
        /// Torso mass [kg].
        m_t = 18.66,
        /// Ball centre to torso centre of mass, along body z [m].
        l = 0.1956,
        /// Torso inertia about its own CoM, body x [kg m^2].
        I_xx = 1.80,
        /// Torso inertia about its own CoM, body y [kg m^2].
        I_yy = 1.8037,
        /// Torso inertia about its own CoM, body z [kg m^2].
        I_zz = 0.166703,
        /// Omniwheel radius [m].
        r_w = 0.064,
        /// Gravity [m/s^2].
        g = 9.81,
    }
}

/// State names, in order (docs/ballbot.md section 1).
pub const BALLBOT_STATES: &[&str] = &[
    "phi_r", "dphi_r", "phi_p", "dphi_p", "phi_y", "dphi_y", "th_x", "dth_x", "th_y", "dth_y",
];
/// Input names, in order.
pub const BALLBOT_INPUTS: &[&str] = &["tau1", "tau2", "tau3"];

/// The ballbot model. Construct with [`Ballbot::default`] or [`Ballbot::new`].
#[derive(Debug, Clone)]
pub struct Ballbot {
    params: BallbotParams,
    derived: Derived,
    hessian_tape: LazyHessian,
    jacobian_tape: LazyJacobian,
}

/// Constants derived from the parameters (docs/ballbot.md section 2, "Derived constants").
#[derive(Debug, Clone, Copy)]
struct Derived {
    j: [f64; 3],
    c: f64,
    mu: f64,
    gam: f64,
    k_w: f64,
}

impl Derived {
    fn new(p: &BallbotParams) -> Self {
        let ml2 = p.m_t * p.l * p.l;
        Derived {
            j: [p.I_xx + ml2, p.I_yy + ml2, p.I_zz],
            c: (p.m_b + p.m_t) * p.r_b * p.r_b + p.I_b,
            mu: p.m_t * p.r_b * p.l,
            gam: p.m_t * p.g * p.l,
            k_w: p.r_b / p.r_w,
        }
    }
}

impl Default for Ballbot {
    fn default() -> Self {
        Self::new(BallbotParams::default())
    }
}

/// Rotation, attitude-rate map and their products at one configuration, generic over the
/// scalar type (docs/ballbot.md sections 3-4). The attitude-rate map
/// `E = [[1, 0, -sp], [0, cr, sr cp], [0, -sr, cr cp]]` is kept implicit: its zeros and
/// ones are spelled out in [`Terms::et`], `m_eta` and `g`, which keeps the dual-number
/// evaluations (the derivatives) cheap.
struct Terms<D> {
    /// The first two rows of `R` (the third is not needed).
    r: [[D; 3]; 2],
    w: [D; 3],
    a: [D; 3],
    /// `E^T J E`.
    m_eta: [[D; 3]; 3],
    /// `G` (2 x 3), `G[i][j] = R[i][0] E[1][j] - R[i][1] E[0][j]`.
    g: [[D; 3]; 2],
    sr: D,
    cr: D,
    sp: D,
    /// `sr cp` and `cr cp`, the non-trivial entries of `E`'s last column.
    srcp: D,
    crcp: D,
}

impl<D: Scalar> Terms<D> {
    /// `E^T v`.
    fn et(&self, v: [D; 3]) -> [D; 3] {
        [
            v[0],
            self.cr * v[1] - self.sr * v[2],
            self.srcp * v[1] + self.crcp * v[2] - self.sp * v[0],
        ]
    }
}

impl Ballbot {
    /// A ballbot with the given parameters.
    pub fn new(params: BallbotParams) -> Self {
        Ballbot {
            derived: Derived::new(&params),
            params,
            hessian_tape: LazyHessian::default(),
            jacobian_tape: LazyJacobian::default(),
        }
    }

    /// The physical parameters (fixed at construction: the derivative tapes are traced
    /// with them).
    pub fn params(&self) -> &BallbotParams {
        &self.params
    }

    /// A ballbot with the default parameters except the named overrides.
    pub fn with_overrides(overrides: &[(&str, f64)]) -> Result<Self, ParamError> {
        Ok(Self::new(BallbotParams::with_overrides(overrides)?))
    }

    fn position_map(&self) -> [(usize, f64); 2] {
        [(6, self.params.r_b), (8, self.params.r_b)]
    }

    /// Units; TVLQR weights by Bryson's rule as in the planning cost (docs/ballbot.md 6.3:
    /// about 0.3 rad for the torso angles, 1 rad/s for their rates, 3 rad/s of ball rolling
    /// rate), plus weight 1 on the ball angles, which a tracker must hold; rest at zero
    /// torque; the torso's Euler angles; the ball's footprint as clearance.
    fn model_facts(&self) -> ModelFacts {
        let (a, r) = ("rad", "rad/s");
        ModelFacts {
            state_units: owned(&[a, r, a, r, a, r, a, r, a, r]),
            input_units: owned(&["N m"; 3]),
            lqr_q: vec![10.0, 1.0, 10.0, 1.0, 10.0, 1.0, 1.0, 0.1, 1.0, 0.1],
            lqr_r: vec![1.0; 3],
            rest_input: vec![0.0; 3],
            wrapped_states: vec![0, 2, 4],
            tilt_states: vec![0, 2],
            heading_state: Some(4),
            height: None,
            clearance: self.params.r_b,
        }
    }

    fn terms<D: Scalar>(&self, eta: [D; 3], deta: [D; 3]) -> Terms<D> {
        let (sr, cr) = eta[0].sin_cos();
        let (sp, cp) = eta[1].sin_cos();
        let (sy, cy) = eta[2].sin_cos();
        let r = [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        ];
        let (srcp, crcp) = (sr * cp, cr * cp);
        let [dr, dp, dy] = deta;
        let w = [dr - sp * dy, cr * dp + srcp * dy, crcp * dy - sr * dp];
        let a = [
            -cp * dp * dy,
            -sr * dr * dp + (crcp * dr - sr * sp * dp) * dy,
            -cr * dr * dp - (srcp * dr + cr * sp * dp) * dy,
        ];
        let jd = self.derived.j;
        let zero = D::from(0.0);
        let m02 = -sp * jd[0];
        let m12 = sr * crcp * (jd[1] - jd[2]);
        let m_eta = [
            [D::from(jd[0]), zero, m02],
            [zero, cr * cr * jd[1] + sr * sr * jd[2], m12],
            [
                m02,
                m12,
                sp * sp * jd[0] + srcp * srcp * jd[1] + crcp * crcp * jd[2],
            ],
        ];
        let g = [
            [-r[0][1], r[0][0] * cr, r[0][0] * srcp + r[0][1] * sp],
            [-r[1][1], r[1][0] * cr, r[1][0] * srcp + r[1][1] * sp],
        ];
        Terms {
            r,
            w,
            a,
            m_eta,
            g,
            sr,
            cr,
            sp,
            srcp,
            crcp,
        }
    }

    /// Generalised input forces `Q = S(q) u` (docs/ballbot.md 4.2), ordered `(eta, th)`.
    fn input_forces<D: Scalar>(&self, t: &Terms<D>, u: &[D]) -> [D; 5] {
        let s2 = std::f64::consts::FRAC_1_SQRT_2;
        let h3 = 3f64.sqrt() / 2.0;
        let k = self.derived.k_w * s2;
        // tau_t = k_w A u, A = (1/sqrt2) [[1, -1/2, -1/2], [0, sqrt3/2, -sqrt3/2], [-1, -1, -1]]
        let tau = [
            (u[0] - (u[1] + u[2]) * 0.5) * k,
            (u[1] - u[2]) * (h3 * k),
            -(u[0] + u[1] + u[2]) * k,
        ];
        let [q0, q1, q2] = t.et(tau);
        // tau_bW = -R tau_t; Q_th = (tau_bW[1], -tau_bW[0]).
        let rt = |i: usize| t.r[i][0] * tau[0] + t.r[i][1] * tau[1] + t.r[i][2] * tau[2];
        [q0, q1, q2, -rt(1), rt(0)]
    }

    /// The state derivative, generic over the scalar type (docs/ballbot.md 4.3). The 5x5 solve
    /// eliminates the ball block in closed form (Schur complement, then Cramer's rule).
    pub fn eval<D: Scalar>(&self, x: &[D], u: &[D], out: &mut [D]) {
        let eta = [x[0], x[2], x[4]];
        let deta = [x[1], x[3], x[5]];
        let t = self.terms(eta, deta);
        let Derived { j, c, mu, gam, .. } = self.derived;
        let (w, a) = (t.w, t.a);
        // h_eta = E^T (J a + w x (J w))
        let jw = [w[0] * j[0], w[1] * j[1], w[2] * j[2]];
        let inner = [
            a[0] * j[0] + (w[1] * jw[2] - w[2] * jw[1]),
            a[1] * j[1] + (w[2] * jw[0] - w[0] * jw[2]),
            a[2] * j[2] + (w[0] * jw[1] - w[1] * jw[0]),
        ];
        let v = [
            a[1] + w[0] * w[2],
            -a[0] + w[1] * w[2],
            -(w[0] * w[0] + w[1] * w[1]),
        ];
        let q_in = self.input_forces(&t, u);
        let h = t.et(inner);
        let mut b = [D::from(0.0); 5];
        for jdx in 0..3 {
            b[jdx] = q_in[jdx] - h[jdx];
        }
        for i in 0..2 {
            let rv = t.r[i][0] * v[0] + t.r[i][1] * v[1] + t.r[i][2] * v[2];
            b[3 + i] = q_in[3 + i] - rv * mu;
        }
        // - dV/dq
        b[0] += t.srcp * gam;
        b[1] += t.sp * t.cr * gam;

        // Schur complement on the angle block (upper triangle: all `solve_sym3` reads).
        let k = mu * mu / c;
        let mut ms = t.m_eta;
        let mut rhs = [b[0], b[1], b[2]];
        for i in 0..3 {
            for jj in i..3 {
                ms[i][jj] -= (t.g[0][i] * t.g[0][jj] + t.g[1][i] * t.g[1][jj]) * k;
            }
            rhs[i] -= (t.g[0][i] * b[3] + t.g[1][i] * b[4]) * (mu / c);
        }
        let etadd = solve_sym3(&ms, &rhs);
        let thdd = [
            (b[3] - (t.g[0][0] * etadd[0] + t.g[0][1] * etadd[1] + t.g[0][2] * etadd[2]) * mu) / c,
            (b[4] - (t.g[1][0] * etadd[0] + t.g[1][1] * etadd[1] + t.g[1][2] * etadd[2]) * mu) / c,
        ];
        out[0] = x[1];
        out[1] = etadd[0];
        out[2] = x[3];
        out[3] = etadd[1];
        out[4] = x[5];
        out[5] = etadd[2];
        out[6] = x[7];
        out[7] = thdd[0];
        out[8] = x[9];
        out[9] = thdd[1];
    }

    /// The 5x5 mass matrix `M(q)` in the order `q = (phi_r, phi_p, phi_y, th_x, th_y)`.
    pub fn mass_matrix(&self, x: &[f64]) -> [[f64; 5]; 5] {
        let t = self.terms([x[0], x[2], x[4]], [x[1], x[3], x[5]]);
        let Derived { c, mu, .. } = self.derived;
        let mut m = [[0.0; 5]; 5];
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] = t.m_eta[i][j];
            }
            for k in 0..2 {
                m[i][3 + k] = mu * t.g[k][i];
                m[3 + k][i] = mu * t.g[k][i];
            }
        }
        m[3][3] = c;
        m[4][4] = c;
        m
    }

    /// The 5x3 input matrix `S(q)` with `Q = S(q) u` (generalised forces of the wheels).
    pub fn input_matrix(&self, x: &[f64]) -> [[f64; 3]; 5] {
        let t = self.terms([x[0], x[2], x[4]], [x[1], x[3], x[5]]);
        let mut s = [[0.0; 3]; 5];
        for col in 0..3 {
            let mut u = [0.0; 3];
            u[col] = 1.0;
            let q = self.input_forces(&t, &u);
            for row in 0..5 {
                s[row][col] = q[row];
            }
        }
        s
    }

    /// Total energy `T + V` with `V = gam cos(phi_p) cos(phi_r)` (no constant).
    pub fn energy(&self, x: &[f64]) -> f64 {
        let m = self.mass_matrix(x);
        let qd = [x[1], x[3], x[5], x[7], x[9]];
        let mut kinetic = 0.0;
        for i in 0..5 {
            for j in 0..5 {
                kinetic += 0.5 * qd[i] * m[i][j] * qd[j];
            }
        }
        kinetic + self.derived.gam * x[2].cos() * x[0].cos()
    }

    /// Mechanical power delivered by the motors, `u . (S(q)^T qd)`.
    pub fn motor_power(&self, x: &[f64], u: &[f64]) -> f64 {
        let s = self.input_matrix(x);
        let qd = [x[1], x[3], x[5], x[7], x[9]];
        (0..3)
            .map(|col| u[col] * (0..5).map(|row| s[row][col] * qd[row]).sum::<f64>())
            .sum()
    }
}

/// Solves the symmetric 3x3 system `m y = rhs` by the adjugate (Cramer's rule), reading
/// only the upper triangle of `m`.
fn solve_sym3<D: Scalar>(m: &[[D; 3]; 3], rhs: &[D; 3]) -> [D; 3] {
    let c00 = m[1][1] * m[2][2] - m[1][2] * m[1][2];
    let c01 = m[0][2] * m[1][2] - m[0][1] * m[2][2];
    let c02 = m[0][1] * m[1][2] - m[0][2] * m[1][1];
    let c11 = m[0][0] * m[2][2] - m[0][2] * m[0][2];
    let c12 = m[0][1] * m[0][2] - m[0][0] * m[1][2];
    let c22 = m[0][0] * m[1][1] - m[0][1] * m[0][1];
    let inv_det = (m[0][0] * c00 + m[0][1] * c01 + m[0][2] * c02).recip();
    [
        (c00 * rhs[0] + c01 * rhs[1] + c02 * rhs[2]) * inv_det,
        (c01 * rhs[0] + c11 * rhs[1] + c12 * rhs[2]) * inv_det,
        (c02 * rhs[0] + c12 * rhs[1] + c22 * rhs[2]) * inv_det,
    ]
}

// f depends on every state but the ball angles (6, 8) and on all inputs. It is nonlinear
// only in the torso angles (0, 2, 4), the torso rates (1, 3, 5: quadratic, with
// angle-dependent coefficients) and the inputs, which enter through the angle-dependent
// input matrix only (control-affine): the traced Hessian has the blocks angles x angles,
// rates x rates and angles x (rates, inputs), and no rates x inputs or inputs x inputs.
// The Jacobian's two column groups: the torso angles and rates, which every term depends
// on, and the rest (the ball rates 7, 9 enter only the kinematic rows; the inputs only the
// input forces); the two narrow passes cost less than one over all 11 (crates/dynamics
// benches). At many points a traced Jacobian tape is cheaper still (100 points: about 0.5-0.7
// of the packed passes' time).
crate::impl_dynamics_by_autodiff!(
    Ballbot,
    nx = 10,
    nu = 3,
    jac_groups = [[0, 1, 2, 3, 4, 5](6), [7, 9, 10, 11, 12](5)],
    many_jacobians = traced,
    name = "ballbot",
    states = BALLBOT_STATES,
    inputs = BALLBOT_INPUTS
);
