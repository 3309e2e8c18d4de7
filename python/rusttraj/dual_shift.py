"""A previous plan's multipliers and working set moved onto a replan's shifted nodes.

A transcription's constraint rows and variables each belong to a node (obstacle and path
rows, terminal rows, the node's states and inputs), to an interval (the defect rows), or
to neither (dT); their names say which ("..., node 7, ...", "..., interval 7, ..."). The
entries of one kind (one state's defects, one obstacle's rows, one input) form a lane over
the nodes or intervals. A replan's node k lies at time `ts[k]` of the previous plan: each
entry of a lane takes the previous lane's values interpolated linearly there (at the
interval's middle for an interval), and the working set the nearer one's status. The
variables of node 0 keep their own multipliers: the states there are fixed to the current
state, and their bound multipliers belong to that start, not to a later node.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from .solver_result import Duals

_WHERE = re.compile(r"\b(node|interval) (\d+)\b")


@dataclass(frozen=True)
class GridLayout:
    """Where each entry (row or variable) of a transcription sits on the grid."""

    lane: np.ndarray
    """Per entry, its lane (-1: on no node or interval, e.g. dT)."""
    index: np.ndarray
    """Per entry, its node or interval index (-1 off the grid)."""
    on_interval: np.ndarray
    """Per entry, whether its lane runs over intervals rather than nodes."""
    table: np.ndarray
    """`table[lane, i]`: the entry of `lane` at node or interval `i` (-1 if none)."""
    lane_names: tuple[str, ...]
    """Per lane, its entries' name without the index ("obstacle 0, node", ...)."""
    off_grid: dict[str, int]
    """The entries on no node or interval (e.g. dT), by name."""


def grid_layout(names: list[str], nodes: int) -> GridLayout:
    """The layout of entries named `names` (a transcription's `row_names()` or
    `variable_names()`) on `nodes` nodes."""
    lanes: dict[str, int] = {}
    off_grid: dict[str, int] = {}
    lane = np.full(len(names), -1, dtype=np.int64)
    index = np.full(len(names), -1, dtype=np.int64)
    on_interval = np.zeros(len(names), dtype=bool)
    for e, name in enumerate(names):
        found = _WHERE.search(name)
        if found is None:
            off_grid[name] = e
            continue
        key = name[: found.start()] + found.group(1) + name[found.end() :]
        lane[e] = lanes.setdefault(key, len(lanes))
        index[e] = int(found.group(2))
        on_interval[e] = found.group(1) == "interval"
    table = np.full((len(lanes), nodes), -1, dtype=np.int64)
    placed = lane >= 0
    table[lane[placed], index[placed]] = np.nonzero(placed)[0]
    return GridLayout(lane, index, on_interval, table, tuple(lanes), off_grid)


