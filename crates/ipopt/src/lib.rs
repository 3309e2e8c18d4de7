//! IPOPT on an [`Nlp`] through IPOPT's C interface (`IpStdCInterface.h`, IPOPT 3.14),
//! from a `libipopt` shared library loaded at run time.
//!
//! No IPOPT build is linked in: [`IpoptLibrary::load`] opens whichever `libipopt` the
//! caller names (for example the one a Python wheel ships), so the same driver can run
//! different IPOPT builds on the same NLP. Every callback writes straight into IPOPT's
//! arrays through the [`Nlp`] methods; the NLP's own per-point cache makes the objective,
//! constraints and derivatives at one point share their node evaluations.

use libloading::Library;
use rusttraj_transcription::Nlp;
use std::ffi::{c_char, c_int, c_void, CString};
use std::fmt;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Arc;
use std::time::{Duration, Instant};

type Index = c_int;
type Number = f64;
type Problem = *mut c_void;

type EvalF = unsafe extern "C" fn(Index, *const Number, bool, *mut Number, *mut c_void) -> bool;
type EvalGradF = unsafe extern "C" fn(Index, *const Number, bool, *mut Number, *mut c_void) -> bool;
type EvalG =
    unsafe extern "C" fn(Index, *const Number, bool, Index, *mut Number, *mut c_void) -> bool;
type EvalJacG = unsafe extern "C" fn(
    Index,
    *const Number,
    bool,
    Index,
    Index,
    *mut Index,
    *mut Index,
    *mut Number,
    *mut c_void,
) -> bool;
type EvalH = unsafe extern "C" fn(
    Index,
    *const Number,
    bool,
    Number,
    Index,
    *const Number,
    bool,
    Index,
    *mut Index,
    *mut Index,
    *mut Number,
    *mut c_void,
) -> bool;
type IntermediateCb = unsafe extern "C" fn(
    Index,
    Index,
    Number,
    Number,
    Number,
    Number,
    Number,
    Number,
    Number,
    Number,
    Index,
    *mut c_void,
) -> bool;

type CreateFn = unsafe extern "C" fn(
    Index,
    *mut Number,
    *mut Number,
    Index,
    *mut Number,
    *mut Number,
    Index,
    Index,
    Index,
    EvalF,
    EvalG,
    EvalGradF,
    EvalJacG,
    EvalH,
) -> Problem;
type FreeFn = unsafe extern "C" fn(Problem);
type StrOptionFn = unsafe extern "C" fn(Problem, *const c_char, *const c_char) -> bool;
type NumOptionFn = unsafe extern "C" fn(Problem, *const c_char, Number) -> bool;
type IntOptionFn = unsafe extern "C" fn(Problem, *const c_char, Index) -> bool;
type SetIntermediateFn = unsafe extern "C" fn(Problem, IntermediateCb) -> bool;
type SolveFn = unsafe extern "C" fn(
    Problem,
    *mut Number,
    *mut Number,
    *mut Number,
    *mut Number,
    *mut Number,
    *mut Number,
    *mut c_void,
) -> c_int;

/// A failure to load a library, to pass an option, or to set up a problem.
#[derive(Debug, Clone, PartialEq)]
pub struct IpoptError(pub String);

impl fmt::Display for IpoptError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for IpoptError {}

/// A `libipopt` opened at run time, with the C-interface functions the driver uses.
pub struct IpoptLibrary {
    path: String,
    create: CreateFn,
    free: FreeFn,
    str_option: StrOptionFn,
    num_option: NumOptionFn,
    int_option: IntOptionFn,
    set_intermediate: SetIntermediateFn,
    solve: SolveFn,
    // Kept last so the function pointers above never outlive the library.
    _lib: Library,
}

impl fmt::Debug for IpoptLibrary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "IpoptLibrary({})", self.path)
    }
}

