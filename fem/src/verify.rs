//! Verification helpers shared by the tests of every process.

/// Largest mismatch between the Jacobian `J` and a central difference of the residual
/// along `dir`: `max_a |(J dir)_a − (R(s + h dir) − R(s − h dir))_a / 2h| / max|J|`,
/// with `eval(state) = (J row-major n×n, R)`.
pub fn jacobian_mismatch(
    state: &[f64],
    dir: &[f64],
    h: f64,
    eval: impl Fn(&[f64]) -> (Vec<f64>, Vec<f64>),
) -> f64 {
    let n = state.len();
    let (ke, _) = eval(state);
    let sp: Vec<f64> = state.iter().zip(dir).map(|(s, d)| s + h * d).collect();
    let sm: Vec<f64> = state.iter().zip(dir).map(|(s, d)| s - h * d).collect();
    let (rp, rm) = (eval(&sp).1, eval(&sm).1);
    let scale = ke.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    (0..n)
        .map(|a| {
            let jd: f64 = (0..n).map(|b| ke[a * n + b] * dir[b]).sum();
            (jd - (rp[a] - rm[a]) / (2.0 * h)).abs() / scale
        })
        .fold(0.0, f64::max)
}

/// [`jacobian_mismatch`] of an element kernel: `kernel` fills the element Jacobian and
/// residual of a [`crate::assembly::Local`] at the given state (n DOFs).
pub fn element_mismatch(
    state: &[f64],
    dir: &[f64],
    h: f64,
    kernel: impl Fn(&mut crate::assembly::Local),
) -> f64 {
    let n = state.len();
    jacobian_mismatch(state, dir, h, |s: &[f64]| {
        let (mut ke, mut re) = (vec![0.0; n * n], vec![0.0; n]);
        kernel(&mut crate::assembly::Local {
            state: s,
            ke: &mut ke,
            re: &mut re,
        });
        (ke, re)
    })
}

/// The DOF map of `mesh` and the cell values (default quadrature) of cell `cell`.
pub fn cell_values(mesh: &crate::Mesh, cell: usize) -> (crate::DofMap, crate::fe::CellValues) {
    let dm = crate::DofMap::new(mesh);
    let q =
        crate::quadrature::Quadrature::for_shape(mesh.shape, crate::fe::default_degree(mesh.shape));
    let mut cv = crate::fe::CellValues::new(&dm.geometry, &dm.element, &q);
    cv.reinit(mesh, cell).expect("a valid cell");
    (dm, cv)
}

/// A deterministic pseudo-random vector in `[lo, hi)` (for test states and directions).
pub fn sample(n: usize, seed: usize, lo: f64, hi: f64) -> Vec<f64> {
    (0..n)
        .map(|i| {
            let k = (i * 7919 + seed * 104_729) % 1009;
            lo + (hi - lo) * k as f64 / 1009.0
        })
        .collect()
}
