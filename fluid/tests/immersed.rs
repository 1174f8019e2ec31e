//! The fictitious-domain interface in the fluid (`fluid::immersed`) against Couette flow
//! driven by an immersed sliding line.
//!
//! The channel `[0, 1]²` with walls at rest at `y = 0` and `y = 1`, fully developed at
//! `x = 0` and `x = 1` (tangential velocity zero, no normal stress), and an immersed line
//! `y = y0` across it moving with velocity `(U, 0)`. The exact flow is Couette on both
//! sides, `u = U y/y0` below and `U (1 − y)/(1 − y0)` above, with zero pressure, and the
//! line's traction on the fluid is the jump of the shear stress,
//! `s_fd = μ U (1/y0 + 1/(1 − y0)) e_x`.

use fluid::immersed::{solve_prescribed, ImmersedInterface};
use fluid::scene::Scene;
use fluid::solver::FluidSolver;

const CHANNEL: &str = r#"
[scene]
name = "couette-immersed"
dim = 2

[fluid]
density = 1.0
time_scheme = "steady"
viscosity = { eta0 = 0.1 }
mesh = { generator = "box", shape = "quad", cells = 4 }

[[fluid.boundary]]
regions = ["ymin", "ymax"]
type = "velocity"
value = "zero"

[[fluid.boundary]]
regions = ["xmin", "xmax"]
type = "tangential_velocity"
value = "zero"
"#;

const MU: f64 = 0.1;
const U: f64 = 1.0;

struct Result {
    /// largest velocity error at the velocity nodes, relative to U
    velocity: f64,
    /// L2 velocity error (quadrature on the cells), relative to U
    velocity_l2: f64,
    /// largest and mean multiplier error, relative to the exact traction
    traction_max: f64,
    traction_mean: f64,
    /// the constraint's residual |C_f v − g| at the end
    constraint: f64,
    iterations: Vec<fluid::immersed::Iterate>,
}

fn couette(shape: &str, cells: usize, y0: f64, segments: usize) -> Result {
    let sets = vec![
        ("fluid.mesh.shape".to_string(), format!("\"{shape}\"")),
        ("fluid.mesh.cells".to_string(), cells.to_string()),
    ];
    let s = Scene::parse(CHANNEL, "couette.toml", &sets).unwrap();
    let mut f = FluidSolver::new(&s).unwrap();
    let locator = fem::locate::Locator::new(&f.mesh);
    let vertices: Vec<[f64; 3]> = (0..=segments)
        .map(|k| [k as f64 / segments as f64, y0, 0.0])
        .collect();
    let iface = ImmersedInterface::polyline(&f.mesh, &f.dm, &locator, &vertices, 3, false).unwrap();
    let g = iface.interface_integral(|_| [U, 0.0, 0.0]);
    let mut lambda = vec![0.0; iface.len()];
    f.begin_step(1.0, 1.0).unwrap();
    let iterations = solve_prescribed(&mut f, &iface, &g, &mut lambda, 1e-11, 6).unwrap();
    let exact = |y: f64| {
        if y <= y0 {
            U * y / y0
        } else {
            U * (1.0 - y) / (1.0 - y0)
        }
    };
    let mut velocity: f64 = 0.0;
    for (n, x) in f.dm.vnode_coords.iter().enumerate() {
        velocity = velocity
            .max((f.u[2 * n] - exact(x[1])).abs())
            .max(f.u[2 * n + 1].abs());
    }
    // L2 error by the cells' quadrature
    let mut l2 = 0.0;
    let mut cv = fem::verify::cell_values(&f.mesh, 0).1;
    for c in 0..f.mesh.num_cells() {
        cv.reinit(&f.mesh, c).unwrap();
        let nodes = f.dm.cell_vnodes(c);
        for q in 0..cv.nq() {
            let (mut ux, mut uy) = (0.0, 0.0);
            for (i, &n) in nodes.iter().enumerate() {
                ux += cv.phi(q, i) * f.u[2 * n];
                uy += cv.phi(q, i) * f.u[2 * n + 1];
            }
            l2 += cv.jxw[q] * ((ux - exact(cv.x[q][1])).powi(2) + uy * uy);
        }
    }
    let s_exact = MU * U * (1.0 / y0 + 1.0 / (1.0 - y0));
    let errs: Vec<f64> = (0..iface.segments)
        .map(|j| ((lambda[2 * j] - s_exact).abs().max(lambda[2 * j + 1].abs())) / s_exact)
        .collect();
    let mean_x = (0..iface.segments).map(|j| lambda[2 * j]).sum::<f64>() / iface.segments as f64;
    let gap: Vec<f64> = iface
        .apply(&f.u)
        .iter()
        .zip(&g)
        .map(|(a, b)| a - b)
        .collect();
    Result {
        velocity: velocity / U,
        velocity_l2: l2.sqrt() / U,
        traction_max: errs.iter().cloned().fold(0.0, f64::max),
        traction_mean: (mean_x - s_exact).abs() / s_exact,
        constraint: gap.iter().map(|v| v * v).sum::<f64>().sqrt(),
        iterations,
    }
}

