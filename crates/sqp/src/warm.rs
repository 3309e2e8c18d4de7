//! Primal-dual warm starts: the multipliers and the working set a solve starts from, and
//! the working set it ends with, in the NLP's own terms (constraint rows and variables),
//! so that they carry over to another NLP with the same rows.

use crate::error::SqpError;
use crate::layout::{Layout, Rows};

/// Which bound of each constraint row and each variable a QP held with equality.
///
/// Entries are `-1` (at the lower bound), `1` (at the upper bound, or an equality row or
/// fixed variable, which is always held) or `0` (neither, or no finite bound).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ActiveSet {
    /// One entry per constraint row.
    pub constraints: Vec<i8>,
    /// One entry per variable.
    pub variables: Vec<i8>,
}

/// The dual part of a starting point: multipliers in the convention of
/// [`SqpResult`](crate::SqpResult), and optionally the working set of the previous solve.
///
/// A warm-started solve evaluates its first Hessian with `lambda` and solves its first QP
/// on the working set (or, without one, on the rows whose multipliers are nonzero), so a
/// start near a solution needs no interior-point QP. Its starting point is projected onto
/// the variable bounds but not pushed inside them: its active bounds are in the working
/// set.
#[derive(Debug, Clone, PartialEq)]
pub struct WarmStart {
    /// Constraint multipliers (`>= 0` at an upper bound, `<= 0` at a lower bound).
    pub lambda: Vec<f64>,
    /// Multipliers (`>= 0`) of the lower variable bounds.
    pub z_lo: Vec<f64>,
    /// Multipliers (`>= 0`) of the upper variable bounds.
    pub z_hi: Vec<f64>,
    /// The working set to start from; `None` derives it from the multipliers.
    pub active: Option<ActiveSet>,
}

fn check(name: &str, values: &[f64], len: usize) -> Result<(), SqpError> {
    if values.len() != len {
        return Err(SqpError::InvalidProblem(format!(
            "warm start: {name} has {} entries, expected {len}",
            values.len()
        )));
    }
    if !values.iter().all(|v| v.is_finite()) {
        return Err(SqpError::InvalidProblem(format!(
            "warm start: {name} has non-finite entries"
        )));
    }
    Ok(())
}

fn check_activity(name: &str, values: &[i8], len: usize) -> Result<(), SqpError> {
    if values.len() != len {
        return Err(SqpError::InvalidProblem(format!(
            "warm start: active {name} has {} entries, expected {len}",
            values.len()
        )));
    }
    if let Some(k) = values.iter().position(|v| !(-1..=1).contains(v)) {
        return Err(SqpError::InvalidProblem(format!(
            "warm start: active {name}[{k}] is {}, expected -1, 0 or 1",
            values[k]
        )));
    }
    Ok(())
}

impl WarmStart {
    /// Checks the sizes (`m` constraints, `n` variables) and values.
    pub(crate) fn validate(&self, n: usize, m: usize) -> Result<(), SqpError> {
        check("lambda", &self.lambda, m)?;
        check("z_lo", &self.z_lo, n)?;
        check("z_hi", &self.z_hi, n)?;
        if let Some(active) = &self.active {
            check_activity("constraints", &active.constraints, m)?;
            check_activity("variables", &active.variables, n)?;
        }
        Ok(())
    }

    /// The QP rows of the working set: the given one, else the bounds with nonzero
    /// multipliers; equality rows always.
    pub(crate) fn working_rows(&self, layout: &Layout, rows: &mut [bool]) {
        let activity = |given: Option<&Vec<i8>>, k: usize, multiplier: f64| -> i8 {
            match given {
                Some(a) => a[k],
                None => (multiplier > 0.0) as i8 - (multiplier < 0.0) as i8,
            }
        };
        for (i, &r) in layout.g_rows.iter().enumerate() {
            let a = activity(
                self.active.as_ref().map(|a| &a.constraints),
                i,
                self.lambda[i],
            );
            mark(r, a, rows);
        }
        for (j, &r) in layout.y_rows.iter().enumerate() {
            let a = activity(
                self.active.as_ref().map(|a| &a.variables),
                j,
                self.z_hi[j] - self.z_lo[j],
            );
            mark(r, a, rows);
        }
    }
}

