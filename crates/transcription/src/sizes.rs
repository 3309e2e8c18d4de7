//! The sizes of a transcription, computed with checked arithmetic before anything is
//! allocated, and fallible allocation of its buffers: a node count from a user becomes an
//! error naming `nodes`, never an aborted process.

use crate::problem::ProblemError;

/// Counts that fix every buffer of a transcription on `nodes` nodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Sizes {
    /// Number of nodes.
    pub nodes: usize,
    /// Number of variables.
    pub n: usize,
    /// Number of constraint rows.
    pub m: usize,
    /// Structural non-zeros of the constraint Jacobian.
    pub jac_nnz: usize,
    /// Upper bound on the structural non-zeros of the Lagrangian Hessian (before merging
    /// the entries that node and interval blocks share).
    pub hess_max: usize,
    /// Estimated bytes of everything above.
    pub bytes: usize,
}

/// Per-node and per-interval counts of a transcription, independent of `nodes`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Shape {
    pub nx: usize,
    pub nz: usize,
    /// Terminal constraint rows (`nx` or 0).
    pub terminal_rows: usize,
    pub obstacles: usize,
    /// Structural entries of one interval's defect block.
    pub defect_entries: usize,
    /// Lower-triangle entries of one node's Hessian block.
    pub node_hess_entries: usize,
    /// Lower-triangle entries of one interval's Hessian block.
    pub interval_hess_entries: usize,
    /// Path-constraint rows per node.
    pub path_rows: usize,
    /// Structural entries of one node's path-constraint Jacobian.
    pub path_entries: usize,
    /// Lower-triangle entries of the terminal cost's Hessian.
    pub terminal_hess_entries: usize,
}

/// Bytes per Hessian entry while the structure is built: row, column, one node or
/// interval map slot, and a hash-map slot (key, value, control byte, load-factor slack).
const HESS_ENTRY_BYTES: usize = 3 * 8 + 40;

impl Sizes {
    /// The sizes for `nodes` nodes, or an error naming `nodes` if they overflow or need
    /// more memory than the machine has.
    pub(crate) fn new(shape: &Shape, nodes: usize) -> Result<Sizes, ProblemError> {
        let sizes = Self::checked(shape, nodes).ok_or_else(|| {
            ProblemError(format!(
                "nodes: {nodes} nodes imply sizes beyond this machine's address space \
                 ({} variables per node); use fewer nodes",
                shape.nz
            ))
        })?;
        if let Some(total) = physical_memory() {
            if sizes.bytes as u64 > total {
                return Err(ProblemError(format!(
                    "nodes: {nodes} nodes imply {} variables, {} constraint rows and about \
                     {} for the NLP alone, more than this machine's {} of memory; use fewer nodes",
                    sizes.n,
                    sizes.m,
                    human_bytes(sizes.bytes as f64),
                    human_bytes(total as f64)
                )));
            }
        }
        Ok(sizes)
    }

    fn checked(s: &Shape, nodes: usize) -> Option<Sizes> {
        let intervals = nodes.checked_sub(1)?;
        let n = nodes.checked_mul(s.nz)?.checked_add(1)?;
        let m = intervals
            .checked_mul(s.nx)?
            .checked_add(s.terminal_rows)?
            .checked_add(nodes.checked_mul(s.obstacles)?)?
            .checked_add(nodes.checked_mul(s.path_rows)?)?;
        let jac_nnz = intervals
            .checked_mul(s.defect_entries)?
            .checked_add(s.terminal_rows)?
            .checked_add(nodes.checked_mul(s.obstacles)?.checked_mul(2)?)?
            .checked_add(nodes.checked_mul(s.path_entries)?)?;
        let hess_max = nodes
            .checked_mul(s.node_hess_entries)?
            .checked_add(intervals.checked_mul(s.interval_hess_entries)?)?
            .checked_add(s.terminal_hess_entries)?;
        // f, jac, mu, model Hessian at the nodes; z, f, jac, multipliers, gradient, model
        // Hessian at the midpoints; each block's Hessian values; two cached points of n.
        let hess_block = s.nz.checked_mul(s.nz)?;
        let per_node =
            s.nx.checked_mul(s.nz)?
                .checked_add(s.nx.checked_mul(2)?)?
                .checked_add(hess_block)?;
        let per_interval =
            s.nx.checked_mul(s.nz)?
                .checked_add(s.nx.checked_mul(2)?.checked_add(s.nz.checked_mul(2)?)?)?
                .checked_add(hess_block)?;
        let scratch = nodes
            .checked_mul(per_node)?
            .checked_add(intervals.checked_mul(per_interval)?)?
            .checked_add(hess_max)?
            .checked_add(n.checked_mul(2)?)?;
        let floats = n
            .checked_mul(2)?
            .checked_add(m.checked_mul(2)?)?
            .checked_add(jac_nnz.checked_mul(2)?)?
            .checked_add(scratch)?;
        let bytes = floats
            .checked_mul(8)?
            .checked_add(hess_max.checked_mul(HESS_ENTRY_BYTES)?)?;
        Some(Sizes {
            nodes,
            n,
            m,
            jac_nnz,
            hess_max,
            bytes,
        })
    }

