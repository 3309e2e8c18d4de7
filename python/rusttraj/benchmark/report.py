"""The study report, rebuilt from the store alone: DIR/report.md, a self-contained
DIR/report.html (figures embedded as base64 PNG), the figures as PNGs and DIR/runs.csv
(every run without its solution). The document is built once as a list of blocks and
rendered to both formats."""

from __future__ import annotations

import base64
import csv
import html
import re
from collections import Counter
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from . import figures
from .findings import findings
from .store import NAMES, Store, StoreError

GENERIC_TABLE_MAX_ROWS = 40
# Known other local optima, by task: (from N, J above): docs/quadrotor.md 6.3, from N = 25
# on, J above 55 is another local optimum of the cylinder task (e.g. a flip).
OTHER_OPTIMA = {"quadrotor/cylinder": (25, 55.0)}


@dataclass
class Block:
    """One element of the report: heading, paragraph, table, figure or list."""

    kind: str
    text: str = ""
    level: int = 2
    headers: tuple[str, ...] = ()
    rows: tuple[tuple[str, ...], ...] = ()
    items: tuple[str, ...] = ()
    caption: str = ""


def _num(v: Any, fmt: str = ".4g") -> str:
    return "–" if v is None else format(v, fmt)


def _table(headers: list[str], rows: list[list[str]]) -> Block:
    return Block("table", headers=tuple(headers), rows=tuple(tuple(r) for r in rows))


def _settings(spec: dict[str, Any]) -> str:
    nodes = spec["nodes"]
    n = (
        ", ".join(map(str, nodes))
        if len(nodes) <= 6
        else f"{nodes[0]}..{nodes[-1]} ({len(nodes)} values)"
    )
    lim = spec["time_limit"]
    if isinstance(lim, dict):
        limit = ", ".join(f"{s} {v:g} s" for s, v in lim.items())
    else:
        limit = "none" if lim is None else f"{lim:g} s"
    extra = f", init from `{spec['init_from']}`" if spec.get("init_from") else ""
    return (
        f"tasks {', '.join(spec['tasks'])}; schemes {', '.join(spec['schemes'])}; N = {n}; "
        f"init {', '.join(spec['inits'])}{extra}; solvers {', '.join(spec['solvers'])}; "
        f"median of {spec['repeats']} timed solve(s) after a warm-up; time limit per solve {limit}; "
        f"tol {spec['tol']:g}; accuracy {'yes' if spec['accuracy'] else 'no'}."
    )


def _run_rows(runs: list[dict[str, Any]]) -> Block:
    runs = sorted(runs, key=lambda r: (r["task"], r["scheme"], r["nodes"], r["init"], r["solver"]))
    headers = [
        "task",
        "scheme",
        "N",
        "init",
        "solver",
        "status",
        "iter",
        "setup s",
        "solve s",
        "J",
        "T s",
        "max defect",
        "passes",
        "max |yaw|",
        "MSE",
    ]
    rows = [
        [
            r["task"],
            r["scheme"],
            str(r["nodes"]),
            r["init"],
            r["solver"],
            r["status"],
            _num(r["iterations"], "d"),
            _num(r["setup_time"], ".3g"),
            _num(r["solve_time"], ".3g"),
            _num(r["objective"], ".6f"),
            _num(r["T"], ".4f"),
            _num(r["max_defect"], ".1e"),
            r["passes"] or "–",
            _num(r["max_yaw"], ".3f"),
            _num(r["mse"], ".2e"),
        ]
        for r in runs
    ]
    return _table(headers, rows)


def _breakdown(runs: list[dict[str, Any]]) -> Block:
    """Where the solve time went (the parts add up to the solve time)."""
    rows = []
    for r in sorted(runs, key=lambda r: (r["task"], r["solver"])):
        if not r["timings"]:
            continue
        total = sum(r["timings"].values()) or 1.0
        parts = ", ".join(f"{k} {100 * v / total:.0f}%" for k, v in r["timings"].items())
        rows.append([r["task"], r["solver"], r["init"], _num(r["solve_time"], ".3g"), parts])
    return _table(["task", "solver", "init", "solve s", "time breakdown"], rows)


def _series_summary(runs: list[dict[str, Any]]) -> Block:
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in runs:
        groups.setdefault((r["scheme"], r["solver"]), []).append(r)
    rows = []
    for (scheme, solver), rs in sorted(groups.items()):
        ok = [r for r in rs if r["success"]]
        mse = [r["mse"] for r in ok if r["mse"] is not None]
        rows.append(
            [
                scheme,
                solver,
                f"{len(ok)}/{len(rs)}",
                _num(min((r["solve_time"] for r in ok), default=None), ".3g"),
                _num(max((r["solve_time"] for r in ok), default=None), ".3g"),
                _num(min(mse, default=None), ".2e"),
                _num(max(mse, default=None), ".2e"),
                ", ".join(
                    f"{s} x{n}"
                    for s, n in Counter(r["status"] for r in rs if not r["success"]).items()
                )
                or "–",
            ]
        )
    headers = [
        "scheme",
        "solver",
        "converged",
        "min solve s",
        "max solve s",
        "min MSE",
        "max MSE",
        "failures",
    ]
    return _table(headers, rows)


