"""The paper's conclusions, each tested on the stored data: a verdict and the numbers.

Each test reads the experiments of the `paper`/`quick` presets by name; without the data
(experiment absent, or too few converged runs) the verdict is "not testable" and says why.
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass
from itertools import pairwise
from typing import Any

import numpy as np

from .store import Store

REPRODUCED = "reproduced"
PARTLY = "partly reproduced"
NOT_REPRODUCED = "not reproduced"
NOT_TESTABLE = "not testable"


@dataclass
class Finding:
    """One claim of the paper, its verdict on this data and the evidence."""

    claim: str
    verdict: str
    evidence: str


def _rank_correlation(a: list[float], b: list[float]) -> float | None:
    """Spearman's rank correlation (ties broken by order), None if undefined."""
    if len(a) < 3 or len(set(a)) < 2 or len(set(b)) < 2:
        return None
    ra, rb = (np.argsort(np.argsort(v)) for v in (a, b))
    return float(np.corrcoef(ra, rb)[0, 1])


def _statuses(runs: list[dict[str, Any]]) -> str:
    counts: dict[str, int] = {}
    for r in runs:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    return ", ".join(f"{s} x{n}" for s, n in sorted(counts.items()))


def _solver_pairs(runs: list[dict[str, Any]]) -> list[tuple[dict, dict]]:
    """(IPOPT run, SQP run) of the same configuration, both converged."""
    by = {
        (r["experiment"], r["task"], r["scheme"], r["nodes"], r["init"], r["solver"]): r
        for r in runs
    }
    return [
        (r, by[k[:-1] + ("sqp",)])
        for k, r in by.items()
        if k[-1] == "ipopt" and r["success"] and by.get(k[:-1] + ("sqp",), {}).get("success")
    ]


# Why this SQP need not be slower than IPOPT, unlike the paper's SNOPT.
SQP_DIFFERS = (
    "this SQP is not the paper's SNOPT: it uses the exact Hessian (convexified on the "
    "working set) and sparse QPs warm-started on the predicted active set, so its "
    "iterations are Newton steps that cost one sparse factorisation each"
)