impl IpoptLibrary {
    /// Opens the shared library at `path` and looks up IPOPT's C interface in it.
    pub fn load(path: &str) -> Result<Self, IpoptError> {
        // SAFETY: loading runs the library's initialisers; a libipopt's are IPOPT's own.
        let lib = unsafe { Library::new(path) }
            .map_err(|e| IpoptError(format!("library: cannot open {path}: {e}")))?;
        fn symbol<T: Copy>(lib: &Library, path: &str, name: &str) -> Result<T, IpoptError> {
            // SAFETY: each name is looked up with the signature of IpStdCInterface.h.
            unsafe { lib.get::<T>(name.as_bytes()) }
                .map(|s| *s)
                .map_err(|_| {
                    IpoptError(format!(
                        "library: {path} has no {name}; expected a libipopt with IPOPT's C \
                         interface (3.14)"
                    ))
                })
        }
        Ok(IpoptLibrary {
            create: symbol(&lib, path, "CreateIpoptProblem")?,
            free: symbol(&lib, path, "FreeIpoptProblem")?,
            str_option: symbol(&lib, path, "AddIpoptStrOption")?,
            num_option: symbol(&lib, path, "AddIpoptNumOption")?,
            int_option: symbol(&lib, path, "AddIpoptIntOption")?,
            set_intermediate: symbol(&lib, path, "SetIntermediateCallback")?,
            solve: symbol(&lib, path, "IpoptSolve")?,
            path: path.to_string(),
            _lib: lib,
        })
    }

    /// The path the library was opened from.
    pub fn path(&self) -> &str {
        &self.path
    }
}

/// The value of an IPOPT option: IPOPT has string, integer and real options.
#[derive(Debug, Clone, PartialEq)]
pub enum OptionValue {
    Str(String),
    Int(i32),
    Num(f64),
}

impl fmt::Display for OptionValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OptionValue::Str(s) => write!(f, "{s:?}"),
            OptionValue::Int(i) => write!(f, "{i}"),
            OptionValue::Num(x) => write!(f, "{x:?}"),
        }
    }
}

impl OptionValue {
    /// The values to offer IPOPT for this one, in order: a number also in the other
    /// number type (IPOPT has separate integer and real options and accepts only the
    /// option's own), a string as it is.
    fn candidates(&self) -> Vec<OptionValue> {
        match self {
            OptionValue::Int(i) => vec![self.clone(), OptionValue::Num(f64::from(*i))],
            OptionValue::Num(x) if x.fract() == 0.0 && x.abs() < f64::from(Index::MAX) => {
                vec![self.clone(), OptionValue::Int(*x as Index)]
            }
            _ => vec![self.clone()],
        }
    }
}

/// What one solve returns.
#[derive(Debug, Clone)]
pub struct IpoptResult {
    /// IPOPT's `ApplicationReturnStatus` code (0: solve succeeded).
    pub status: i32,
    /// Whether the `keep_going` callback stopped the solve.
    pub stopped_by_caller: bool,
    pub y: Vec<f64>,
    pub objective: f64,
    /// Constraint multipliers and bound multipliers, in IPOPT's signs.
    pub lambda: Vec<f64>,
    pub z_lo: Vec<f64>,
    pub z_hi: Vec<f64>,
    /// The last iteration count IPOPT reported.
    pub iterations: usize,
    pub timings: Timings,
}

/// IPOPT's `ApplicationReturnStatus` codes and the names rusttraj reports for them.
pub const STATUS_NAMES: [(i32, &str); 20] = [
    (0, "solve_succeeded"),
    (1, "solved_to_acceptable_level"),
    (2, "infeasible_problem_detected"),
    (3, "search_direction_becomes_too_small"),
    (4, "diverging_iterates"),
    (5, "user_requested_stop"),
    (6, "feasible_point_found"),
    (-1, "maximum_iterations_exceeded"),
    (-2, "restoration_failed"),
    (-3, "error_in_step_computation"),
    (-4, "maximum_cputime_exceeded"),
    (-5, "maximum_walltime_exceeded"),
    (-10, "not_enough_degrees_of_freedom"),
    (-11, "invalid_problem_definition"),
    (-12, "invalid_option"),
    (-13, "invalid_number_detected"),
    (-100, "unrecoverable_exception"),
    (-101, "nonipopt_exception_thrown"),
    (-102, "insufficient_memory"),
    (-199, "internal_error"),
];

