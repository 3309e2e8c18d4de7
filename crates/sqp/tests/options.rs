//! Setting options by name, validation and error messages.

use rusttraj_sqp::{
    Convexification, Globalization, HessianMode, OptionValue, SqpError, SqpSettings, SqpSolver,
    Status,
};

#[test]
fn defaults() {
    let s = SqpSettings::default();
    assert_eq!(s.max_iter, 1000);
    assert_eq!(s.tol, 1e-6);
    assert_eq!(s.hessian, HessianMode::Exact);
    assert_eq!(s.convexification, Convexification::Augmented);
    assert_eq!(s.globalization, Globalization::Funnel);
    assert!(s.second_order_correction);
    assert_eq!(s.qp_active_set_changes, 40);
    assert_eq!(s.qp_elastic_active_set_changes, 15);
    assert!(s.validate().is_ok());
}

#[test]
fn options_are_set_by_name() {
    let mut s = SqpSettings::default();
    s.set_option("max_iter", 50.into()).unwrap();
    s.set_option("tol", 1e-8.into()).unwrap();
    s.set_option("hessian", "bfgs".into()).unwrap();
    s.set_option("globalization", "merit".into()).unwrap();
    s.set_option("convexification", "gershgorin".into())
        .unwrap();
    s.set_option("second_order_correction", false.into())
        .unwrap();
    // Integers for real options and integral floats for integer options.
    s.set_option("penalty_init", 10.into()).unwrap();
    s.set_option("qp_max_iter", OptionValue::Float(300.0))
        .unwrap();
    assert_eq!(s.max_iter, 50);
    assert_eq!(s.tol, 1e-8);
    assert_eq!(s.hessian, HessianMode::Bfgs);
    assert_eq!(s.globalization, Globalization::Merit);
    assert_eq!(s.convexification, Convexification::Gershgorin);
    assert!(!s.second_order_correction);
    assert_eq!(s.penalty_init, 10.0);
    assert_eq!(s.qp_max_iter, 300);
    s.set_option("qp_elastic_active_set_changes", 4.into())
        .unwrap();
    assert_eq!(s.qp_elastic_active_set_changes, 4);
    for &name in SqpSettings::OPTION_NAMES {
        let mut t = SqpSettings::default();
        let err = t
            .set_option(name, OptionValue::Str("?".into()))
            .unwrap_err();
        assert!(err.to_string().contains(name), "{err}");
    }
}

#[test]
fn unknown_option_lists_the_allowed_names() {
    let err = SqpSettings::default()
        .set_option("max_iters", 5.into())
        .unwrap_err();
    assert!(matches!(&err, SqpError::UnknownOption { name, .. } if name == "max_iters"));
    let msg = err.to_string();
    assert!(msg.contains("'max_iters'"), "{msg}");
    for name in SqpSettings::OPTION_NAMES {
        assert!(msg.contains(name), "{msg}");
    }
}

#[test]
fn invalid_values_name_the_option_and_the_allowed_values() {
    let mut s = SqpSettings::default();
    let cases: [(&str, OptionValue, &str); 10] = [
        ("hessian", "newton".into(), "\"exact\" or \"bfgs\""),
        (
            "globalization",
            "sl1qp".into(),
            "\"funnel\", \"merit\", \"filter\" or \"trust_region\"",
        ),
        (
            "convexification",
            1.into(),
            "\"augmented\", \"inertia\", \"gershgorin\" or \"kkt_inertia\"",
        ),
        ("tol", (-1.0).into(), "a finite number > 0"),
        ("tol", "small".into(), "a finite number > 0"),
        ("max_iter", (-3).into(), "an integer >= 0"),
        ("max_iter", 2.5.into(), "an integer >= 0"),
        ("armijo", 0.7.into(), "a number in (0, 0.5)"),
        ("qp_active_set_changes", (-1).into(), "an integer >= 0"),
        (
            "qp_elastic_active_set_changes",
            1.5.into(),
            "an integer >= 0",
        ),
    ];
    for (name, value, allowed) in cases {
        let err = s.set_option(name, value.clone()).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains(&format!("'{name}'")) && msg.contains(allowed),
            "{msg}"
        );
        assert!(matches!(err, SqpError::InvalidOption { name: n, .. } if n == name));
    }
    // Failed calls leave the settings unchanged.
    assert_eq!(s, SqpSettings::default());
}

#[test]
fn validate_names_the_bad_field() {
    let s = SqpSettings {
        delta_decrease: 2.0,
        ..SqpSettings::default()
    };
    let err = s.validate().unwrap_err();
    assert!(
        matches!(
            err,
            SqpError::InvalidOption {
                name: "delta_decrease",
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("a number in (0, 1)"));
    assert!(SqpSolver::new(s).is_err());
    let s = SqpSettings {
        penalty_max: 0.5,
        ..SqpSettings::default()
    };
    assert!(matches!(
        s.validate(),
        Err(SqpError::InvalidOption {
            name: "penalty_max",
            ..
        })
    ));
}

#[test]
fn status_names() {
    assert_eq!(Status::Solved.to_string(), "solved");
    assert_eq!(Status::IterationLimit.as_str(), "iteration_limit");
    assert_eq!(Status::Infeasible.as_str(), "infeasible");
    assert_eq!(Status::NumericalFailure.as_str(), "numerical_failure");
    assert_eq!(Status::Interrupted.as_str(), "interrupted");
}
