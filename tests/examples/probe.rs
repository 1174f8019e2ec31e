use fem::fe::{default_degree, CellValues};
use fem::quadrature::Quadrature;
use fem::CellShape;
use fsi_tests::Manufactured;
fn main() {
    let shape = CellShape::parse(&std::env::args().nth(1).unwrap()).unwrap();
    let n: usize = std::env::args().nth(2).unwrap().parse().unwrap();
    let mesh = mesher::box_mesh(shape, &[n], [0.0; 3], [1.0; 3]).unwrap();
    let ms = Manufactured {
        dim: mesh.dim(),
        mu: 1.0,
    };
    let mode = std::env::args().nth(3).unwrap_or_default();
    let zero = mode == "zero";
    let fz = |x: [f64; 3]| {
        let f = ms.f(x);
        let u = ms.u(x);
        let k = mesh.dim() as f64 * std::f64::consts::PI.powi(2);
        if zero {
            [f[0] - k * u[0], f[1] - k * u[1], f[2] - k * u[2]]
        } else {
            f
        }
    };
    let uz = |x: [f64; 3]| if zero { [0.0; 3] } else { ms.u(x) };
    let s = fem::stokes::solve_dirichlet(&mesh, 1.0, &fz, &uz).unwrap();
    let dm = &s.dofmap;
    let q = Quadrature::for_shape(shape, default_degree(shape) + 3);
    let mut cv = CellValues::new(&dm.geometry, &dm.element, &q);
    let e = fem::assembly::l2_errors(&mesh, dm, &mut cv, &s.solution, uz, |x| ms.p(x)).unwrap();
    println!("{:?}", e);
    // per-cell constant pressure vs exact cell mean
    let mut worst = vec![];
    for c in 0..mesh.num_cells() {
        cv.reinit(&mesh, c).unwrap();
        let mut pm = 0.0;
        let mut v = 0.0;
        for qq in 0..cv.nq() {
            pm += cv.jxw[qq] * ms.p(cv.x[qq]);
            v += cv.jxw[qq];
        }
        worst.push((s.solution[dm.pressure_dof(c, 0)] - pm / v, c, cv.centroid));
    }
    let mean: f64 = worst.iter().map(|w| w.0).sum::<f64>() / worst.len() as f64;
    worst.sort_by(|a, b| (b.0 - mean).abs().total_cmp(&(a.0 - mean).abs()));
    for w in &worst[..6] {
        println!("cell {} at {:?}: p0 err {:.3e}", w.1, w.2, w.0 - mean);
    }
    let mut med: Vec<f64> = worst.iter().map(|w| (w.0 - mean).abs()).collect();
    med.sort_by(|a, b| a.total_cmp(b));
    println!("median {:.3e}", med[med.len() / 2]);
}
