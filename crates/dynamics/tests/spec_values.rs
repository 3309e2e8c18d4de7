//! Every check value of docs/ballbot.md (5.1, 5.2) and docs/quadrotor.md (3.3, 3.4).

use rusttraj_dynamics::{Ballbot, Dynamics, Quadrotor};

/// `|got - want| <= tol * max(1, |want|)` for every component.
fn assert_close(got: &[f64], want: &[f64], tol: f64, what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= tol * w.abs().max(1.0),
            "{what}[{i}]: got {g:e}, want {w:e} (diff {:e})",
            (g - w).abs()
        );
    }
}

/// A check point: name, state, input, expected f.
type CheckPoint = (&'static str, [f64; 10], [f64; 3], [f64; 10]);

fn eval_f(model: &dyn Dynamics, x: &[f64], u: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; model.nx()];
    model.f(x, u, &mut out);
    out
}

#[test]
fn ballbot_test_points() {
    let m = Ballbot::default();
    let cases: [CheckPoint; 4] = [
        (
            "P1",
            [0.0; 10],
            [1.0, -0.5, 0.25],
            [
                0.0,
                1.8668582911410236,
                0.0,
                -1.0757564064170946,
                0.0,
                -6.213451161669146,
                0.0,
                3.9701197852948167,
                0.0,
                6.881139259962181,
            ],
        ),
        (
            "P2",
            [0.1, 0.0, -0.2, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0],
            [0.0; 3],
            [
                0.0,
                1.8725437691267381,
                0.0,
                -3.627133684985165,
                0.0,
                -0.3713291291849651,
                0.0,
                3.719801506651781,
                0.0,
                3.59580289850353,
            ],
        ),
        (
            "P3",
            [0.1, -0.3, -0.2, 0.4, 0.7, 1.1, 2.0, 3.0, -1.0, -2.0],
            [0.5, -1.0, 2.0],
            [
                -0.3,
                5.6573132994129445,
                0.4,
                -6.005188948656958,
                1.1,
                -13.601904069574221,
                3.0,
                12.253801083930375,
                -2.0,
                15.472897368151534,
            ],
        ),
        (
            "P4",
            [-0.4, 1.5, 0.5, -0.8, -2.5, 0.6, 8.0, -5.0, 24.0, 4.0],
            [-2.0, 1.5, 0.3],
            [
                1.5,
                -11.96866033976371,
                -0.8,
                8.080788885682532,
                0.6,
                -3.8219956712885104,
                -5.0,
                -3.7212975861691135,
                4.0,
                23.128850824041773,
            ],
        ),
    ];
    for (name, x, u, want) in cases {
        assert_close(&eval_f(&m, &x, &u), &want, 1e-12, name);
        // The Jacobian path returns the same f.
        let mut f = [0.0; 10];
        let mut jac = [0.0; 130];
        m.jacobian(&x, &u, &mut f, &mut jac);
        assert_close(&f, &want, 1e-12, name);
    }
}

#[test]
fn ballbot_intermediates_at_p3() {
    let m = Ballbot::default();
    let x = [0.1, -0.3, -0.2, 0.4, 0.7, 1.1, 2.0, 3.0, -1.0, -2.0];
    let mass = [
        [
            2.5139196576,
            0.0,
            0.49943873604794137,
            0.2993685935012064,
            -0.34137653068538876,
        ],
        [
            0.0,
            2.494188750502001,
            0.22887251692709631,
            0.34028500793380667,
            0.2866181082284321,
        ],
        [
            0.49943873604794137,
            0.22887251692709631,
            0.2818525757454428,
            0.09293716825111142,
            -0.03963655304776875,
        ],
        [
            0.2993685935012064,
            0.34028500793380667,
            0.09293716825111142,
            0.34956875,
            0.0,
        ],
        [
            -0.34137653068538876,
            0.2866181082284321,
            -0.03963655304776875,
            0.0,
            0.34956875,
        ],
    ];
    let s = [
        [1.3810679320049755, -0.6905339660024877, -0.6905339660024877],
        [0.13787673027342606, 1.3279414260132025, -1.0521879654663504],
        [
            -1.0724006253072798,
            -1.3669397823602734,
            -1.6009889937561286,
        ],
        [-1.153302113768854, -0.7402714425303921, 1.0495875834630168],
        [1.1552265573651987, -1.182442847836554, 0.3871658716067357],
    ];
    let got_m = m.mass_matrix(&x);
    let got_s = m.input_matrix(&x);
    for i in 0..5 {
        assert_close(&got_m[i], &mass[i], 1e-12, &format!("M row {i}"));
        assert_close(&got_s[i], &s[i], 1e-12, &format!("S row {i}"));
    }
    assert_close(&[m.energy(&x)], &[37.70639264799672], 1e-12, "T + V");
}

