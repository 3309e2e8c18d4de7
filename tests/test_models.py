"""The models from Python: spec check values, derivatives, physical properties, errors."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import rusttraj as rt


def assert_spec_close(got, want, tol=1e-12):
    got, want = np.asarray(got), np.asarray(want)
    assert got.shape == want.shape
    assert np.all(np.abs(got - want) <= tol * np.maximum(1.0, np.abs(want))), got - want


BALLBOT_POINTS = [
    (
        [0] * 10,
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
        [0.1, 0, -0.2, 0, 0.3, 0, 0, 0, 0, 0],
        [0, 0, 0],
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
]


def test_ballbot_dimensions_and_names(ballbot):
    assert (ballbot.nx, ballbot.nu) == (10, 3)
    assert ballbot.state_names[:4] == ["phi_r", "dphi_r", "phi_p", "dphi_p"]
    assert ballbot.input_names == ["tau1", "tau2", "tau3"]
    assert ballbot.params["m_t"] == 18.66


@pytest.mark.parametrize("x, u, want", BALLBOT_POINTS)
def test_ballbot_check_values(ballbot, x, u, want):
    assert_spec_close(ballbot.f(x, u), want)


def test_ballbot_batched_equals_single(ballbot):
    xs = np.array([p[0] for p in BALLBOT_POINTS], dtype=float)
    us = np.array([p[1] for p in BALLBOT_POINTS], dtype=float)
    assert_spec_close(ballbot.f(xs, us), [p[2] for p in BALLBOT_POINTS])
    a, b = ballbot.jacobians(xs, us)
    assert a.shape == (4, 10, 10) and b.shape == (4, 10, 3)
    a2, b2 = ballbot.jacobians(xs[2], us[2])
    np.testing.assert_array_equal(a[2], a2)
    np.testing.assert_array_equal(b[2], b2)


def test_ballbot_upright_linearisation(ballbot):
    a, b = ballbot.jacobians(np.zeros(10), np.zeros(3))
    assert a[1, 0] == pytest.approx(18.663604640312307, rel=1e-12)
    assert a[3, 2] == pytest.approx(18.627678836459022, rel=1e-12)
    assert a[7, 2] == pytest.approx(-24.311773604790346, rel=1e-12)
    assert a[9, 0] == pytest.approx(24.358661894926723, rel=1e-12)
    assert_spec_close(b[5], [-8.284601548892192] * 3)
    assert_spec_close(b[9], [6.116568231077493, -3.0582841155387466, -3.0582841155387466])
    eig = np.sort(np.linalg.eigvals(a).real)
    assert_spec_close(
        eig[[0, 1, -2, -1]],
        [-4.320139423712192, -4.315979475907992, 4.315979475907992, 4.320139423712192],
        1e-10,
    )
    # controllable, and an LQR with Q = R = I stabilises it (closed-loop max Re ~ -1.00)
    ctrb = np.hstack([np.linalg.matrix_power(a, k) @ b for k in range(10)])
    assert np.linalg.matrix_rank(ctrb) == 10
    from scipy.linalg import solve_continuous_are

    s = solve_continuous_are(a, b, np.eye(10), np.eye(3))
    k = b.T @ s
    assert np.max(np.linalg.eigvals(a - b @ k).real) == pytest.approx(-1.00, abs=0.01)


def test_quadrotor_check_values(quadrotor):
    assert (quadrotor.nx, quadrotor.nu) == (12, 4)
    assert quadrotor.hover_thrust == 1.3390650000000002
    assert np.all(quadrotor.f(np.zeros(12), [quadrotor.hover_thrust] * 4) == 0.0)
    generic = quadrotor.f(
        [0.1, -0.2, 0.3, 0.1, -0.2, 0.3, 0.5, -0.4, 0.3, 0.2, -0.3, 0.4], [1.0, 1.2, 1.4, 1.6]
    )
    assert_spec_close(
        generic,
        [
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
        ],
    )
    aggressive = quadrotor.f(
        [2.5, 1.0, 3.0, -0.6, 0.8, -1.2, 2.0, 3.0, -1.0, 1.5, -2.0, 3.0], [3.5, 0.2, 2.0, 0.7]
    )
    assert_spec_close(
        aggressive,
        [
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
        ],
    )


def test_quadrotor_hover_linearisation(quadrotor):
    a, b = quadrotor.jacobians(np.zeros(12), [quadrotor.hover_thrust] * 4)
    want_a = np.zeros((12, 12))
    want_a[range(6), range(6, 12)] = 1.0
    want_a[6, 4], want_a[7, 3] = 9.81, -9.81
    assert_spec_close(a, want_a)
    assert_spec_close(b[8], [1.8315018315018314] * 4)
    assert_spec_close(b[9], [0, 75.43103448275862, 0, -75.43103448275862])
    assert_spec_close(b[10], [-75.43103448275862, 0, 75.43103448275862, 0])
    assert_spec_close(
        b[11], [71.13333333333334, -71.13333333333334, 71.13333333333334, -71.13333333333334]
    )


@pytest.mark.parametrize("model_cls", [rt.Ballbot, rt.Quadrotor])
def test_derivatives_match_central_differences(model_cls, rng):
    m = model_cls()
    nx, nu = m.nx, m.nu
    h = 1e-6
    for _ in range(5):
        x, u, lam = rng.uniform(-1.2, 1.2, nx), rng.uniform(-1.2, 1.2, nu), rng.normal(size=nx)
        a, b = m.jacobians(x, u)
        jac = np.hstack([a, b])
        z = np.concatenate([x, u])
        fd = np.empty_like(jac)
        for j in range(nx + nu):
            dz = np.zeros(nx + nu)
            dz[j] = h
            fd[:, j] = (m.f(*np.split(z + dz, [nx])) - m.f(*np.split(z - dz, [nx]))) / (2 * h)
        np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-6)
        hess = m.hessian(x, u, lam)
        np.testing.assert_array_equal(hess, hess.T)
        fdh = np.empty_like(hess)
        for j in range(nx + nu):
            dz = np.zeros(nx + nu)
            dz[j] = h
            gp = lam @ np.hstack(m.jacobians(*np.split(z + dz, [nx])))
            gm = lam @ np.hstack(m.jacobians(*np.split(z - dz, [nx])))
            fdh[:, j] = (gp - gm) / (2 * h)
        np.testing.assert_allclose(hess, fdh, rtol=1e-6, atol=1e-6)


# Ballbot physical properties (docs/ballbot.md 5.3).


def test_mass_matrix_symmetric_positive_definite(ballbot, rng):
    smallest = np.inf
    for _ in range(2000):
        x = np.zeros(10)
        x[[0, 2]] = rng.uniform(-1.2, 1.2, 2)
        x[4] = rng.uniform(-np.pi, np.pi)
        x[[1, 3, 5, 7, 9]] = rng.uniform(-10, 10, 5)
        m = ballbot.mass_matrix(x)
        assert np.max(np.abs(m - m.T)) <= 1e-15
        smallest = min(smallest, np.linalg.eigvalsh(m).min())
    assert 0.0117 * 0.99 < smallest


def test_mass_matrix_and_input_matrix_at_p3(ballbot):
    x = [0.1, -0.3, -0.2, 0.4, 0.7, 1.1, 2.0, 3.0, -1.0, -2.0]
    assert ballbot.mass_matrix(x)[0, 2] == pytest.approx(0.49943873604794137, rel=1e-12)
    assert ballbot.input_matrix(x)[4, 1] == pytest.approx(-1.182442847836554, rel=1e-12)
    assert ballbot.energy(x) == pytest.approx(37.70639264799672, rel=1e-12)


def test_energy_is_conserved_without_input(ballbot):
    x0 = np.array([0.02, 0.3, -0.03, -0.2, 0.4, 1.5, 0, 2, 0, -1], dtype=float)
    zero = np.zeros(3)

    def tilt(_t, x):
        return max(abs(x[0]), abs(x[2])) - 1.0

    tilt.terminal = True
    sol = solve_ivp(
        lambda _t, x: ballbot.f(x, zero),
        (0, 2.0),
        x0,
        method="DOP853",
        rtol=1e-12,
        atol=1e-12,
        events=tilt,
    )
    assert sol.status == 1, "the torso falls to 1 rad of tilt"
    assert sol.t[-1] == pytest.approx(0.669, abs=0.005)
    energy = np.array([ballbot.energy(x) for x in sol.y.T])
    assert energy[0] == pytest.approx(37.19, abs=0.01)
    assert np.max(np.abs(energy - energy[0])) < 1e-11


def test_power_balance_with_inputs(ballbot):
    x0 = np.array([0.02, 0.3, -0.03, -0.2, 0.4, 1.5, 0, 2, 0, -1], dtype=float)

    def u_of(t):
        return np.array([0.5 * np.sin(3 * t), -0.4 * np.cos(2 * t), 0.3])

    def rhs(t, s):
        x = s[:10]
        return np.append(ballbot.f(x, u_of(t)), ballbot.motor_power(x, u_of(t)))

    sol = solve_ivp(rhs, (0, 0.8), np.append(x0, 0.0), method="DOP853", rtol=1e-12, atol=1e-12)
    work = sol.y[10, -1]
    delta_e = ballbot.energy(sol.y[:10, -1]) - ballbot.energy(x0)
    assert abs(work) > 0.1, "the inputs do real work"
    assert delta_e == pytest.approx(work, abs=1e-10)


def test_ballbot_falls_forward_while_the_ball_rolls_back(ballbot):
    x0 = np.zeros(10)
    x0[2] = 0.05
    sol = solve_ivp(
        lambda _t, x: ballbot.f(x, np.zeros(3)),
        (0, 0.4),
        x0,
        method="DOP853",
        rtol=1e-10,
        atol=1e-10,
    )
    pitch, ball_x = sol.y[2, -1], 0.125 * sol.y[6, -1]
    assert pitch == pytest.approx(0.145, abs=0.002)
    assert ball_x == pytest.approx(-0.015, abs=0.002)


def test_parameter_overrides(ballbot):
    heavy = rt.Ballbot(params={"m_t": 20.0, "l": 0.21})
    assert heavy.params["m_t"] == 20.0 and heavy.params["l"] == 0.21
    x, u = [0.1, -0.3, -0.2, 0.4, 0.7, 1.1, 2.0, 3.0, -1.0, -2.0], [0.5, -1.0, 2.0]
    assert not np.allclose(heavy.f(x, u), ballbot.f(x, u))


@pytest.mark.parametrize(
    "call, exc, words",
    [
        (lambda m: m.f(np.zeros(9), np.zeros(3)), ValueError, ["x", "(10,)", "(K, 10)"]),
        (lambda m: m.f(np.zeros(10), np.zeros(4)), ValueError, ["u", "(3,)"]),
        (lambda m: m.f(np.zeros((4, 10)), np.zeros((3, 3))), ValueError, ["u", "4 rows"]),
        (lambda m: m.f([np.nan] + [0.0] * 9, np.zeros(3)), ValueError, ["x", "finite"]),
        (lambda m: m.f([np.inf] + [0.0] * 9, np.zeros(3)), ValueError, ["x", "finite"]),
        (lambda m: m.f(["a"] * 10, np.zeros(3)), TypeError, ["x", "real numbers"]),
        (lambda m: m.jacobians(np.zeros((2, 2, 10)), np.zeros(3)), ValueError, ["x"]),
        (lambda m: m.hessian(np.zeros(10), np.zeros(3), np.zeros(3)), ValueError, ["lam", "(10,)"]),
    ],
)
def test_bad_input_names_the_argument(ballbot, call, exc, words):
    with pytest.raises(exc) as info:
        call(ballbot)
    for w in words:
        assert w in str(info.value)


def test_bad_parameters():
    with pytest.raises(ValueError, match="unknown parameter 'mass'.*m_t"):
        rt.Ballbot(params={"mass": 1.0})
    with pytest.raises(ValueError, match="'m'.*positive"):
        rt.Quadrotor(params={"m": -1.0})
    with pytest.raises(TypeError, match="params"):
        rt.Ballbot(params={"m_t": "heavy"})
