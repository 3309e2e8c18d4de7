//! Parameter overrides outside a plausible range (a factor 1e3 around the default) are
//! rejected with the range; at the edges of the range `f` stays finite.

use rusttraj_dynamics::{
    Ballbot, BallbotParams, Dynamics, ParamError, Parameters, Quadrotor, QuadrotorParams,
};

#[test]
fn overflowing_parameters_are_rejected_with_their_range() {
    let err = Ballbot::with_overrides(&[("m_t", 1e308)]).unwrap_err();
    assert!(
        matches!(err, ParamError::Implausible { ref name, .. } if name == "m_t"),
        "{err}"
    );
    let msg = err.to_string();
    assert!(
        msg.contains("'m_t'") && msg.contains("[1.866e-2, 1.866e4]"),
        "{msg}"
    );
    assert!(Quadrotor::with_overrides(&[("m", 1e-300)]).is_err());
    assert!(Ballbot::with_overrides(&[("m_t", 18.66e3)]).is_ok());
}

#[test]
fn f_is_finite_at_the_edges_of_the_plausible_range() {
    let x = [0.1, -0.3, -0.2, 0.4, 0.7, 1.1, 2.0, 3.0, -1.0, -2.0];
    let u = [0.5, -1.0, 2.0];
    for name in BallbotParams::NAMES {
        let default = BallbotParams::default().get(name).unwrap();
        for factor in [1e-3, 1e3] {
            let m = Ballbot::with_overrides(&[(name, default * factor)]).unwrap();
            let mut f = [0.0; 10];
            m.f(&x, &u, &mut f);
            assert!(f.iter().all(|v| v.is_finite()), "{name} x {factor}: {f:?}");
        }
    }
    let xq = [
        0.1, -0.2, 0.3, 0.1, -0.2, 0.3, 0.5, -0.4, 0.3, 0.2, -0.3, 0.4,
    ];
    for name in QuadrotorParams::NAMES {
        let default = QuadrotorParams::default().get(name).unwrap();
        for factor in [1e-3, 1e3] {
            let m = Quadrotor::with_overrides(&[(name, default * factor)]).unwrap();
            let mut f = [0.0; 12];
            m.f(&xq, &[1.0, 1.2, 1.4, 1.6], &mut f);
            assert!(f.iter().all(|v| v.is_finite()), "{name} x {factor}: {f:?}");
        }
    }
}
