//! Named physical parameters: one struct per model, overridable by name.

use std::fmt;

/// A bad parameter override: unknown name, or a value out of range (built-in models take
/// finite positive values within a plausible range, tape models any finite value).
#[derive(Debug, Clone, PartialEq)]
pub enum ParamError {
    /// The name is not a parameter of the model.
    Unknown {
        /// The name given.
        name: String,
        /// The names the model accepts.
        allowed: Vec<String>,
    },
    /// The value is out of range for the parameter.
    Invalid {
        /// The parameter.
        name: String,
        /// The value given.
        value: f64,
        /// What the parameter accepts, e.g. "a finite positive number".
        expected: &'static str,
    },
    /// The value is more than [`PLAUSIBLE_FACTOR`] away from the default, where the
    /// dynamics can overflow (`m_t = 1e308`) or stop describing a robot of this kind.
    Implausible {
        /// The parameter.
        name: String,
        /// The value given.
        value: f64,
        /// Smallest accepted value.
        lo: f64,
        /// Largest accepted value.
        hi: f64,
    },
}

/// Parameters may differ from their defaults by at most this factor either way.
pub const PLAUSIBLE_FACTOR: f64 = 1e3;

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParamError::Unknown { name, allowed } => write!(
                f,
                "params: unknown parameter '{name}'; allowed: {}",
                allowed.join(", ")
            ),
            ParamError::Invalid {
                name,
                value,
                expected,
            } => write!(f, "params: '{name}' must be {expected}, got {value}"),
            ParamError::Implausible {
                name,
                value,
                lo,
                hi,
            } => write!(
                f,
                "params: '{name}' = {value:e} is outside its plausible range [{lo:e}, {hi:e}] \
                 (within a factor {PLAUSIBLE_FACTOR:e} of the default)"
            ),
        }
    }
}

impl std::error::Error for ParamError {}

/// A model's physical parameters, readable and writable by name.
pub trait Parameters: Default + Clone {
    /// Every parameter name, in declaration order.
    const NAMES: &'static [&'static str];
    /// The value of `name`, if it is a parameter.
    fn get(&self, name: &str) -> Option<f64>;
    /// Mutable access to `name`, if it is a parameter.
    fn slot(&mut self, name: &str) -> Option<&mut f64>;

    /// Set one parameter; it must exist, be finite and positive, and lie within
    /// [`PLAUSIBLE_FACTOR`] of its default.
    fn set(&mut self, name: &str, value: f64) -> Result<(), ParamError> {
        let allowed = Self::NAMES;
        let canonical = allowed.iter().find(|n| **n == name).copied();
        match (self.slot(name), canonical) {
            (Some(slot), Some(canonical)) => {
                let default = Self::default().get(canonical).unwrap_or(1.0);
                let (lo, hi) = (default / PLAUSIBLE_FACTOR, default * PLAUSIBLE_FACTOR);
                if !(value.is_finite() && value > 0.0) {
                    Err(ParamError::Invalid {
                        name: canonical.to_string(),
                        value,
                        expected: "a finite positive number",
                    })
                } else if !(lo..=hi).contains(&value) {
                    Err(ParamError::Implausible {
                        name: canonical.to_string(),
                        value,
                        lo,
                        hi,
                    })
                } else {
                    *slot = value;
                    Ok(())
                }
            }
            _ => Err(ParamError::Unknown {
                name: name.to_string(),
                allowed: allowed.iter().map(|n| n.to_string()).collect(),
            }),
        }
    }

    /// The defaults with the given overrides applied.
    fn with_overrides(overrides: &[(&str, f64)]) -> Result<Self, ParamError> {
        let mut p = Self::default();
        for (name, value) in overrides {
            p.set(name, *value)?;
        }
        Ok(p)
    }

    /// `(name, value)` for every parameter.
    fn to_list(&self) -> Vec<(&'static str, f64)> {
        Self::NAMES
            .iter()
            .map(|n| (*n, self.get(n).expect("NAMES lists only parameters")))
            .collect()
    }
}

/// Declares a parameter struct with documented fields, defaults and [`Parameters`].
macro_rules! define_parameters {
    ($(#[$meta:meta])* $name:ident { $($(#[$fmeta:meta])* $field:ident = $value:expr),+ $(,)? }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq)]
        #[allow(non_snake_case)] // the specs' symbols, which users pass by name
        pub struct $name {
            $($(#[$fmeta])* pub $field: f64,)+
        }

        impl Default for $name {
            fn default() -> Self {
                Self { $($field: $value,)+ }
            }
        }

        impl $crate::params::Parameters for $name {
            const NAMES: &'static [&'static str] = &[$(stringify!($field)),+];
            fn get(&self, name: &str) -> Option<f64> {
                match name {
                    $(stringify!($field) => Some(self.$field),)+
                    _ => None,
                }
            }
            fn slot(&mut self, name: &str) -> Option<&mut f64> {
                match name {
                    $(stringify!($field) => Some(&mut self.$field),)+
                    _ => None,
                }
            }
        }
    };
}

pub(crate) use define_parameters;
