//! Direct transcription of optimal-control problems into sparse NLPs.
//!
//! A [`Problem`] (model, boundary states, cost weights, general [`Terms`], duration bounds,
//! obstacles, bounds) is transcribed by a [`Scheme`] on `N` nodes into a [`Transcription`],
//! which implements the solver-facing [`Nlp`] interface with exact sparse derivatives.

pub mod nlp;
mod parallel;
pub mod problem;
pub mod scheme;
mod sizes;
pub mod tasks;
pub mod terms;
mod transcription;

pub use nlp::Nlp;
pub use problem::{Obstacle, Problem, ProblemError, Terminal};
pub use scheme::{Guess, Scheme, GUESS_NAMES, SCHEME_NAMES};
pub use terms::{PathConstraints, TermFunction, Terms};
pub use transcription::Transcription;