/// The name of IPOPT's return `code`: `"interrupted"` when the caller stopped the solve
/// (`code` 5 with `interrupted`), the [`STATUS_NAMES`] entry otherwise, `"status_<code>"`
/// for a code IPOPT does not document.
pub fn status_name(code: i32, interrupted: bool) -> String {
    if interrupted && code == 5 {
        return "interrupted".to_string();
    }
    STATUS_NAMES
        .iter()
        .find(|(c, _)| *c == code)
        .map_or_else(|| format!("status_{code}"), |(_, name)| name.to_string())
}

/// Where a solve's wall time went.
#[derive(Debug, Clone, Copy, Default)]
pub struct Timings {
    /// In the NLP: objective, gradient, constraints and Jacobian.
    pub evaluation: Duration,
    /// In the NLP: the Lagrangian Hessian.
    pub hessian: Duration,
    /// In the callbacks outside the NLP (index conversion of the structures, panics
    /// caught, the caller's `keep_going`).
    pub callback_overhead: Duration,
    /// The whole `IpoptSolve`.
    pub total: Duration,
}

struct State<'a> {
    nlp: &'a mut dyn Nlp,
    n: usize,
    m: usize,
    iterations: usize,
    stopped: bool,
    keep_going: &'a mut dyn FnMut() -> bool,
    timings: Timings,
}