def ipopt_faster(store: Store) -> Finding:
    """IPOPT is faster than the SQP, and the gap grows with N (the N sweep; the other
    experiments as further evidence)."""
    claim = "IPOPT is faster than the SQP solver, and the gap grows with the number of nodes."
    runs = store.runs("nodes_sweep")
    if not runs:
        return Finding(
            claim, NOT_TESTABLE, "not testable: no `nodes_sweep` experiment in the store."
        )
    pairs = _solver_pairs(runs)
    others = _solver_pairs([r for r in store.runs() if r["experiment"] != "nodes_sweep"])
    sqp = [r for r in runs if r["solver"] == "sqp"]
    ipopt = [r for r in runs if r["solver"] == "ipopt"]
    counts = (
        f"IPOPT converged in {sum(r['success'] for r in ipopt)}/{len(ipopt)} sweep runs, the SQP "
        f"in {sum(r['success'] for r in sqp)}/{len(sqp)} (SQP statuses: {_statuses(sqp)})"
    )
    if others:
        fast = sum(a["solve_time"] < b["solve_time"] for a, b in others)
        ratio = statistics.median(b["solve_time"] / a["solve_time"] for a, b in others)
        counts += (
            f". In the other experiments IPOPT is faster in {fast} of {len(others)} "
            f"configurations both solved (median ratio SQP/IPOPT {ratio:.1f})"
        )
    if len(pairs) < 3:
        return Finding(
            claim,
            NOT_TESTABLE,
            f"not testable: only {len(pairs)} (scheme, N) with both solvers converged in the sweep; {counts}.",
        )
    faster = sum(a["solve_time"] < b["solve_time"] for a, b in pairs)
    ratios = [b["solve_time"] / a["solve_time"] for a, b in pairs]
    ns = [a["nodes"] for a, _ in pairs]
    by_scheme: dict[str, list[int]] = {}
    for a, _ in pairs:
        by_scheme.setdefault(a["scheme"], []).append(a["nodes"])
    which = ", ".join(
        f"{scheme} N = {min(v)}-{max(v)} ({len(v)} N)" for scheme, v in sorted(by_scheme.items())
    )
    ratios_by_scheme: dict[str, list[float]] = {}
    for (a, _), ratio in zip(pairs, ratios, strict=True):
        ratios_by_scheme.setdefault(a["scheme"], []).append(ratio)
    per_scheme = ", ".join(
        f"{scheme} {statistics.median(v):.2f}" for scheme, v in sorted(ratios_by_scheme.items())
    )
    evidence = (
        f"IPOPT faster in {faster} of {len(pairs)} sweep configurations where both converged, "
        f"the SQP in {len(pairs) - faster} ({which}); time ratio SQP/IPOPT median "
        f"{statistics.median(ratios):.2f} (range {min(ratios):.2f}-{max(ratios):.2f}; by scheme "
        f"{per_scheme})"
    )
    share = faster / len(pairs)
    if share < 0.8:
        evidence += f"; {SQP_DIFFERS}"
    if len(set(ns)) < 3 or max(ns) < 3 * min(ns):
        evidence += f"; growth with N not testable: both converged only for N = {min(ns)}-{max(ns)}; {counts}."
        return Finding(claim, PARTLY if share >= 0.8 else NOT_REPRODUCED, evidence)
    rho = _rank_correlation(ns, [b["solve_time"] - a["solve_time"] for a, b in pairs])
    evidence += f"; rank correlation of the gap t_SQP - t_IPOPT with N: {rho:+.2f}; {counts}."
    if share >= 0.8 and rho is not None and rho > 0.5:
        return Finding(claim, REPRODUCED, evidence)
    if share >= 0.8:
        return Finding(
            claim, PARTLY, evidence + " IPOPT is faster, but the gap does not grow clearly with N."
        )
    return Finding(claim, NOT_REPRODUCED, evidence)


def hermite_accuracy(store: Store) -> Finding:
    """Hermite-Simpson is orders of magnitude more accurate (TVLQR MSE) than trapezoidal."""
    claim = "Hermite-Simpson is more accurate than trapezoidal by orders of magnitude (TVLQR closed-loop MSE)."
    runs = store.runs("nodes_sweep")
    mse = {(r["scheme"], r["nodes"], r["solver"]): r["mse"] for r in runs if r["mse"] is not None}
    orders = [
        float(np.log10(mse[("trapezoidal", n, s)] / v))
        for (scheme, n, s), v in mse.items()
        if scheme == "hermite_simpson" and ("trapezoidal", n, s) in mse and v > 0
    ]
    if len(orders) < 2:
        return Finding(
            claim,
            NOT_TESTABLE,
            f"not testable: only {len(orders)} (N, solver) with an MSE for both schemes.",
        )
    med = statistics.median(orders)
    better = sum(o > 0 for o in orders)
    evidence = (
        f"In {better} of {len(orders)} (N, solver) pairs Hermite-Simpson has the lower MSE; "
        f"log10(MSE_trapezoidal / MSE_Hermite-Simpson) median {med:.1f} (range "
        f"{min(orders):.1f} to {max(orders):.1f}), i.e. about {10**med:.0e} times."
    )
    if med >= 2 and better >= 0.9 * len(orders):
        return Finding(claim, REPRODUCED, evidence)
    if med >= 1 and better >= 0.75 * len(orders):
        return Finding(claim, PARTLY, evidence + " (less than two orders of magnitude)")
    return Finding(claim, NOT_REPRODUCED, evidence)


def _objectives(runs: list[dict[str, Any]], scheme: str) -> dict[int, float]:
    for solver in ("ipopt", "sqp"):
        out = {
            r["nodes"]: r["objective"]
            for r in runs
            if r["success"] and r["scheme"] == scheme and r["solver"] == solver
        }
        if out:
            return out
    return {}