def _other_optimum(r: dict[str, Any]) -> bool:
    """Whether a converged run of a task with a known other local optimum is at it."""
    if r["task"] not in OTHER_OPTIMA:
        return False
    nodes, objective = OTHER_OPTIMA[r["task"]]
    return r["nodes"] >= nodes and r["objective"] > objective


def _verification(runs: list[dict[str, Any]]) -> list[Block]:
    cols = [(s, sch) for s in ("ipopt", "sqp") for sch in ("hermite_simpson", "trapezoidal")]
    by = {(r["nodes"], r["solver"], r["scheme"]): r for r in runs}
    rows = []
    for n in sorted({r["nodes"] for r in runs}):
        row = [str(n)]
        for solver, scheme in cols:
            r = by.get((n, solver, scheme))
            if r is None:
                row.append("not run")
            elif not r["success"]:
                row.append(f"failed ({r['status']})")
            else:
                other = " (other optimum)" if _other_optimum(r) else ""
                row.append(f"{r['solve_time']:.3f} (J {r['objective']:.3f}{other})")
        rows.append(row)
    names = {"ipopt": "IPOPT", "sqp": "SQP", "hermite_simpson": "Hermite", "trapezoidal": "Trapez."}
    headers = ["N"] + [f"{names[s]} {names[sch]}" for s, sch in cols]
    return [
        Block(
            "p",
            "**Verification results: solution time (s)**, zero initialisation (objective in parentheses; from N = 25 on, J > 55 is a different local optimum, docs/quadrotor.md 6.3).",
        ),
        _table(headers, rows),
    ]


def _failures(store: Store) -> list[Block]:
    runs = store.runs()
    failed = [r for r in runs if not r["success"]]
    blocks = [Block("h", "Missing data points (failed configurations)")]
    if failed:
        groups: dict[tuple, list[int]] = {}
        for r in failed:
            groups.setdefault(
                (r["experiment"], r["task"], r["scheme"], r["init"], r["solver"], r["status"]), []
            ).append(r["nodes"])
        rows = [
            [e, t, sch, init, s, ", ".join(map(str, sorted(ns))), st]
            for (e, t, sch, init, s, st), ns in groups.items()
        ]
        blocks.append(
            Block(
                "p",
                f"{len(failed)} of {len(runs)} runs did not converge (grouped by configuration and status):",
            )
        )
        blocks.append(
            _table(["experiment", "task", "scheme", "init", "solver", "N", "status"], rows)
        )
    else:
        blocks.append(Block("p", f"None: all {len(runs)} runs converged."))
    no_acc = [r for r in runs if r["success"] and r["accuracy_requested"] and r["mse"] is None]
    if no_acc:
        rows = [
            [
                r["experiment"],
                r["scheme"],
                str(r["nodes"]),
                r["solver"],
                r["accuracy_status"] or "–",
            ]
            for r in no_acc
        ]
        blocks.append(
            Block(
                "p",
                "Converged runs without an accuracy value (the TVLQR stabilisation or its simulation failed):",
            )
        )
        blocks.append(_table(["experiment", "scheme", "N", "solver", "accuracy status"], rows))
    return blocks


def _environment(runs: list[dict[str, Any]]) -> list[Block]:
    def distinct(key: str) -> list[dict[str, Any]]:
        seen: list[dict[str, Any]] = []
        for r in runs:
            v = {k: val for k, val in (r[key] or {}).items() if k != "pid"}
            if v and v not in seen:
                seen.append(v)
        return seen

    blocks = [Block("h", "Machine and versions")]
    for key, title in (("machine", "machine"), ("versions", "versions")):
        for v in distinct(key):
            blocks.append(_table([title, "value"], [[k, str(val)] for k, val in v.items()]))
    return blocks


def _write_csv(store: Store, path: Path) -> None:
    names = [n for n in NAMES if n != "solution"]
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=names)
        w.writeheader()
        for r in store.runs():
            w.writerow({k: r[k] for k in names})