impl State<'_> {
    /// Runs `f` on the state behind IPOPT's user-data pointer, timing it into `slot` and
    /// turning a panic into a failed evaluation.
    ///
    /// # Safety
    /// `data` must be the `State` pointer given to `IpoptSolve`, alive for the solve.
    unsafe fn with(data: *mut c_void, f: impl FnOnce(&mut State<'_>) -> bool) -> bool {
        let state = &mut *(data as *mut State<'_>);
        catch_unwind(AssertUnwindSafe(|| f(state))).unwrap_or(false)
    }

    fn timed(&mut self, hessian: bool, f: impl FnOnce(&mut dyn Nlp)) {
        let t0 = Instant::now();
        f(self.nlp);
        let spent = t0.elapsed();
        if hessian {
            self.timings.hessian += spent;
        } else {
            self.timings.evaluation += spent;
        }
    }
}

/// # Safety
/// IPOPT calls this with arrays of the sizes declared in `CreateIpoptProblem`.
unsafe extern "C" fn eval_f(
    _n: Index,
    x: *const Number,
    _new_x: bool,
    obj: *mut Number,
    data: *mut c_void,
) -> bool {
    State::with(data, |s| {
        let y = std::slice::from_raw_parts(x, s.n);
        s.timed(false, |nlp| *obj = nlp.objective(y));
        obj.read().is_finite()
    })
}

/// # Safety
/// As [`eval_f`].
unsafe extern "C" fn eval_grad_f(
    _n: Index,
    x: *const Number,
    _new_x: bool,
    grad: *mut Number,
    data: *mut c_void,
) -> bool {
    State::with(data, |s| {
        let y = std::slice::from_raw_parts(x, s.n);
        let out = std::slice::from_raw_parts_mut(grad, s.n);
        s.timed(false, |nlp| nlp.gradient(y, out));
        true
    })
}

/// # Safety
/// As [`eval_f`].
unsafe extern "C" fn eval_g(
    _n: Index,
    x: *const Number,
    _new_x: bool,
    _m: Index,
    g: *mut Number,
    data: *mut c_void,
) -> bool {
    State::with(data, |s| {
        let y = std::slice::from_raw_parts(x, s.n);
        let out = std::slice::from_raw_parts_mut(g, s.m);
        s.timed(false, |nlp| nlp.constraints(y, out));
        out.iter().all(|v| v.is_finite())
    })
}

/// Copies `(rows, cols)` into IPOPT's 0-based index arrays.
///
/// # Safety
/// `i_row` and `j_col` hold `rows.len()` entries.
unsafe fn write_structure(rows: &[usize], cols: &[usize], i_row: *mut Index, j_col: *mut Index) {
    let (ir, jc) = (
        std::slice::from_raw_parts_mut(i_row, rows.len()),
        std::slice::from_raw_parts_mut(j_col, cols.len()),
    );
    for (k, (&r, &c)) in rows.iter().zip(cols).enumerate() {
        // Sizes were checked against Index::MAX before the problem was created.
        ir[k] = r as Index;
        jc[k] = c as Index;
    }
}

/// # Safety
/// As [`eval_f`]; `values` is null when IPOPT asks for the structure.
unsafe extern "C" fn eval_jac_g(
    _n: Index,
    x: *const Number,
    _new_x: bool,
    _m: Index,
    nele: Index,
    i_row: *mut Index,
    j_col: *mut Index,
    values: *mut Number,
    data: *mut c_void,
) -> bool {
    State::with(data, |s| {
        if values.is_null() {
            let t0 = Instant::now();
            let (rows, cols) = s.nlp.jacobian_structure();
            write_structure(rows, cols, i_row, j_col);
            s.timings.callback_overhead += t0.elapsed();
        } else {
            let y = std::slice::from_raw_parts(x, s.n);
            let out = std::slice::from_raw_parts_mut(values, nele as usize);
            s.timed(false, |nlp| nlp.jacobian_values(y, out));
        }
        true
    })
}

/// # Safety
/// As [`eval_jac_g`].
unsafe extern "C" fn eval_h(
    _n: Index,
    x: *const Number,
    _new_x: bool,
    obj_factor: Number,
    _m: Index,
    lambda: *const Number,
    _new_lambda: bool,
    nele: Index,
    i_row: *mut Index,
    j_col: *mut Index,
    values: *mut Number,
    data: *mut c_void,
) -> bool {
    State::with(data, |s| {
        if values.is_null() {
            let t0 = Instant::now();
            let (rows, cols) = s.nlp.hessian_structure();
            write_structure(rows, cols, i_row, j_col);
            s.timings.callback_overhead += t0.elapsed();
        } else {
            let y = std::slice::from_raw_parts(x, s.n);
            let lam = std::slice::from_raw_parts(lambda, s.m);
            let out = std::slice::from_raw_parts_mut(values, nele as usize);
            s.timed(true, |nlp| nlp.hessian_values(y, obj_factor, lam, out));
        }
        true
    })
}

/// # Safety
/// As [`eval_f`].
unsafe extern "C" fn intermediate(
    _alg_mod: Index,
    iter_count: Index,
    _obj: Number,
    _inf_pr: Number,
    _inf_du: Number,
    _mu: Number,
    _d_norm: Number,
    _regularization: Number,
    _alpha_du: Number,
    _alpha_pr: Number,
    _ls_trials: Index,
    data: *mut c_void,
) -> bool {
    State::with(data, |s| {
        let t0 = Instant::now();
        s.iterations = iter_count.max(0) as usize;
        let go = (s.keep_going)();
        s.stopped |= !go;
        s.timings.callback_overhead += t0.elapsed();
        go
    })
}

/// What an IPOPT problem was created with: IPOPT's C interface copies the variable and
/// constraint bounds into the problem at creation, and keeps the options set on it.
#[derive(Debug)]
struct Setup {
    /// Variable bounds and constraint bounds, infinite ones as IPOPT's infinity.
    x_lo: Vec<f64>,
    x_hi: Vec<f64>,
    g_lo: Vec<f64>,
    g_hi: Vec<f64>,
    nele_jac: Index,
    nele_hess: Index,
    options: Vec<(String, OptionValue)>,
}

impl Setup {
    /// Whether a problem created with `self` solves the same NLP as one created with
    /// `other`: the same sizes, bit for bit the same bounds, the same options.
    fn same_as(&self, other: &Setup) -> bool {
        fn bits(a: &[f64], b: &[f64]) -> bool {
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
        }
        bits(&self.x_lo, &other.x_lo)
            && bits(&self.x_hi, &other.x_hi)
            && bits(&self.g_lo, &other.g_lo)
            && bits(&self.g_hi, &other.g_hi)
            && (self.nele_jac, self.nele_hess) == (other.nele_jac, other.nele_hess)
            && self.options == other.options
    }
}

/// An IPOPT problem, freed when dropped.
struct Handle {
    lib: Arc<IpoptLibrary>,
    problem: Problem,
    setup: Setup,
}

// SAFETY: an IPOPT problem is plain heap data owned by this handle; the driver uses it in
// one solve at a time (a `&mut` borrow), from whichever thread runs that solve.
unsafe impl Send for Handle {}

impl Handle {
    /// `CreateIpoptProblem` with this module's callbacks and the bounds and sizes of
    /// `setup` (IPOPT copies the bounds); its options are for the caller to set.
    fn create(lib: &Arc<IpoptLibrary>, mut setup: Setup) -> Result<Self, IpoptError> {
        // SAFETY: the bound arrays have the declared sizes and outlive the call.
        let problem = unsafe {
            (lib.create)(
                index("n", setup.x_lo.len())?,
                setup.x_lo.as_mut_ptr(),
                setup.x_hi.as_mut_ptr(),
                index("m", setup.g_lo.len())?,
                setup.g_lo.as_mut_ptr(),
                setup.g_hi.as_mut_ptr(),
                setup.nele_jac,
                setup.nele_hess,
                0,
                eval_f,
                eval_g,
                eval_grad_f,
                eval_jac_g,
                eval_h,
            )
        };
        if problem.is_null() {
            return Err(IpoptError(
                "IPOPT could not create the problem (CreateIpoptProblem returned null)".into(),
            ));
        }
        Ok(Handle {
            lib: Arc::clone(lib),
            problem,
            setup,
        })
    }
}

impl Drop for Handle {
    fn drop(&mut self) {
        // SAFETY: `problem` came from this library's CreateIpoptProblem and is freed once.
        unsafe { (self.lib.free)(self.problem) }
    }
}

/// An IPOPT problem kept from one solve for the next ones (see [`solve`]). Creating an
/// IPOPT problem builds IPOPT's application with its whole option registry, and freeing
/// it tears that down again: a fixed cost of every solve (about 2 million instructions,
/// 4 % of a 4-iteration warm solve of the ballbot at N = 25). A solve whose bounds, sizes
/// and options equal the kept problem's runs on it again; any other solve replaces it.
#[derive(Default)]
pub struct KeptProblem {
    handle: Option<Handle>,
    reuses: usize,
}

impl fmt::Debug for KeptProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("KeptProblem")
            .field("kept", &self.handle.is_some())
            .field("reuses", &self.reuses)
            .finish()
    }
}

