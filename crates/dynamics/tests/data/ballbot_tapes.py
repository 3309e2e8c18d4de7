"""Writes the ballbot traced from CasADi expressions (rusttraj's user-model path) as tape
text files next to this script, for the Rust test `tape_ballbot` and the bench `tape`.
Run from the repository root: python crates/dynamics/tests/data/ballbot_tapes.py

Format: a header `registers R inputs n.. outputs m..`, then one instruction per line,
`op r a b` (op: index into rusttraj._core.TAPE_OPS) with the constant appended on `const`
lines."""

from pathlib import Path

from rusttraj import _core
from rusttraj.benchmark.user_model import casadi_ballbot

CONST = _core.TAPE_OPS.index("const")

model = casadi_ballbot()
for name in ("f", "jacobian", "hessian"):
    tape = getattr(model._tapes, name)
    lines = [
        f"registers {tape.registers} inputs {' '.join(map(str, tape.inputs))} "
        f"outputs {' '.join(map(str, tape.outputs))}"
    ]
    for row, c in zip(tape.code.tolist(), tape.constants.tolist(), strict=True):
        lines.append(" ".join(map(str, row)) + (f" {c!r}" if row[0] == CONST else ""))
    (Path(__file__).parent / f"ballbot_{name}.tape").write_text("\n".join(lines) + "\n")
