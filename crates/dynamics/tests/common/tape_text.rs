//! Reads the ballbot tapes of `tests/data` (written by `tests/data/ballbot_tapes.py` from
//! the CasADi ballbot) into a `TapeModel`.

use rusttraj_dynamics::{Ballbot, Dynamics, ModelInfo, Tape, TapeModel};
use std::path::Path;

fn numbers<T: std::str::FromStr>(words: &[&str]) -> Vec<T>
where
    T::Err: std::fmt::Debug,
{
    words.iter().map(|w| w.parse().unwrap()).collect()
}

/// One tape file: `registers R inputs n.. outputs m..`, then `op r a b [constant]` lines.
fn read_tape(path: &Path) -> Tape {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path:?}: {e}"));
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split_whitespace().collect();
    let (inputs_at, outputs_at) = (2, head.iter().position(|w| *w == "outputs").unwrap());
    let registers = head[1].parse().unwrap();
    let inputs: Vec<usize> = numbers(&head[inputs_at + 1..outputs_at]);
    let outputs: Vec<usize> = numbers(&head[outputs_at + 1..]);
    let (mut code, mut constants) = (vec![], vec![]);
    for line in lines {
        let words: Vec<&str> = line.split_whitespace().collect();
        let ops: Vec<i64> = numbers(&words[..4]);
        code.push([ops[0], ops[1], ops[2], ops[3]]);
        constants.push(words.get(4).map_or(0.0, |c| c.parse().unwrap()));
    }
    Tape::new(&code, &constants, registers, &inputs, &outputs).unwrap()
}

/// The CasADi ballbot's tape `name` (`f`, `jacobian` or `hessian`) as read.
pub fn ballbot_tape(name: &str) -> Tape {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    read_tape(&dir.join(format!("ballbot_{name}.tape")))
}

/// The CasADi ballbot as a tape model, with the native model's names.
pub fn ballbot_tapes() -> TapeModel {
    let native = Ballbot::default();
    let owned = |names: Vec<&str>| names.into_iter().map(String::from).collect();
    let info = ModelInfo {
        name: "ballbot_casadi".into(),
        state_names: owned(native.state_names()),
        input_names: owned(native.input_names()),
        parameters: vec![],
        planar_position: native.planar_position(),
        facts: native.facts(),
    };
    TapeModel::new(
        info,
        ballbot_tape("f"),
        ballbot_tape("jacobian"),
        ballbot_tape("hessian"),
    )
    .unwrap()
}