impl KeptProblem {
    /// How many solves ran on a kept problem instead of a new one.
    pub fn reuses(&self) -> usize {
        self.reuses
    }

    /// The kept problem if it was created by `lib` with the same `setup`.
    fn take_matching(&mut self, lib: &Arc<IpoptLibrary>, setup: &Setup) -> Option<Handle> {
        let handle = self.handle.take()?;
        if Arc::ptr_eq(&handle.lib, lib) && handle.setup.same_as(setup) {
            self.reuses += 1;
            Some(handle)
        } else {
            None
        }
    }
}

/// Whether a problem with these options can be solved again: not with an `output_file`,
/// which IPOPT opens once per problem and would append the next solve to.
fn reusable(options: &[(String, OptionValue)]) -> bool {
    !options.iter().any(|(name, _)| name == "output_file")
}

fn index(what: &str, v: usize) -> Result<Index, IpoptError> {
    Index::try_from(v).map_err(|_| {
        IpoptError(format!(
            "{what}: {v} is more than IPOPT's index type holds ({})",
            Index::MAX
        ))
    })
}

/// The multipliers a primal-dual warm start begins from, as an earlier solve of an NLP
/// with the same rows returned them: IPOPT reads them when its option
/// `warm_start_init_point` is "yes" (and ignores them otherwise).
#[derive(Debug, Clone, Copy)]
pub struct StartMultipliers<'a> {
    /// Constraint multipliers, one per row.
    pub lambda: &'a [f64],
    /// Lower and upper variable-bound multipliers, one per variable.
    pub z_lo: &'a [f64],
    pub z_hi: &'a [f64],
}

fn check_len(name: &str, v: &[f64], want: usize) -> Result<(), IpoptError> {
    if v.len() != want {
        return Err(IpoptError(format!(
            "{name}: expected {want} entries, got {}",
            v.len()
        )));
    }
    Ok(())
}