    /// `len` copies of `value`, or an error naming `nodes` if the allocation fails.
    pub(crate) fn filled<T: Clone>(&self, len: usize, value: T) -> Result<Vec<T>, ProblemError> {
        let mut v = self.reserved(len)?;
        v.resize(len, value);
        Ok(v)
    }

    /// An empty vector with room for `len` elements, or an error naming `nodes`.
    pub(crate) fn reserved<T>(&self, len: usize) -> Result<Vec<T>, ProblemError> {
        let mut v = Vec::new();
        v.try_reserve_exact(len)
            .map_err(|_| self.allocation_failed())?;
        Ok(v)
    }

    /// The error for a failed allocation.
    pub(crate) fn allocation_failed(&self) -> ProblemError {
        ProblemError(format!(
            "nodes: {} nodes need about {} for the NLP and the allocation failed; use fewer nodes",
            self.nodes,
            human_bytes(self.bytes as f64)
        ))
    }
}

/// Total physical memory in bytes, where the platform reports it (Linux `/proc/meminfo`).
fn physical_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kib.checked_mul(1024)
}

/// `bytes` with a binary unit, e.g. `"3.2 GiB"`.
fn human_bytes(bytes: f64) -> String {
    let units = ["B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    let mut value = bytes;
    let mut unit = 0;
    while value >= 1024.0 && unit + 1 < units.len() {
        value /= 1024.0;
        unit += 1;
    }
    format!("{value:.1} {}", units[unit])
}

#[cfg(test)]
mod tests {
    use super::*;

    const BALLBOT: Shape = Shape {
        nx: 10,
        nz: 13,
        terminal_rows: 10,
        obstacles: 2,
        defect_entries: 100,
        node_hess_entries: 50,
        interval_hess_entries: 300,
        path_rows: 0,
        path_entries: 0,
        terminal_hess_entries: 0,
    };

    #[test]
    fn counts_match_the_layout() {
        let s = Sizes::checked(&BALLBOT, 100).unwrap();
        assert_eq!(s.n, 100 * 13 + 1);
        assert_eq!(s.m, 99 * 10 + 10 + 200);
        assert_eq!(s.jac_nnz, 99 * 100 + 10 + 400);
        assert_eq!(s.hess_max, 100 * 50 + 99 * 300);
    }

    #[test]
    fn overflowing_node_counts_are_errors_naming_nodes() {
        for nodes in [usize::MAX, 1 << 62, usize::MAX / 13 + 1] {
            let err = Sizes::new(&BALLBOT, nodes).unwrap_err();
            assert!(err.0.starts_with("nodes: "), "{err}");
            assert!(err.0.contains(&nodes.to_string()), "{err}");
        }
    }

    #[test]
    fn units() {
        assert_eq!(human_bytes(512.0), "512.0 B");
        assert_eq!(human_bytes(3.5 * 1024.0 * 1024.0 * 1024.0), "3.5 GiB");
    }
}
