//! Size guards: what a mesh or a system will take in memory, estimated before it is
//! built, against what this machine has. A run that cannot fit is refused with its
//! estimate and the limit, not aborted by a failed allocation minutes later; a large
//! one prints its estimate.
//!
//! The limit is `scene.max_memory_gib` (a scene key every process reads), else the
//! environment's `FSI_MAX_MEMORY_GIB`, else the memory available now
//! (`MemAvailable` of /proc/meminfo). Raising it is the override.
//!
//! The estimates are bounds of the structures we build, not measurements of a run: a
//! mesh holds its nodes (3 f64) and cells (one index per node); a system holds the
//! matrix entries (an upper bound: every cell's element matrix counted once,
//! `dofs_per_cell²` entries of 8 bytes for the value and 8 for the index) and a direct
//! solver's factors. The factors' entries against that bound, measured (the LDLᵀ's
//! symbolic analysis, `SymmetricLdlt::factor_entries`, Q2P1/P2+P1 on boxes): 1.30
//! (2 443 DOFs) and 2.95 (16 787) on hexahedra, 1.66 (7 467) and 4.12 (55 827) on
//! tetrahedra, 1.47 and 1.00 on 32² quadrilaterals and triangles. Taken as
//! `3 (N / 16 787)^{1/3}` in 3D (nested dissection's `N^{4/3}` fill) and 1.5 in 2D, and
//! twice that for an LU's two factors.

use crate::Error;

/// A memory estimate in bytes and what it is of.
#[derive(Clone, Debug)]
pub struct Estimate {
    pub what: String,
    pub bytes: f64,
}

/// The estimate of a structured mesh with `cells` cells of `nodes_per_cell` nodes and
/// `nodes` nodes.
pub fn mesh(cells: f64, nodes: f64, nodes_per_cell: usize) -> Estimate {
    Estimate {
        what: format!("a mesh of {cells:.3e} cells and {nodes:.3e} nodes"),
        bytes: nodes * 24.0 + cells * nodes_per_cell as f64 * 8.0,
    }
}

/// The estimate of a finite-element system of `dofs` unknowns on `cells` cells of
/// `dofs_per_cell` each in `dim` dimensions, with an LU's factors.
pub fn system(dofs: usize, cells: usize, dofs_per_cell: usize, dim: usize) -> Estimate {
    let entries = cells as f64 * (dofs_per_cell * dofs_per_cell) as f64;
    let fill = match dim {
        3 => 3.0 * (dofs as f64 / 16_787.0).cbrt().max(1.0),
        _ => 1.5,
    };
    let factors = 2.0 * fill * entries;
    Estimate {
        what: format!("{dofs} DOFs on {cells} cells (the matrix and its LU)"),
        bytes: (entries + factors) * 16.0 + dofs as f64 * 8.0 * 10.0,
    }
}

/// The estimate of a system solved without a factorization of it
/// ([`crate::saddle`]): the matrix, `krylov` pairs of basis vectors (flexible GMRES keeps
/// two per iteration) and the state vectors. The preconditioner's own factor (the
/// pressure operator's) checks its size when it is analysed ([`factors`]).
pub fn system_iterative(
    dofs: usize,
    cells: usize,
    dofs_per_cell: usize,
    krylov: usize,
) -> Estimate {
    let entries = cells as f64 * (dofs_per_cell * dofs_per_cell) as f64;
    Estimate {
        what: format!("{dofs} DOFs on {cells} cells (the matrix and {krylov} Krylov iterations)"),
        bytes: entries * 16.0 + dofs as f64 * 8.0 * (10.0 + 2.0 * krylov as f64),
    }
}