/// Passes `options` to the problem in `handle`, each number in whichever number type IPOPT
/// accepts for it ([`OptionValue::candidates`]), and returns the values IPOPT accepted.
/// An option IPOPT rejects in every type is an error naming it; IPOPT's reason goes to its
/// console output (standard output).
fn set_options(
    handle: &Handle,
    options: &[(String, OptionValue)],
) -> Result<Vec<(String, OptionValue)>, IpoptError> {
    let lib = &handle.lib;
    let mut accepted = Vec::with_capacity(options.len());
    for (name, value) in options {
        let key = CString::new(name.as_str())
            .map_err(|_| IpoptError(format!("options: bad option name {name:?}")))?;
        let mut taken = None;
        for candidate in value.candidates() {
            // SAFETY: `key` and `v` are NUL-terminated and outlive the call.
            let ok = unsafe {
                match &candidate {
                    OptionValue::Str(s) => {
                        let v = CString::new(s.as_str()).map_err(|_| {
                            IpoptError(format!("options['{name}']: bad string value {s:?}"))
                        })?;
                        (lib.str_option)(handle.problem, key.as_ptr(), v.as_ptr())
                    }
                    OptionValue::Int(i) => (lib.int_option)(handle.problem, key.as_ptr(), *i),
                    OptionValue::Num(x) => (lib.num_option)(handle.problem, key.as_ptr(), *x),
                }
            };
            if ok {
                taken = Some(candidate);
                break;
            }
        }
        match taken {
            Some(v) => accepted.push((name.clone(), v)),
            None => {
                return Err(IpoptError(format!(
                    "options['{name}']: IPOPT rejected {value}"
                )))
            }
        }
    }
    Ok(accepted)
}

/// Checks `options` with the IPOPT in `lib` on a one-variable problem, without solving,
/// and returns them in the types IPOPT accepted (see [`set_options`]); the error [`solve`]
/// would give for the first option IPOPT rejects.
pub fn check_options(
    lib: &Arc<IpoptLibrary>,
    options: &[(String, OptionValue)],
) -> Result<Vec<(String, OptionValue)>, IpoptError> {
    // One variable with its bounds, no constraints; never solved, so the callbacks are
    // never called.
    let setup = Setup {
        x_lo: vec![0.0],
        x_hi: vec![1.0],
        g_lo: vec![],
        g_hi: vec![],
        nele_jac: 0,
        nele_hess: 0,
        options: options.to_vec(),
    };
    let handle = Handle::create(lib, setup)?;
    set_options(&handle, &handle.setup.options)
}

