"""Property-based stress test of the public entry points: random shapes, dtypes, NaN/inf
and sizes. Every call either returns, or raises a clean exception (ValueError, TypeError,
MemoryError, OverflowError) naming what was wrong; solver trouble is a status. A
PanicException (a BaseException) or an abort fails the run."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import rusttraj as rt

CLEAN = (ValueError, TypeError, MemoryError, OverflowError)
STRESS = settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)

SPECIAL = st.sampled_from([0.0, -0.0, 1.0, -1.0, 1e308, -1e308, 1e-308, np.nan, np.inf, -np.inf])
FLOATS = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64), SPECIAL)
DTYPES = st.sampled_from([np.float64, np.float32, np.int64, np.int8, np.bool_, np.complex128])


def arrays(widths: tuple[int, ...]) -> st.SearchStrategy:
    """Arrays of random dtype, with shapes near the right ones (`widths` are the sizes a
    dimension should have) and random values including NaN and inf."""
    dim = st.one_of(st.sampled_from(widths), st.integers(0, 5))
    shape = st.one_of(
        st.tuples(dim),
        st.tuples(st.integers(0, 4), dim),
        st.tuples(st.integers(0, 2), dim, dim),
        st.just(()),
    )

    def build(dtype: type, shp: tuple[int, ...]) -> st.SearchStrategy:
        if dtype is np.bool_:
            elements = st.booleans()
        elif np.issubdtype(dtype, np.integer):
            info = np.iinfo(dtype)
            elements = st.integers(int(info.min), int(info.max))
        elif dtype is np.complex128:
            elements = st.complex_numbers(allow_nan=True, allow_infinity=True)
        else:
            width = 32 if dtype is np.float32 else 64
            elements = st.floats(allow_nan=True, allow_infinity=True, width=width)
        return hnp.arrays(dtype, shp, elements=elements)

    plain = st.tuples(DTYPES, shape).flatmap(lambda ds: build(*ds))
    other = st.sampled_from([None, "x", [1.0, "a"], [[1.0], [1.0, 2.0]], object()])
    return st.one_of(plain, plain, plain, other)


def call(fn, *args, **kwargs):
    """Calls `fn`; a clean exception is fine, anything else propagates and fails."""
    try:
        return fn(*args, **kwargs)
    except CLEAN as exc:
        assert str(exc), f"{type(exc).__name__} without a message"
        return None


@pytest.fixture(scope="module")
def plan():
    return rt.solve(rt.tasks.ballbot("goto"), scheme="hermite_simpson", nodes=12)


@pytest.fixture(scope="module")
def transcription(plan):
    return plan.transcription


MODELS = [rt.Ballbot(), rt.Quadrotor()]


@STRESS
@given(
    index=st.integers(0, 1),
    x=arrays((10, 12)),
    u=arrays((3, 4)),
    lam=arrays((10, 12)),
)
def test_model_evaluations(index, x, u, lam):
    m = MODELS[index]
    for out in (call(m.f, x, u), call(m.jacobians, x, u), call(m.hessian, x, u, lam)):
        if out is not None:
            for part in out if isinstance(out, tuple) else (out,):
                assert part.dtype == np.float64
    call(m.position, x)
    if isinstance(m, rt.Ballbot):
        call(m.mass_matrix, x)
        call(m.energy, x)
        call(m.motor_power, x, u)


PARAM_NAMES = st.sampled_from(["m_t", "r_b", "g", "m", "L", "nope", ""])
PARAM_VALUES = st.one_of(FLOATS, st.integers(-(2**70), 2**70), st.just("1.0"), st.none())


@STRESS
@given(
    index=st.integers(0, 1),
    params=st.one_of(st.dictionaries(PARAM_NAMES, PARAM_VALUES, max_size=3), st.just([1])),
)
def test_model_parameters(index, params):
    cls = (rt.Ballbot, rt.Quadrotor)[index]
    model = call(cls, params=params)
    if model is not None:
        values = np.array(list(model.params.values()))
        assert np.all(np.isfinite(values)) and np.all(values > 0)
        out = call(model.f, np.full(model.nx, 0.1), np.ones(model.nu))
        assert out is not None and np.all(np.isfinite(out)), "accepted parameters overflow f"


@STRESS
@given(
    x_init=arrays((10,)),
    x_goal=arrays((10,)),
    q=arrays((10,)),
    r=arrays((3,)),
    t_bounds=st.one_of(st.tuples(FLOATS, FLOATS), arrays((2,))),
    obstacles=st.one_of(st.lists(st.tuples(FLOATS, FLOATS, FLOATS), max_size=2), arrays((3,))),
    state_bounds=st.one_of(st.none(), st.tuples(arrays((10,)), arrays((10,))), arrays((10,))),
    clearance=st.one_of(st.none(), FLOATS),
    terminal=st.sampled_from(["constraint", "bounds", "soft", 3]),
    t_init=st.one_of(st.none(), FLOATS),
)
def test_problem_construction(
    x_init, x_goal, q, r, t_bounds, obstacles, state_bounds, clearance, terminal, t_init
):
    prob = call(
        rt.Problem,
        rt.Ballbot(),
        x_init,
        x_goal,
        q,
        r,
        t_bounds=t_bounds,
        obstacles=obstacles,
        state_bounds=state_bounds,
        clearance=clearance,
        terminal=terminal,
        t_init=t_init,
    )
    if prob is not None:
        tr = call(prob.transcribe, "trapezoidal", 3)
        assert tr is not None, "a Problem that was accepted must transcribe"


def mostly(valid: st.SearchStrategy, invalid: st.SearchStrategy) -> st.SearchStrategy:
    """`valid` four times in five, so that most examples reach the solver."""
    return st.one_of(valid, valid, valid, valid, invalid)


@STRESS
@given(
    task=mostly(
        st.sampled_from(["goto", "one_obstacle", "two_obstacles_bounds"]),
        st.sampled_from(["slalom", "", "GOTO"]),
    ),
    scheme=mostly(
        st.sampled_from(["euler", "trapezoidal", "hermite_simpson"]),
        st.sampled_from(["rk4", None, 3]),
    ),
    nodes=mostly(
        st.integers(2, 6),
        st.sampled_from([-1, 0, 1, 10**12, 2**62, 2**64, 10**40, True, 3.0, "5", None]),
    ),
    solver=mostly(st.sampled_from(["ipopt", "sqp"]), st.sampled_from(["snopt", None])),
    init=mostly(st.sampled_from(["zero", "linear"]), st.sampled_from(["random", None, 0])),
    tol=mostly(st.sampled_from([1e-6, 1e-3, 1e-10]), st.one_of(st.just("1e-6"), FLOATS)),
    max_iter=mostly(st.integers(1, 4), st.sampled_from([0, -5, 2.5, None, True, 2**70])),
    options=mostly(
        st.just({}),
        st.dictionaries(
            st.sampled_from(["hessian", "max_wall_time", "tol", "no_such_option"]),
            st.one_of(FLOATS, st.sampled_from(["bfgs", "exact", "x"]), st.booleans()),
            max_size=2,
        ),
    ),
)
def test_solve_arguments(task, scheme, nodes, solver, init, tol, max_iter, options):
    prob = call(rt.tasks.ballbot, task)
    if prob is None:
        return
    kwargs = dict(scheme=scheme, nodes=nodes, solver=solver, init=init, tol=tol)
    sol = call(rt.solve, prob, max_iter=max_iter, options=options, **kwargs)
    if sol is not None:
        assert isinstance(sol.status, str) and isinstance(sol.success, bool)
        assert sol.y.shape == (sol.transcription.n,)
        call(sol.interpolate, np.array([0.0, np.inf, -1.0]))


@STRESS
@given(
    y=arrays((157,)),
    out=arrays((157, 120)),
    lam=arrays((120,)),
    factor=st.one_of(FLOATS, st.just("1")),
    alias=st.booleans(),
)
def test_transcription_callbacks(transcription, y, out, lam, factor, alias):
    tr = transcription
    if alias and isinstance(y, np.ndarray):
        out = y
    for method in (tr.gradient, tr.constraints, tr.jacobian_values):
        call(method, y, out)
    call(tr.hessian_values, y, factor, lam, out)
    for method in (
        tr.objective,
        tr.row_violations,
        tr.variable_violations,
        tr.max_defect,
        tr.terminal_error,
    ):
        call(method, y)


@STRESS
@given(t=arrays((1, 4)), scalar=FLOATS)
def test_interpolate(plan, t, scalar):
    for times in (t, scalar):
        out = call(plan.interpolate, times)
        if out is not None:
            x, u = out
            assert x.shape[1:] == (10,) and u.shape[1:] == (3,)
            assert np.all(np.isfinite(x)) and np.all(np.isfinite(u))


@settings(STRESS, max_examples=25)
@given(
    Q=st.one_of(st.none(), arrays((10,))),
    R=st.one_of(st.none(), arrays((3,))),
    x0=st.one_of(st.none(), arrays((10,))),
    noise=st.one_of(st.none(), FLOATS, arrays((10,))),
    t_final=st.one_of(st.none(), st.sampled_from([np.nan, np.inf, -1.0, 0.0, 1e-9, 2.0, 5.0])),
    samples=st.one_of(st.integers(-2, 50), st.just(2.5)),
    saturate=st.booleans(),
)
def test_tvlqr_and_simulate(plan, Q, R, x0, noise, t_final, samples, saturate):
    ctrl = call(rt.tvlqr, plan, Q=Q, R=R)
    if ctrl is not None:
        assert isinstance(ctrl.status, str)
    kwargs = dict(x0=x0, noise=noise, seed=0, t_final=t_final, samples=samples)
    sim = call(rt.simulate, plan, ctrl, saturate=saturate, control_rate=50.0, **kwargs)
    if sim is not None:
        assert isinstance(sim.status, str)


USER_F = [
    lambda x, u: x,
    lambda x, u: x * u[0],
    lambda x, u: x[:1],
    lambda x, u: 1 / x,
    lambda x, u: "not an expression",
]


@settings(STRESS, max_examples=30)
@given(
    nx=st.one_of(st.integers(-1, 4), st.sampled_from([10**12, 2.5, None])),
    nu=st.one_of(st.integers(-1, 3), st.sampled_from([2**70, "1"])),
    which=st.integers(0, len(USER_F) - 1),
    x=arrays((1, 2, 3, 4)),
    u=arrays((1, 2, 3)),
)
def test_user_models(nx, nu, which, x, u):
    pytest.importorskip("casadi")
    model = call(rt.Model.from_casadi, USER_F[which], nx, nu)
    if model is not None:
        out = call(model.f, x, u)
        if out is not None:
            assert out.dtype == np.float64 and out.shape[-1] == model.nx
        call(model.jacobians, x, u)