/// The memory a run may use, in bytes: `scene.max_memory_gib` if given, else
/// `FSI_MAX_MEMORY_GIB`, else what /proc/meminfo says is available (None if unknown).
pub fn limit(scene_gib: Option<f64>) -> Option<(f64, &'static str)> {
    if let Some(g) = scene_gib {
        return Some((g * GIB, "scene.max_memory_gib"));
    }
    if let Some(g) = std::env::var("FSI_MAX_MEMORY_GIB")
        .ok()
        .and_then(|v| v.parse::<f64>().ok())
    {
        return Some((g * GIB, "FSI_MAX_MEMORY_GIB"));
    }
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let kib: f64 = info
        .lines()
        .find(|l| l.starts_with("MemAvailable:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()?;
    Some((kib * 1024.0, "the memory available on this machine"))
}

const GIB: f64 = 1024.0 * 1024.0 * 1024.0;

thread_local! {
    /// The scene's limit (`scene.max_memory_gib`) for the factorizations' own check on
    /// this thread ([`factors`], [`set_scene_limit`]).
    static SCENE_LIMIT_GIB: std::cell::Cell<Option<f64>> = const { std::cell::Cell::new(None) };
}

/// Set the scene's limit (`scene.max_memory_gib`) the factorizations built on this thread
/// check against ([`factors`]): the fluid and the solid set it from their scene when
/// they build their system (one scene per thread: a process, or a test).
pub fn set_scene_limit(gib: Option<f64>) {
    SCENE_LIMIT_GIB.with(|c| c.set(gib));
}

/// Refuse a direct solver's factorization of `n` unknowns whose factors (`entries`
/// values of 8 bytes) and workspace (`workspace` bytes), as its symbolic analysis gives
/// them, exceed the limit (the one of [`check`], with the scene's of
/// [`set_scene_limit`]): the estimate of [`system`] is a bound by a fitted fill, this is the
/// ordering's own — on a 3D mesh it can be several times more (a 432k-DOF tetrahedral
/// Beltrami system asked one allocation of 33.6 GB, its estimate 16.5 GiB).
pub fn factors(what: &str, n: usize, entries: usize, workspace: usize) -> Result<(), Error> {
    let bytes = entries as f64 * 8.0 + workspace as f64;
    if let Some((max, source)) = limit(SCENE_LIMIT_GIB.with(|c| c.get())) {
        if bytes > max {
            // (faer's partial-pivoting LU knows only its workspace before it factors)
            let parts = match entries {
                0 => format!("its workspace, {:.1} GiB", workspace as f64 / GIB),
                _ => format!(
                    "{entries} factor entries, {:.1} GiB of workspace",
                    workspace as f64 / GIB
                ),
            };
            return Err(Error::new(format!(
                "the {what} factorization of {n} unknowns needs {:.1} GiB by its symbolic analysis ({parts}), more than the {:.1} GiB of {source}: use a coarser mesh, or raise scene.max_memory_gib (or FSI_MAX_MEMORY_GIB) if memory will be freed",
                bytes / GIB,
                max / GIB
            )));
        }
    }
    if bytes > GIB {
        eprintln!(
            "{what}: {n} unknowns, {:.1} GiB of factors and workspace",
            bytes / GIB
        );
    }
    Ok(())
}

/// Refuse `e` if it exceeds the limit, naming both and the override; print it (as
/// `process`) when it is large (over 1 GiB) so a long run says what it will take.
pub fn check(process: &str, e: &Estimate, scene_gib: Option<f64>) -> Result<(), Error> {
    if let Some((max, source)) = limit(scene_gib) {
        if e.bytes > max {
            return Err(Error::new(format!(
                "{} would need about {:.1} GiB, more than the {:.1} GiB of {source}: use a coarser mesh, or raise scene.max_memory_gib (or FSI_MAX_MEMORY_GIB) if the estimate is too cautious",
                e.what,
                e.bytes / GIB,
                max / GIB
            )));
        }
    }
    if e.bytes > GIB {
        eprintln!("{process}: {} — about {:.1} GiB", e.what, e.bytes / GIB);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_beyond_the_limit_is_refused_with_its_estimate() {
        // a million Q2P1 hexahedra: 27·3 + 4 DOFs per cell
        let e = system(28_000_000, 1_000_000, 85, 3);
        let err = check("fluid", &e, Some(8.0)).unwrap_err().0;
        assert!(
            err.contains("28000000 DOFs") && err.contains("8.0 GiB of scene.max_memory_gib"),
            "{err}"
        );
        assert!(check("fluid", &system(4_000, 100, 85, 3), Some(8.0)).is_ok());
        // what this machine reports is a positive number of bytes
        let (bytes, _) = limit(None).expect("/proc/meminfo");
        assert!(bytes > 0.0);
    }

    /// The factorization's own check uses the scene's limit: a billion factor entries
    /// (7.5 GiB) beyond 4 GiB are refused by name, a small one passes; a real LDLᵀ's
    /// symbolic analysis is checked before anything is allocated.
    #[test]
    fn a_factorization_beyond_the_limit_is_refused_by_its_symbolic_size() {
        set_scene_limit(Some(4.0));
        let err = factors("LDLT", 300_000, 1_000_000_000, 1 << 30)
            .unwrap_err()
            .0;
        assert!(
            err.contains("LDLT factorization of 300000 unknowns needs 8.5 GiB")
                && err.contains("1000000000 factor entries, 1.0 GiB of workspace")
                && err.contains("4.0 GiB of scene.max_memory_gib"),
            "{err}"
        );
        assert!(factors("LDLT", 1_000, 100_000, 0).is_ok());
        let err = factors("LU", 300_000, 0, 5 << 30).unwrap_err().0;
        assert!(err.contains("(its workspace, 5.0 GiB)"), "{err}");
        // a 5x5 grid Laplacian's LDLT: 1e-9 GiB is less than any factor
        set_scene_limit(Some(1e-9));
        let n: usize = 25;
        let (mut row_ptr, mut col_idx) = (vec![0], Vec::new());
        for i in 0..n {
            for j in [i.wrapping_sub(5), i.wrapping_sub(1), i, i + 1, i + 5] {
                if j < n {
                    col_idx.push(j);
                }
            }
            row_ptr.push(col_idx.len());
        }
        let pattern = std::sync::Arc::new(crate::sparse::Pattern {
            n,
            row_ptr,
            col_idx,
        });
        let err = crate::linsolve::SymmetricLdlt::new(pattern)
            .err()
            .expect("refused")
            .0;
        assert!(err.contains("LDLT factorization of 25 unknowns"), "{err}");
        set_scene_limit(None);
    }
}