/// The line on cell facets (y0 = 1/2 on 4 cells, one segment per cell): the piecewise
/// linear flow and the constant traction lie in the discrete spaces, so the multiplier
/// solve reproduces them to round-off, quadrilaterals and triangles; the velocity on the
/// line is the line's; a second iteration finds nothing left to do.
#[test]
fn an_immersed_line_on_cell_facets_gives_couette_flow_exactly() {
    for shape in ["quad", "tri"] {
        let r = couette(shape, 4, 0.5, 4);
        println!(
            "{shape}, line on facets: velocity error {:.1e}, traction error {:.1e}, constraint {:.1e}; residuals {:?}",
            r.velocity, r.traction_max, r.constraint, r.iterations
        );
        assert!(r.velocity < 1e-12, "{shape}: {:e}", r.velocity);
        assert!(r.traction_max < 1e-10, "{shape}: {:e}", r.traction_max);
        assert!(r.constraint < 1e-12, "{shape}: {:e}", r.constraint);
        assert!(r.iterations.len() <= 3, "{shape}: {:?}", r.iterations);
    }
}

/// The line through the middle of cells (y0 = 1/2 on 5, 9, 17 cells; a segment per cell
/// width): the kink is inside cells, where the continuous P2 velocity cannot follow it,
/// so the velocity and the traction converge at first order in h (measured 1.01–1.04),
/// while each segment's mean velocity is the line's to round-off.
#[test]
fn an_immersed_line_across_cells_converges_to_couette_flow() {
    for shape in ["quad", "tri"] {
        let mut rows = Vec::new();
        for cells in [5, 9, 17] {
            let r = couette(shape, cells, 0.5, cells);
            println!(
                "{shape}, {cells} cells, line across cells: velocity max {:.3e}, L2 {:.3e}; traction max {:.3e}, mean {:.3e}; constraint {:.1e}; {} iterations",
                r.velocity, r.velocity_l2, r.traction_max, r.traction_mean, r.constraint, r.iterations.len()
            );
            assert!(r.constraint < 1e-11, "{shape}: {:e}", r.constraint);
            rows.push((cells as f64, r));
        }
        let order = |a: f64, b: f64, na: f64, nb: f64| (a / b).ln() / (nb / na).ln();
        let o_l2 = order(
            rows[1].1.velocity_l2,
            rows[2].1.velocity_l2,
            rows[1].0,
            rows[2].0,
        );
        let o_mean = order(
            rows[1].1.traction_mean,
            rows[2].1.traction_mean,
            rows[1].0,
            rows[2].0,
        );
        println!("{shape}: observed order of the L2 velocity error {o_l2:.2}, of the mean traction {o_mean:.2}");
        assert!(o_l2 > 0.85, "{shape}: L2 order {o_l2}");
        assert!(o_mean > 0.85, "{shape}: traction order {o_mean}");
        assert!(rows[2].1.traction_mean < 0.02, "{shape}");
    }
}

/// A point of the interface outside the fluid mesh is named.
#[test]
fn an_interface_outside_the_fluid_is_refused() {
    let s = Scene::parse(CHANNEL, "couette.toml", &[]).unwrap();
    let f = FluidSolver::new(&s).unwrap();
    let locator = fem::locate::Locator::new(&f.mesh);
    for per_cell in [false, true] {
        let e = ImmersedInterface::polyline(
            &f.mesh,
            &f.dm,
            &locator,
            &[[0.5, 0.5, 0.0], [1.5, 0.5, 0.0]],
            2,
            per_cell,
        )
        .unwrap_err();
        assert!(e.0.contains("outside the fluid mesh"), "{}", e.0);
    }
    // per cell, an end may stick out of the mesh by 1 % of its segment (a leaflet's tip
    // pressed onto a curved wall), not more
    let at = |x: f64| [[0.2, 0.5, 0.0], [x, 0.5, 0.0]];
    for (end, ok) in [(1.004, true), (1.02, false)] {
        let r = ImmersedInterface::polyline(&f.mesh, &f.dm, &locator, &at(end), 2, true);
        assert_eq!(r.is_ok(), ok, "an end at x = {end}");
    }
    let start = [[-0.004, 0.5, 0.0], [0.8, 0.5, 0.0]];
    let r = ImmersedInterface::polyline(&f.mesh, &f.dm, &locator, &start, 2, true);
    assert!(r.is_ok(), "a start outside by 0.5 %");
}