def trapezoidal_nodes(store: Store) -> Finding:
    """Trapezoidal needs about 50 nodes for the objective Hermite-Simpson reaches with 20."""
    claim = "Trapezoidal needs about 50 nodes to reach the objective (solution quality) that Hermite-Simpson reaches with 20."
    runs = store.runs("nodes_sweep")
    hs, tr = _objectives(runs, "hermite_simpson"), _objectives(runs, "trapezoidal")
    if 20 not in hs or len(tr) < 2:
        return Finding(
            claim,
            NOT_TESTABLE,
            "not testable: no converged Hermite-Simpson run at N = 20 or fewer than two converged trapezoidal runs.",
        )
    target = hs[20]
    n_ref = max(hs)
    ref = hs[n_ref]
    gap20 = abs(target - ref)
    ns = sorted(tr)
    literal = next((n for n in ns if tr[n] <= target * (1 + 1e-6)), None)
    converged = next(
        (n for i, n in enumerate(ns) if all(abs(tr[m] - ref) <= gap20 for m in ns[i:])), None
    )
    lit = f"N = {literal}" if literal else f"never up to N = {ns[-1]}"
    conv = f"N = {converged}" if converged else f"never up to N = {ns[-1]}"
    evidence = (
        f"J_HS(20) = {target:.5f}; trapezoidal J ranges from {tr[ns[0]]:.5f} (N = {ns[0]}) to "
        f"{tr[ns[-1]]:.5f} (N = {ns[-1]}); converged value J_HS({n_ref}) = {ref:.5f}. "
        f"As stated (first N with J_trap(N) <= J_HS(20)): {lit}. As distance to the converged "
        f"value (|J_trap - J_ref| <= |J_HS(20) - J_ref| = {gap20:.4f} from then on): {conv}."
    )
    if literal is not None and 35 <= literal <= 75:
        return Finding(claim, REPRODUCED, evidence)
    if converged is not None and 35 <= converged <= 75:
        return Finding(claim, PARTLY, evidence + " Only in the convergence sense.")
    note = (
        " Hermite-Simpson converges from below here, so the literal test cannot be met."
        if literal is None and target < ref
        else ""
    )
    return Finding(claim, NOT_REPRODUCED, evidence + note)


def two_obstacles_init(store: Store) -> Finding:
    """two_obstacles fails (or finds a worse minimum) from zero, succeeds from linear."""
    claim = "two_obstacles is not solved from the zero guess (or only to a worse minimum), but is solved from the linear guess (slalom passes = RL)."
    runs = store.runs("two_obstacles_init")
    by = {(r["scheme"], r["nodes"], r["solver"], r["init"]): r for r in runs}
    cases, confirmed, lines = 0, 0, []
    for (scheme, n, solver, init), lin in sorted(by.items()):
        zero = by.get((scheme, n, solver, "zero"))
        if init != "linear" or zero is None:
            continue
        if not (lin["success"] and lin["passes"] == "RL"):
            lines.append(
                f"{scheme} N={n} {solver}: linear {lin['status']} passes {lin['passes']} (no slalom)"
            )
            continue
        if zero["status"] == "time_limit":
            lines.append(f"{scheme} N={n} {solver}: zero hit the time limit (inconclusive)")
            continue
        cases += 1
        worse = zero["success"] and (
            zero["passes"] != "RL" or zero["objective"] > lin["objective"] * (1 + 1e-5)
        )
        bad = not zero["success"] or worse
        confirmed += bad
        z = f"{zero['status']}" + (
            f", passes {zero['passes']}, J = {zero['objective']:.4f}" if zero["success"] else ""
        )
        lines.append(f"{scheme} N={n} {solver}: linear J = {lin['objective']:.4f} (RL); zero: {z}")
    evidence = "; ".join(lines) if lines else "no zero/linear pairs"
    if cases == 0:
        return Finding(
            claim,
            NOT_TESTABLE,
            f"not testable: no configuration solved the slalom from the linear guess ({evidence}).",
        )
    verdict = REPRODUCED if confirmed == cases else PARTLY if confirmed else NOT_REPRODUCED
    return Finding(claim, verdict, f"{confirmed} of {cases} configurations confirm: {evidence}.")