def build(directory: str | Path) -> list[Block]:
    """Figures into `directory` and the report's blocks, from its store (StoreError if
    there is none or it is empty)."""
    d = Path(directory)
    store = Store.open(d)
    try:
        runs = store.runs()
        if not runs:
            raise StoreError(
                f"{d}: the benchmark store {store.path} holds no runs yet; run `rusttraj bench ... --out {d}` first"
            )
        exps = store.experiments()
        stamp = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
        ok = sum(r["success"] for r in runs)
        blocks = [
            Block("h", f"rusttraj benchmark report: {d.name}", level=1),
            Block(
                "p",
                f"Built {stamp} from `{store.path.name}`: {len(runs)} runs ({ok} converged) in {len(exps)} experiments. Reproduces the experiments of Pardo et al., *Evaluating direct transcription and nonlinear optimization methods for robot motion planning*, with IPOPT and rusttraj's SQP in place of IPOPT and SNOPT.",
            ),
            Block("h", "Findings"),
            Block("p", "Each conclusion of the paper, tested on this data:"),
            Block(
                "list",
                items=tuple(
                    f"**{f.verdict.upper()}**: {f.claim} {f.evidence}" for f in findings(store)
                ),
            ),
        ]
        for exp in exps:
            exp_runs = store.runs(exp["name"])
            blocks.append(Block("h", f"{exp['title'] or exp['name']} (`{exp['name']}`)"))
            blocks.append(Block("p", _settings(exp["spec"])))
            builder = figures.BUILDERS.get(exp["kind"])
            for name, caption in builder(store, exp, d) if builder else []:
                blocks.append(Block("fig", name, caption=caption))
            if exp["kind"] == "verification":
                blocks.extend(_verification(exp_runs))
            if exp["kind"] == "time_bars":
                blocks.append(_breakdown(exp_runs))
            if len(exp_runs) <= GENERIC_TABLE_MAX_ROWS:
                blocks.append(_run_rows(exp_runs))
            else:
                blocks.append(
                    Block(
                        "p",
                        f"{len(exp_runs)} runs; summary per scheme and solver (every run is in `runs.csv`):",
                    )
                )
                blocks.append(_series_summary(exp_runs))
        blocks.extend(_failures(store))
        blocks.extend(_environment(runs))
        _write_csv(store, d / "runs.csv")
    finally:
        store.close()
    return blocks


def _md_table(b: Block) -> str:
    def cell(s: str) -> str:
        return s.replace("|", "\\|")

    lines = ["| " + " | ".join(map(cell, b.headers)) + " |", "|" + "---|" * len(b.headers)]
    lines += ["| " + " | ".join(map(cell, r)) + " |" for r in b.rows]
    return "\n".join(lines)


def to_markdown(blocks: list[Block]) -> str:
    """The report as Markdown (figures referenced by file name)."""
    out = []
    for b in blocks:
        if b.kind == "h":
            out.append("#" * b.level + " " + b.text)
        elif b.kind == "p":
            out.append(b.text)
        elif b.kind == "list":
            out.append("\n".join(f"- {i}" for i in b.items))
        elif b.kind == "table":
            out.append(_md_table(b))
        elif b.kind == "fig":
            out.append(f"![{b.text}]({b.text})\n\n*{b.caption}*")
    return "\n\n".join(out) + "\n"


def _inline(text: str) -> str:
    s = html.escape(text)
    s = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", s)
    s = re.sub(r"`(.+?)`", r"<code>\1</code>", s)
    return re.sub(r"\*(.+?)\*", r"<em>\1</em>", s)


CSS = (
    "body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;"
    "line-height:1.45}table{border-collapse:collapse;margin:1em 0;font-size:.85em}"
    "td,th{border:1px solid #bbb;padding:.25em .5em;text-align:left}th{background:#eee}"
    "figure{margin:1.5em 0}img{max-width:100%}figcaption{font-size:.9em;color:#333}"
)


def to_html(blocks: list[Block], directory: Path) -> str:
    """The report as one self-contained HTML page (figures embedded)."""
    title = next((b.text for b in blocks if b.kind == "h"), "report")
    out = [
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title><style>{CSS}</style></head><body>"
    ]
    for b in blocks:
        if b.kind == "h":
            out.append(f"<h{b.level}>{_inline(b.text)}</h{b.level}>")
        elif b.kind == "p":
            out.append(f"<p>{_inline(b.text)}</p>")
        elif b.kind == "list":
            out.append("<ul>" + "".join(f"<li>{_inline(i)}</li>" for i in b.items) + "</ul>")
        elif b.kind == "table":
            head = "".join(f"<th>{_inline(h)}</th>" for h in b.headers)
            body = "".join(
                "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in b.rows
            )
            out.append(f"<table><tr>{head}</tr>{body}</table>")
        elif b.kind == "fig":
            data = base64.b64encode((directory / b.text).read_bytes()).decode()
            out.append(
                f"<figure><img alt='{html.escape(b.text)}' src='data:image/png;base64,{data}'><figcaption>{_inline(b.caption)}</figcaption></figure>"
            )
    out.append("</body></html>")
    return "\n".join(out)


def write_report(directory: str | Path) -> tuple[Path, Path]:
    """Rebuilds figures, report.md and report.html of a study directory."""
    d = Path(directory)
    blocks = build(d)
    md, page = d / "report.md", d / "report.html"
    md.write_text(to_markdown(blocks), encoding="utf-8")
    page.write_text(to_html(blocks, d), encoding="utf-8")
    return md, page
