"""An independent KKT check of a returned solution, shared by the solver tests."""

import numpy as np


def kkt_residual(sol):
    """Dual infeasibility of the returned point with its multipliers (IPOPT signs), over
    the variables away from their bounds."""
    tr = sol.transcription
    grad = np.zeros(tr.n)
    tr.gradient(sol.y, grad)
    rows, cols = tr.jacobian_structure()
    vals = np.zeros(len(rows))
    tr.jacobian_values(sol.y, vals)
    jt_lam = np.zeros(tr.n)
    np.add.at(jt_lam, cols, vals * sol.multipliers[rows])
    r = grad + jt_lam
    lo, hi = tr.variable_bounds()
    free = (sol.y > lo + 1e-7) & (sol.y < hi - 1e-7)
    return np.max(np.abs(r[free]))