/// `C_f` per cell (`per_cell`) integrates the fluid's velocity over a segment that
/// crosses cells to round-off: against the same segment cut by hand at the cells' edges
/// (the box's lines `x, y = k/4`), each piece one cell's, for a velocity field of
/// arbitrary nodal values (a kink at every edge). A segment across the quadrilaterals,
/// and one along a line of edges (a closed valve spanning several cells' edges) on
/// quadrilaterals and triangles. A segment's own Gauss rule does not.
#[test]
fn a_segment_across_cells_is_integrated_exactly_per_cell() {
    for (shape, a, b) in [
        ("quad", [0.13, 0.21], [0.87, 0.64]),
        ("quad", [0.1, 0.5], [0.9, 0.5]),
        ("tri", [0.1, 0.5], [0.9, 0.5]),
        // through the vertices (0.25, 0.25), (0.5, 0.5), (0.75, 0.75)
        ("quad", [0.1, 0.1], [0.9, 0.9]),
    ] {
        let sets = vec![("fluid.mesh.shape".to_string(), format!("\"{shape}\""))];
        let s = Scene::parse(CHANNEL, "couette.toml", &sets).unwrap();
        let f = FluidSolver::new(&s).unwrap();
        let locator = fem::locate::Locator::new(&f.mesh);
        let u = fem::verify::sample(f.u.len(), 3, -1.0, 1.0);
        let at = |s: f64| [a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]), 0.0];
        // the crossings of x = k/4 and y = k/4
        let mut cuts = vec![0.0, 1.0];
        for k in 1..4 {
            let line = k as f64 / 4.0;
            for d in 0..2 {
                if (b[d] - a[d]).abs() > 0.0 {
                    let s = (line - a[d]) / (b[d] - a[d]);
                    if s > 0.0 && s < 1.0 {
                        cuts.push(s);
                    }
                }
            }
        }
        cuts.sort_by(f64::total_cmp);
        cuts.dedup_by(|x, y| (*x - *y).abs() < 1e-12);
        let by_hand: Vec<[f64; 3]> = cuts.iter().map(|&s| at(s)).collect();
        let pieces =
            ImmersedInterface::polyline(&f.mesh, &f.dm, &locator, &by_hand, 3, false).unwrap();
        let exact = pieces
            .apply(&u)
            .chunks(2)
            .fold([0.0, 0.0], |acc, g| [acc[0] + g[0], acc[1] + g[1]]);
        let segment = [at(0.0), at(1.0)];
        let error = |per_cell: bool| {
            let one = ImmersedInterface::polyline(&f.mesh, &f.dm, &locator, &segment, 3, per_cell)
                .unwrap();
            let g = one.apply(&u);
            (g[0] - exact[0]).abs().max((g[1] - exact[1]).abs())
                / exact[0].abs().max(exact[1].abs())
        };
        let (cell, own) = (error(true), error(false));
        println!(
            "{shape} from {a:?} to {b:?}, {} pieces: per cell {cell:.1e}, the segment's own rule {own:.1e}",
            cuts.len() - 1
        );
        assert!(cell < 1e-13, "{shape}: {cell:e}");
        assert!(own > 1e-3, "{shape}: {own:e}");
    }
}

/// The pieces of a segment per cell cover it once: a uniform velocity (1, 1) (every
/// velocity node 1: the basis is nodal, bubbles included) integrates to the segment's length in each component, to
/// round-off, for segments across the cells, through vertices, along edges, and across
/// the triangles' diagonals.
#[test]
fn the_pieces_of_a_segment_cover_it_once() {
    for shape in ["quad", "tri"] {
        let sets = vec![("fluid.mesh.shape".to_string(), format!("\"{shape}\""))];
        let s = Scene::parse(CHANNEL, "couette.toml", &sets).unwrap();
        let f = FluidSolver::new(&s).unwrap();
        let locator = fem::locate::Locator::new(&f.mesh);
        let mut u = vec![0.0; f.u.len()];
        u[..f.dm.num_velocity_dofs()].fill(1.0);
        let segments: [([f64; 2], [f64; 2]); 5] = [
            ([0.13, 0.21], [0.87, 0.64]),
            ([0.1, 0.1], [0.9, 0.9]),
            ([0.9, 0.1], [0.1, 0.9]),
            ([0.25, 0.05], [0.25, 0.95]),
            ([0.0, 0.37], [1.0, 0.37]),
        ];
        for (a, b) in segments {
            let segment = [[a[0], a[1], 0.0], [b[0], b[1], 0.0]];
            let length = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
            let g = ImmersedInterface::polyline(&f.mesh, &f.dm, &locator, &segment, 3, true)
                .unwrap()
                .apply(&u);
            let error = (g[0] - length).abs().max((g[1] - length).abs()) / length;
            assert!(error < 1e-13, "{shape} from {a:?} to {b:?}: {error:e}");
        }
    }
}