def _positions(
    layout: GridLayout, at_nodes: np.ndarray, at_intervals: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The entries of `layout` on the grid, and for each its position on the previous grid
    (`at_nodes[k]` for node k, `at_intervals[k]` for interval k)."""
    placed = np.nonzero(layout.lane >= 0)[0]
    idx = layout.index[placed]
    inter = layout.on_interval[placed]
    pos = np.where(inter, at_intervals[np.minimum(idx, at_intervals.size - 1)], at_nodes[idx])
    return placed, pos


def _neighbours(
    previous: GridLayout, lanes: np.ndarray, pos: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For positions `pos` on lanes `lanes` of the previous grid: its entries before and
    after (-1 where the lane has none) and the weight of the one after. Past a lane's last
    entry the one before is held."""
    a = np.floor(pos).astype(np.int64)
    w = pos - a
    b = np.minimum(a + 1, previous.table.shape[1] - 1)
    ra = previous.table[lanes, a]
    rb = previous.table[lanes, b]
    rb = np.where(rb >= 0, rb, ra)
    w = np.where(rb == ra, 0.0, w)
    return ra, rb, w


def _sources(
    layout: GridLayout, at_nodes: np.ndarray, at_intervals: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each entry: the previous entries before and after its position and the weight
    of the one after (an entry off the grid, or without neighbours, is its own source)."""
    own = np.arange(layout.lane.size)
    before, after, weight = own.copy(), own.copy(), np.zeros(own.size)
    placed, pos = _positions(layout, at_nodes, at_intervals)
    if placed.size == 0:
        return before, after, weight
    ra, rb, w = _neighbours(layout, layout.lane[placed], pos)
    ok = ra >= 0
    before[placed[ok]], after[placed[ok]], weight[placed[ok]] = ra[ok], rb[ok], w[ok]
    return before, after, weight


def _snapped(positions: np.ndarray) -> np.ndarray:
    """Positions within 1e-9 of a node or interval index set on it, so that the nodes of
    an unshifted or whole-node-shifted grid take their values exactly."""
    nearest = np.round(positions)
    return np.where(np.abs(positions - nearest) < 1e-9, nearest, positions)


def _moved(values: np.ndarray, src: tuple[np.ndarray, np.ndarray, np.ndarray]) -> np.ndarray:
    before, after, w = src
    return (1.0 - w) * values[before] + w * values[after]


def _nearer(status: np.ndarray, src: tuple[np.ndarray, np.ndarray, np.ndarray]) -> np.ndarray:
    before, after, w = src
    return np.where(w < 0.5, status[before], status[after]).astype(np.int8)


def shift_duals(
    duals: Duals,
    rows: GridLayout,
    variables: GridLayout,
    ts: np.ndarray,
    dt_previous: float,
) -> Duals:
    """`duals` of the previous plan (node spacing `dt_previous`) on the new nodes, which lie
    at the previous plan's times `ts`; positions past the previous plan's end are held at
    its last node or interval."""
    nodes = ts.size
    at_nodes = _snapped(np.clip(ts / dt_previous, 0.0, nodes - 1))
    at_intervals = _snapped(np.clip(0.5 * (ts[:-1] + ts[1:]) / dt_previous - 0.5, 0.0, nodes - 2))
    row_src = _sources(rows, at_nodes, at_intervals)
    var_src = _sources(variables, at_nodes, at_intervals)
    start = np.nonzero(variables.index == 0)[0]  # node 0 keeps its own
    for part in var_src[:2]:
        part[start] = start
    var_src[2][start] = 0.0
    z_lo, z_hi = (_moved(np.asarray(z), var_src) for z in duals.bound_multipliers)
    working = None
    if duals.working_set is not None:
        on_rows, on_vars = (np.asarray(a) for a in duals.working_set)
        working = (_nearer(on_rows, row_src), _nearer(on_vars, var_src))
    return Duals(_moved(np.asarray(duals.multipliers), row_src), (z_lo, z_hi), working)


def same_kinds(old: GridLayout, new: GridLayout) -> bool:
    """Whether two layouts (of one model and scheme, on any numbers of nodes) have the same
    lanes and the same entries off the grid, so that `regrid_duals` can map one onto the
    other."""
    return old.lane_names == new.lane_names and old.off_grid.keys() == new.off_grid.keys()


def _regridded(values: np.ndarray, old: GridLayout, new: GridLayout) -> np.ndarray:
    """`values` of the entries of `old` at the entries of `new` (`same_kinds`), over the
    same duration: each new entry takes its lane's old values interpolated linearly at
    its node's (or its interval middle's) place on the old grid, the nearest old entry of
    its lane where only one neighbour has one (a lane on the last node only), and an
    entry off the grid the same-named one's."""
    old_n, new_n = old.table.shape[1], new.table.shape[1]
    out = np.zeros(new.lane.size)
    for name, e in new.off_grid.items():
        out[e] = values[old.off_grid[name]]
    r = (old_n - 1) / (new_n - 1)
    k = np.arange(new_n)
    at_nodes = _snapped(np.clip(k * r, 0.0, old_n - 1))
    at_intervals = _snapped(np.clip((k[:-1] + 0.5) * r - 0.5, 0.0, old_n - 2))
    placed, pos = _positions(new, at_nodes, at_intervals)
    # The same lane numbers in both layouts (same_kinds).
    ra, rb, w = _neighbours(old, new.lane[placed], pos)
    ra = np.where(ra >= 0, ra, rb)  # no old entry before: the one after
    w = np.where(ra == rb, 0.0, w)
    ok = ra >= 0
    out[placed[ok]] = (1.0 - w[ok]) * values[ra[ok]] + w[ok] * values[rb[ok]]
    return out


def regrid_duals(
    duals: Duals, rows: tuple[GridLayout, GridLayout], variables: tuple[GridLayout, GridLayout]
) -> Duals:
    """`duals` of a solve on another number of nodes (`rows` and `variables`: the old and
    the new layouts, `same_kinds`) on the new nodes, over the same duration
    (`_regridded`); without a working set."""
    z_lo, z_hi = (_regridded(np.asarray(z), *variables) for z in duals.bound_multipliers)
    return Duals(_regridded(np.asarray(duals.multipliers), *rows), (z_lo, z_hi), None)