/// Solves `nlp` from `y0` (and the multipliers `start`, see [`StartMultipliers`]) with
/// the IPOPT in `lib` and `options` (IPOPT's names and values). `keep_going` is called
/// once per iteration; returning false stops the solve (IPOPT status 5, with
/// `stopped_by_caller` set). An option IPOPT rejects or a start of the wrong size is an
/// error naming it (numbers are passed in whichever number type IPOPT accepts for
/// the option, see [`check_options`]); a solver failure is a status. With `kept`, the
/// solve runs on the problem kept there if that was created with the same bounds, sizes
/// and options (see [`KeptProblem`]), and leaves its own problem there for the next one.
pub fn solve(
    lib: &Arc<IpoptLibrary>,
    nlp: &mut dyn Nlp,
    y0: &[f64],
    start: Option<StartMultipliers<'_>>,
    options: &[(String, OptionValue)],
    keep_going: &mut dyn FnMut() -> bool,
    kept: Option<&mut KeptProblem>,
) -> Result<IpoptResult, IpoptError> {
    let (n, m) = (nlp.n(), nlp.m());
    check_len("y0", y0, n)?;
    if let Some(start) = &start {
        check_len("lambda", start.lambda, m)?;
        check_len("z_lo", start.z_lo, n)?;
        check_len("z_hi", start.z_hi, n)?;
    }
    let (mut x_lo, mut x_hi) = {
        let (lo, hi) = nlp.variable_bounds();
        (lo.to_vec(), hi.to_vec())
    };
    let (mut g_lo, mut g_hi) = {
        let (lo, hi) = nlp.constraint_bounds();
        (lo.to_vec(), hi.to_vec())
    };
    // IPOPT's infinity is 1e19 by default (nlp_lower/upper_bound_inf).
    for v in x_lo.iter_mut().chain(g_lo.iter_mut()) {
        if *v == f64::NEG_INFINITY {
            *v = -1e20;
        }
    }
    for v in x_hi.iter_mut().chain(g_hi.iter_mut()) {
        if *v == f64::INFINITY {
            *v = 1e20;
        }
    }
    let setup = Setup {
        x_lo,
        x_hi,
        g_lo,
        g_hi,
        nele_jac: index("jacobian entries", nlp.jacobian_structure().0.len())?,
        nele_hess: index("hessian entries", nlp.hessian_structure().0.len())?,
        options: options.to_vec(),
    };
    let mut kept = kept.filter(|_| reusable(options));
    let handle = match kept.as_mut().and_then(|k| k.take_matching(lib, &setup)) {
        Some(handle) => handle,
        None => {
            let handle = Handle::create(lib, setup)?;
            set_options(&handle, options)?;
            handle
        }
    };
    // SAFETY: the callback has the C interface's signature.
    unsafe { (lib.set_intermediate)(handle.problem, intermediate) };
    let mut y = y0.to_vec();
    let mut g = vec![0.0; m];
    let (mut lambda, mut z_lo, mut z_hi) = match start {
        Some(s) => (s.lambda.to_vec(), s.z_lo.to_vec(), s.z_hi.to_vec()),
        None => (vec![0.0; m], vec![0.0; n], vec![0.0; n]),
    };
    let mut objective = f64::NAN;
    let mut state = State {
        nlp,
        n,
        m,
        iterations: 0,
        stopped: false,
        keep_going,
        timings: Timings::default(),
    };
    let t0 = Instant::now();
    // SAFETY: every array has the size declared at creation, and `state` outlives the
    // solve; the callbacks reach it only through the user-data pointer.
    let status = unsafe {
        (lib.solve)(
            handle.problem,
            y.as_mut_ptr(),
            g.as_mut_ptr(),
            &mut objective,
            lambda.as_mut_ptr(),
            z_lo.as_mut_ptr(),
            z_hi.as_mut_ptr(),
            &mut state as *mut State<'_> as *mut c_void,
        )
    };
    state.timings.total = t0.elapsed();
    if let Some(kept) = kept {
        kept.handle = Some(handle);
    }
    Ok(IpoptResult {
        status,
        stopped_by_caller: state.stopped,
        y,
        objective,
        lambda,
        z_lo,
        z_hi,
        iterations: state.iterations,
        timings: state.timings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_library_is_an_error_naming_its_path() {
        let err = IpoptLibrary::load("/no/such/libipopt.so").unwrap_err();
        assert!(
            err.0
                .starts_with("library: cannot open /no/such/libipopt.so"),
            "{err}"
        );
    }

    #[test]
    fn a_library_without_the_c_interface_is_an_error_naming_the_symbol() {
        // The C maths library is on every Linux machine and has no IPOPT in it.
        let err = IpoptLibrary::load("libm.so.6").unwrap_err();
        assert!(err.0.contains("has no CreateIpoptProblem"), "{err}");
    }

    #[test]
    fn numbers_are_offered_in_both_number_types() {
        use OptionValue::*;
        assert_eq!(Int(3).candidates(), [Int(3), Num(3.0)]);
        assert_eq!(Num(2.0).candidates(), [Num(2.0), Int(2)]);
        assert_eq!(Num(2.5).candidates(), [Num(2.5)]);
        assert_eq!(Num(1e12).candidates(), [Num(1e12)]);
        assert_eq!(Str("yes".into()).candidates(), [Str("yes".into())]);
        assert_eq!(Num(-1.0).to_string(), "-1.0");
        assert_eq!(Str("mumps".into()).to_string(), "\"mumps\"");
    }

    #[test]
    fn status_names_follow_ipopt_codes_and_the_caller_stop() {
        assert_eq!(status_name(0, false), "solve_succeeded");
        assert_eq!(status_name(-1, true), "maximum_iterations_exceeded");
        assert_eq!(status_name(5, false), "user_requested_stop");
        assert_eq!(status_name(5, true), "interrupted");
        assert_eq!(status_name(42, false), "status_42");
        let mut codes: Vec<i32> = STATUS_NAMES.iter().map(|(c, _)| *c).collect();
        codes.sort_unstable();
        codes.dedup();
        assert_eq!(codes.len(), STATUS_NAMES.len());
    }
}