#[test]
fn ballbot_upright_linearisation() {
    let m = Ballbot::default();
    let mut f = [0.0; 10];
    let mut jac = [0.0; 130];
    m.jacobian(&[0.0; 10], &[0.0; 3], &mut f, &mut jac);
    let mut want = [0.0; 130];
    let nz = 13;
    for i in [0, 2, 4, 6, 8] {
        want[i * nz + i + 1] = 1.0;
    }
    want[nz] = 18.663604640312307;
    want[3 * nz + 2] = 18.627678836459022;
    want[7 * nz + 2] = -24.311773604790346;
    want[9 * nz] = 24.358661894926723;
    let b_rows: [(usize, [f64; 3]); 5] = [
        (
            1,
            [1.6594295921253541, -0.8297147960626771, -0.8297147960626771],
        ),
        (3, [0.0, 1.4343418752227932, -1.4343418752227932]),
        (
            5,
            [-8.284601548892192, -8.284601548892192, -8.284601548892192],
        ),
        (7, [0.0, -5.293493047059756, 5.293493047059756]),
        (
            9,
            [6.116568231077493, -3.0582841155387466, -3.0582841155387466],
        ),
    ];
    for (row, vals) in b_rows {
        want[row * nz + 10..row * nz + 13].copy_from_slice(&vals);
    }
    assert_close(&f, &[0.0; 10], 1e-15, "f at upright");
    assert_close(&jac, &want, 1e-12, "[A | B] at upright");
}

#[test]
fn quadrotor_hover_is_exact_equilibrium() {
    let q = Quadrotor::default();
    let fh = 0.546 * 9.81 / 4.0;
    assert_eq!(q.hover_thrust(), 1.3390650000000002);
    let f = eval_f(&q, &[0.0; 12], &[fh; 4]);
    assert!(f.iter().all(|v| *v == 0.0), "hover f = {f:?}");
}

#[test]
fn quadrotor_check_values() {
    let q = Quadrotor::default();
    let generic_x = [
        0.1, -0.2, 0.3, 0.1, -0.2, 0.3, 0.5, -0.4, 0.3, 0.2, -0.3, 0.4,
    ];
    let generic_f = [
        0.5,
        -0.4,
        0.3,
        0.12539223876011493,
        -0.338434616242139,
        0.3755373863761954,
        -1.517572183885504,
        -1.4646856951329923,
        -0.5226635504588959,
        -30.27689655172415,
        30.102758620689645,
        -28.453333333333347,
    ];
    assert_close(
        &eval_f(&q, &generic_x, &[1.0, 1.2, 1.4, 1.6]),
        &generic_f,
        1e-12,
        "generic",
    );
    let aggressive_x = [
        2.5, 1.0, 3.0, -0.6, 0.8, -1.2, 2.0, 3.0, -1.0, 1.5, -2.0, 3.0,
    ];
    let aggressive_f = [
        2.0,
        3.0,
        -1.0,
        5.212147437965254,
        0.04325619036574957,
        5.174762555247056,
        8.68344283370731,
        -4.069978547140712,
        -3.069875629353949,
        -42.93965517241379,
        -117.06465517241377,
        327.21333333333337,
    ];
    assert_close(
        &eval_f(&q, &aggressive_x, &[3.5, 0.2, 2.0, 0.7]),
        &aggressive_f,
        1e-12,
        "aggressive",
    );
}

#[test]
fn quadrotor_hover_linearisation() {
    let q = Quadrotor::default();
    let (nx, nz) = (12, 16);
    let mut f = [0.0; 12];
    let mut jac = [0.0; 12 * 16];
    q.jacobian(&[0.0; 12], &[q.hover_thrust(); 4], &mut f, &mut jac);
    let mut want = vec![0.0; nx * nz];
    for i in 0..6 {
        want[i * nz + i + 6] = 1.0;
    }
    want[6 * nz + 4] = 9.81;
    want[7 * nz + 3] = -9.81;
    let lx = 75.43103448275862;
    let cz = 71.13333333333334;
    for j in 0..4 {
        want[8 * nz + 12 + j] = 1.8315018315018314;
        want[11 * nz + 12 + j] = if j % 2 == 0 { cz } else { -cz };
    }
    want[9 * nz + 13] = lx;
    want[9 * nz + 15] = -lx;
    want[10 * nz + 12] = -lx;
    want[10 * nz + 14] = lx;
    assert_close(&jac, &want, 1e-12, "[A | B] at hover");
}