/// Sets the QP rows of one bound pair with activity `a` (equality rows always).
fn mark(rows_of: Rows, a: i8, rows: &mut [bool]) {
    match rows_of {
        Rows::Free => {}
        Rows::Equality(r) => rows[r] = true,
        Rows::Lower(r) => rows[r] = a < 0,
        Rows::Upper(r) => rows[r] = a > 0,
        Rows::Both { lower, upper } => {
            rows[lower] = a < 0;
            rows[upper] = a > 0;
        }
    }
}

/// The activity of one bound pair from the working set of QP rows (see [`ActiveSet`]).
fn activity(rows_of: Rows, rows: &[bool]) -> i8 {
    match rows_of {
        Rows::Free => 0,
        Rows::Equality(_) => 1,
        Rows::Lower(r) => -(rows[r] as i8),
        Rows::Upper(r) => rows[r] as i8,
        Rows::Both { lower, upper } => rows[upper] as i8 - rows[lower] as i8,
    }
}

impl ActiveSet {
    /// The working set of QP rows in the NLP's terms.
    pub(crate) fn from_rows(layout: &Layout, rows: &[bool]) -> Self {
        Self {
            constraints: layout.g_rows.iter().map(|&r| activity(r, rows)).collect(),
            variables: layout.y_rows.iter().map(|&r| activity(r, rows)).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Variables: free, lower-bounded, upper-bounded, boxed, fixed; constraints: an
    /// equality and a range.
    fn layout() -> Layout {
        let inf = f64::INFINITY;
        Layout::new(
            &[-inf, 0.0, -inf, -1.0, 2.0],
            &[inf, inf, 1.0, 1.0, 2.0],
            &[0.0, -1.0],
            &[0.0, 1.0],
            5,
            2,
        )
        .unwrap()
    }

    #[test]
    fn active_set_round_trips_through_the_qp_rows() {
        let layout = layout();
        let given = ActiveSet {
            constraints: vec![1, -1],
            variables: vec![0, -1, 1, 1, 1],
        };
        let warm = WarmStart {
            lambda: vec![0.0; 2],
            z_lo: vec![0.0; 5],
            z_hi: vec![0.0; 5],
            active: Some(given.clone()),
        };
        let mut rows = vec![false; layout.n_rows];
        warm.working_rows(&layout, &mut rows);
        assert_eq!(rows.iter().filter(|&&r| r).count(), 6);
        assert_eq!(ActiveSet::from_rows(&layout, &rows), given);
    }

    #[test]
    fn working_set_from_multiplier_signs() {
        let layout = layout();
        let warm = WarmStart {
            lambda: vec![0.0, 2.0],
            z_lo: vec![0.0, 1.0, 0.0, 0.0, 0.0],
            z_hi: vec![0.0, 0.0, 0.0, 3.0, 0.0],
            active: None,
        };
        let mut rows = vec![false; layout.n_rows];
        warm.working_rows(&layout, &mut rows);
        let active = ActiveSet::from_rows(&layout, &rows);
        assert_eq!(active.constraints, vec![1, 1]);
        assert_eq!(active.variables, vec![0, -1, 0, 1, 1]);
    }

    #[test]
    fn validation_names_the_bad_entry() {
        let warm = WarmStart {
            lambda: vec![0.0; 2],
            z_lo: vec![0.0; 5],
            z_hi: vec![0.0; 5],
            active: Some(ActiveSet {
                constraints: vec![0, 2],
                variables: vec![0; 5],
            }),
        };
        let err = warm.validate(5, 2).unwrap_err().to_string();
        assert!(err.contains("constraints[1]"), "{err}");
        assert!(warm.validate(4, 2).is_err());
    }
}
