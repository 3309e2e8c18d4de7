//! The transcription schemes and the initial-guess kinds, by name.

use crate::problem::ProblemError;

/// How the dynamics are enforced between nodes (docs/ballbot.md 6.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scheme {
    /// `x_{k+1} - x_k - dT f_k`, left-rectangle cost.
    Euler,
    /// `x_{k+1} - x_k - dT/2 (f_k + f_{k+1})`, trapezoidal cost.
    Trapezoidal,
    /// Compressed Hermite-Simpson, Simpson cost.
    HermiteSimpson,
}

/// The scheme names, as accepted by [`Scheme::parse`].
pub const SCHEME_NAMES: &[&str] = &["euler", "trapezoidal", "hermite_simpson"];

impl Scheme {
    /// The scheme of that name.
    pub fn parse(name: &str) -> Result<Scheme, ProblemError> {
        match name {
            "euler" => Ok(Scheme::Euler),
            "trapezoidal" => Ok(Scheme::Trapezoidal),
            "hermite_simpson" => Ok(Scheme::HermiteSimpson),
            other => Err(ProblemError(format!(
                "scheme: unknown scheme '{other}'; allowed: {}",
                SCHEME_NAMES.join(", ")
            ))),
        }
    }

    /// The scheme's name.
    pub fn name(self) -> &'static str {
        match self {
            Scheme::Euler => "euler",
            Scheme::Trapezoidal => "trapezoidal",
            Scheme::HermiteSimpson => "hermite_simpson",
        }
    }
}

/// The primal initial guesses of docs/ballbot.md 6.6 (`incremental` is a previous solution and
/// is passed as a full decision vector instead).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Guess {
    /// All states and inputs zero; `dT = t_init / (N - 1)`.
    Zero,
    /// States on the straight line from `x_init` to `x_goal`; inputs zero.
    Linear,
}

/// The guess names, as accepted by [`Guess::parse`].
pub const GUESS_NAMES: &[&str] = &["zero", "linear"];

impl Guess {
    /// The guess of that name.
    pub fn parse(name: &str) -> Result<Guess, ProblemError> {
        match name {
            "zero" => Ok(Guess::Zero),
            "linear" => Ok(Guess::Linear),
            other => Err(ProblemError(format!(
                "init: unknown initial guess '{other}'; allowed: {} or a previous Solution",
                GUESS_NAMES.join(", ")
            ))),
        }
    }
}