def incremental_faster(store: Store) -> Finding:
    """Incremental initialisation solves faster than linear initialisation."""
    claim = "Incremental initialisation (previous task's solution) is faster than linear initialisation."
    lin = {(r["task"], r["solver"]): r for r in store.runs("time_lin_init") if r["success"]}
    inc = [r for r in store.runs("time_homo_init") if r["success"]]
    pairs = [(r, lin[(r["task"], r["solver"])]) for r in inc if (r["task"], r["solver"]) in lin]
    if not pairs:
        return Finding(
            claim,
            NOT_TESTABLE,
            "not testable: no task and solver converged with both initialisations.",
        )
    faster = sum(a["solve_time"] < b["solve_time"] for a, b in pairs)
    detail = "; ".join(
        f"{a['task'].split('/')[1]} {a['solver']}: {a['solve_time']:.3g} s vs {b['solve_time']:.3g} s "
        f"(x{a['solve_time'] / b['solve_time']:.2f})"
        for a, b in pairs
    )
    evidence = f"incremental faster in {faster} of {len(pairs)} (task, solver) pairs: {detail}."
    verdict = (
        REPRODUCED
        if faster == len(pairs)
        else PARTLY
        if faster * 2 > len(pairs)
        else NOT_REPRODUCED
    )
    return Finding(claim, verdict, evidence)


def quadrotor_pattern(store: Store) -> Finding:
    """On the quadrotor, solve time grows with N and IPOPT is faster than the SQP."""
    claim = (
        "Quadrotor: solve time grows with N, and IPOPT is faster than the SQP for the same scheme."
    )
    runs = [r for r in store.runs("quadrotor") if r["success"]]
    t = {(r["scheme"], r["nodes"], r["solver"]): r["solve_time"] for r in runs}
    series: dict[tuple[str, str], list[tuple[int, float]]] = {}
    for (scheme, n, solver), v in t.items():
        series.setdefault((scheme, solver), []).append((n, v))
    grow = [(a, b) for pts in series.values() for (_, a), (_, b) in pairwise(sorted(pts))]
    versus = [
        (v, t[(s, n, "sqp")])
        for (s, n, solver), v in t.items()
        if solver == "ipopt" and (s, n, "sqp") in t
    ]
    parts = []
    if grow:
        parts.append(
            f"time grows with N in {sum(b > a for a, b in grow)} of {len(grow)} (scheme, solver) comparisons"
        )
    if versus:
        parts.append(
            f"IPOPT faster in {sum(a < b for a, b in versus)} of {len(versus)} (scheme, N)"
        )
    if not versus or not grow:
        have = ", ".join(f"{s} N={n} {solver}" for s, n, solver in sorted(t)) or "none"
        return Finding(
            claim,
            NOT_TESTABLE,
            f"not testable: needs both solvers converged at two N values; converged: {have}.",
        )
    ok = all(b > a for a, b in grow) and all(a < b for a, b in versus)
    some = any(b > a for a, b in grow) or any(a < b for a, b in versus)
    return Finding(
        claim, REPRODUCED if ok else PARTLY if some else NOT_REPRODUCED, "; ".join(parts) + "."
    )


TESTS = (
    ipopt_faster,
    hermite_accuracy,
    trapezoidal_nodes,
    two_obstacles_init,
    incremental_faster,
    quadrotor_pattern,
)


def findings(store: Store) -> list[Finding]:
    """Every test, in the paper's order."""
    return [test(store) for test in TESTS]
