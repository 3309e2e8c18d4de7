//! What the rest of rusttraj needs to know about a model besides `f`: units, default
//! tracking weights, the input that holds it at rest, and which states are angles.
//! Every consumer (TVLQR, simulation, plots, metrics, problem defaults) reads these
//! instead of asking for a model by name.

/// A model's descriptive facts.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelFacts {
    /// Unit of each state, e.g. `"rad/s"` (`"-"` when unknown).
    pub state_units: Vec<String>,
    /// Unit of each input.
    pub input_units: Vec<String>,
    /// Diagonal of the default TVLQR state weight.
    pub lqr_q: Vec<f64>,
    /// Diagonal of the default TVLQR input weight.
    pub lqr_r: Vec<f64>,
    /// The input that holds the model at rest in its reference state, the starting guess
    /// for a goal's equilibrium input (zero for the ballbot, hover thrust for a quadrotor).
    pub rest_input: Vec<f64>,
    /// States that are angles (they wrap at `2 pi`).
    pub wrapped_states: Vec<usize>,
    /// Tilt angles (roll, pitch): beyond a fall angle the robot has fallen over or flipped.
    pub tilt_states: Vec<usize>,
    /// The heading (yaw) state, if the model has one.
    pub heading_state: Option<usize>,
    /// The height `(index, scale)` of a robot that moves in 3D (`z = scale * x[index]`).
    pub height: Option<(usize, f64)>,
    /// Default obstacle clearance: the robot's footprint radius or a safety margin [m].
    pub clearance: f64,
}

impl ModelFacts {
    /// Facts that assume nothing: unknown units, identity weights, zero rest input, no
    /// angles, no clearance.
    pub fn plain(nx: usize, nu: usize) -> ModelFacts {
        ModelFacts {
            state_units: vec!["-".into(); nx],
            input_units: vec!["-".into(); nu],
            lqr_q: vec![1.0; nx],
            lqr_r: vec![1.0; nu],
            rest_input: vec![0.0; nu],
            wrapped_states: vec![],
            tilt_states: vec![],
            heading_state: None,
            height: None,
            clearance: 0.0,
        }
    }

    /// Checks the lengths against `nx`, `nu` and the values; the error names the field.
    pub fn validate(&self, nx: usize, nu: usize) -> Result<(), String> {
        let lengths = [
            ("state_units", self.state_units.len(), nx),
            ("input_units", self.input_units.len(), nu),
            ("lqr_weights (Q)", self.lqr_q.len(), nx),
            ("lqr_weights (R)", self.lqr_r.len(), nu),
            ("rest_input", self.rest_input.len(), nu),
        ];
        for (name, got, want) in lengths {
            if got != want {
                return Err(format!("{name}: expected {want} values, got {got}"));
            }
        }
        if self.lqr_q.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err("lqr_weights (Q): expected finite values >= 0".into());
        }
        if self.lqr_r.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return Err("lqr_weights (R): expected finite values > 0".into());
        }
        if self.rest_input.iter().any(|v| !v.is_finite()) {
            return Err("rest_input: expected finite values".into());
        }
        let states = [
            ("wrapped_states", &self.wrapped_states),
            ("tilt_states", &self.tilt_states),
        ];
        for (name, list) in states {
            if let Some(i) = list.iter().find(|&&i| i >= nx) {
                return Err(format!("{name}: state index {i} is not below {nx}"));
            }
        }
        if let Some(i) = self.heading_state.filter(|&i| i >= nx) {
            return Err(format!("heading_state: state index {i} is not below {nx}"));
        }
        if let Some((i, s)) = self.height {
            if i >= nx || !s.is_finite() {
                return Err(format!(
                    "height: expected a state index below {nx} and a finite scale"
                ));
            }
        }
        if !(self.clearance.is_finite() && self.clearance >= 0.0) {
            return Err(format!(
                "clearance: expected a finite value >= 0, got {}",
                self.clearance
            ));
        }
        Ok(())
    }
}

/// `units` as owned strings.
pub(crate) fn owned(units: &[&str]) -> Vec<String> {
    units.iter().map(|u| u.to_string()).collect()
}
