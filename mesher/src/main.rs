//! `mesher`: generate the paper's meshes, convert and inspect mesh files.

use clap::{Args, Parser, Subcommand, ValueEnum};
use fem::{CellShape, Mesh};
use std::path::PathBuf;
use wire::cli::Failure;

#[derive(Parser)]
#[command(
    name = "mesher",
    version,
    about = "Mesh generator for the FSI co-simulation: boxes, skewed boxes, beams and thick-walled tubes with quadratic (curved) cells",
    long_about = "Mesh generator for the FSI co-simulation.\n\nCells are quadratic: 6-node triangles, 9-node quadrilaterals, 10-node tetrahedra, 27-node hexahedra (the geometry nodes of the P2+P1 and Q2P1 Crouzeix-Raviart elements). Tetrahedral meshes split every hexahedral cell into 6 tetrahedra, triangular ones every quadrilateral into 2, as in section 4.1.1 of the paper. Boundary faces are tagged by name; wall layers are cell regions.\n\nOUT ends in .msh (Gmsh MSH 4.1 ASCII, physical names = region names) or .vtu (VTK XML for ParaView, cell data 'region')."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum Shape {
    /// 9-node quadrilateral (2D)
    Quad,
    /// 6-node triangle (2D)
    Tri,
    /// 27-node hexahedron (3D)
    Hex,
    /// 10-node tetrahedron (3D)
    Tet,
}

impl Shape {
    fn cell(self) -> CellShape {
        match self {
            Shape::Quad => CellShape::Quad,
            Shape::Tri => CellShape::Tri,
            Shape::Hex => CellShape::Hex,
            Shape::Tet => CellShape::Tet,
        }
    }
}

#[derive(Args)]
struct BoxArgs {
    /// Space dimension
    #[arg(long, value_parser = clap::value_parser!(u8).range(2..=3))]
    dim: u8,
    /// Cells per edge: one count for all directions, or one per direction (N,M[,K])
    #[arg(long, value_delimiter = ',', required = true, value_parser = clap::value_parser!(u32).range(1..=1000))]
    cells: Vec<u32>,
    /// Cell shape (quad or tri in 2D, hex or tet in 3D)
    #[arg(long, value_enum)]
    shape: Shape,
    /// Lower corner coordinate, the same in every direction
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    min: f64,
    /// Upper corner coordinate, the same in every direction
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    max: f64,
    /// Output file (.msh or .vtu)
    #[arg(long)]
    out: PathBuf,
}

#[derive(Subcommand)]
enum Command {
    /// Serve as the grid-deformation process of a coupled ALE run (launched by the coupler: `[grid]` in the scene; see mesher::serve)
    Serve(wire::serve::ServeArgs),
    /// Rectangle or box [MIN,MAX]^dim; faces xmin xmax ymin ymax (zmin zmax)
    Box(BoxArgs),
    /// Box whose vertical edges lean by --angle degrees towards +x (Figure 11)
    Skewed {
        #[command(flatten)]
        b: BoxArgs,
        /// Lean of the vertical edges in degrees (-89 < angle < 89)
        #[arg(long, allow_negative_numbers = true)]
        angle: f64,
    },
    /// Slender beam (default 10 x 1 x 1, section 4.2.2); faces fixed (x=0), loaded (x=L), ymin ymax zmin zmax
    Beam {
        /// Space dimension
        #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u8).range(2..=3))]
        dim: u8,
        /// Cell shape (quad or tri in 2D, hex or tet in 3D)
        #[arg(long, value_enum)]
        shape: Shape,
        /// Cells along the length
        #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=10000))]
        cells_length: u32,
        /// Cells across the height (and width)
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=1000))]
        cells_cross: u32,
        /// Length L
        #[arg(long, default_value_t = 10.0)]
        length: f64,
        /// Height h (and width)
        #[arg(long, default_value_t = 1.0)]
        height: f64,
        /// Output file (.msh or .vtu)
        #[arg(long)]
        out: PathBuf,
    },
    /// Quarter of a thick-walled tube (Figure 17) with curved walls; faces inner outer ysym (y=0) xsym (x=0) zmin zmax; wall layers as cell regions
    Tube {
        /// Space dimension (2: quarter annulus, plane cross-section)
        #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u8).range(2..=3))]
        dim: u8,
        /// Cell shape (quad or tri in 2D, hex or tet in 3D)
        #[arg(long, value_enum)]
        shape: Shape,
        /// Inner radius
        #[arg(long, default_value_t = 1.0)]
        inner_radius: f64,
        /// Outer radius (used when no --layer is given)
        #[arg(long, default_value_t = 2.0)]
        outer_radius: f64,
        /// Axial length (3D)
        #[arg(long, default_value_t = 1.0)]
        length: f64,
        /// Cells through the wall thickness
        #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u32).range(1..=1000))]
        cells_radial: u32,
        /// Cells around the quarter circumference
        #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(1..=1000))]
        cells_circ: u32,
        /// Cells along the axis (3D)
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=1000))]
        cells_axial: u32,
        /// Wall layer NAME:THICKNESS, from inside out, repeatable (e.g. --layer media:0.26 --layer adventitia:0.13); the outer radius is then inner + total thickness
        #[arg(long, value_parser = parse_layer)]
        layer: Vec<mesher::Layer>,
        /// Output file (.msh or .vtu)
        #[arg(long)]
        out: PathBuf,
    },
    /// The lumen of a quarter tube as an O-grid of hexahedra (faces wall, xsym, ysym, inlet, outlet); its wall nodes are the inner nodes of `tube` with --cells-circ = 2 x --cells-core
    Lumen {
        /// Radius
        #[arg(long, default_value_t = 1.0)]
        radius: f64,
        /// Axial length
        #[arg(long, default_value_t = 1.0)]
        length: f64,
        /// Cells along each side of the core square (the wall gets twice as many around)
        #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=1000))]
        cells_core: u32,
        /// Cells from the core to the wall
        #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=1000))]
        cells_outer: u32,
        /// Cells along the axis
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=1000))]
        cells_axial: u32,
        /// Output file (.msh or .vtu)
        #[arg(long)]
        out: PathBuf,
    },
    /// Convert a mesh between .msh (Gmsh 4.1 ASCII) and .vtu (ASCII)
    Convert {
        /// Input mesh (.msh or .vtu)
        input: PathBuf,
        /// Output mesh (.msh or .vtu)
        output: PathBuf,
    },
    /// Print cell counts, regions and the bounding box of a mesh file
    Info {
        /// Mesh file (.msh or .vtu)
        file: PathBuf,
    },
}

fn parse_layer(s: &str) -> Result<mesher::Layer, String> {
    let (name, t) = s
        .split_once(':')
        .ok_or_else(|| format!("'{s}' is not NAME:THICKNESS"))?;
    let thickness: f64 = t
        .parse()
        .map_err(|_| format!("thickness '{t}' in '{s}' is not a number"))?;
    if name.is_empty() || !(thickness > 0.0) {
        return Err(format!("'{s}' needs a name and a positive thickness"));
    }
    Ok(mesher::Layer {
        name: name.to_string(),
        thickness,
    })
}

fn describe(mesh: &Mesh) -> String {
    let mut s = format!(
        "{} {} cells, {} nodes",
        mesh.num_cells(),
        mesh.shape.name(),
        mesh.nodes.len()
    );
    let cells: Vec<String> = mesh
        .cell_regions
        .iter()
        .map(|r| {
            let n = mesh.cell_tags.iter().filter(|&&t| t == r.tag).count();
            format!("{}({n})", r.name)
        })
        .collect();
    let faces: Vec<String> = mesh
        .boundary_regions
        .iter()
        .map(|r| {
            let n = mesh.boundary.iter().filter(|f| f.tag == r.tag).count();
            format!("{}({n})", r.name)
        })
        .collect();
    s += &format!("; cell regions {}", cells.join(" "));
    s += &format!("; boundary regions {}", faces.join(" "));
    s
}

fn run(cli: Cli) -> Result<(), Failure> {
    let usage = |e: fem::Error| Failure::Usage(e.to_string());
    let (mesh, out) = match cli.command {
        Command::Serve(args) => {
            args.run(|id, name, timeout| mesher::serve::serve(id, name, timeout).map_err(|e| e.0))?;
            return Ok(());
        }
        Command::Box(b) => {
            let (dim, shape) = (b.dim as usize, b.shape.cell());
            check_dim(shape, dim)?;
            let cells: Vec<usize> = b.cells.iter().map(|&c| c as usize).collect();
            let m = mesher::box_mesh(shape, &cells, [b.min; 3], [b.max; 3]).map_err(usage)?;
            (m, b.out)
        }
        Command::Skewed { b, angle } => {
            let (dim, shape) = (b.dim as usize, b.shape.cell());
            check_dim(shape, dim)?;
            let cells: Vec<usize> = b.cells.iter().map(|&c| c as usize).collect();
            let m =
                mesher::skewed_box(shape, &cells, [b.min; 3], [b.max; 3], angle).map_err(usage)?;
            (m, b.out)
        }
        Command::Beam {
            dim,
            shape,
            cells_length,
            cells_cross,
            length,
            height,
            out,
        } => {
            check_dim(shape.cell(), dim as usize)?;
            if !(length > 0.0 && height > 0.0) {
                return Err(Failure::Usage(format!(
                    "--length {length} and --height {height} must be positive"
                )));
            }
            let m = mesher::beam(
                shape.cell(),
                cells_length as usize,
                cells_cross as usize,
                [length, height, height],
            )
            .map_err(usage)?;
            (m, out)
        }
        Command::Tube {
            dim,
            shape,
            inner_radius,
            outer_radius,
            length,
            cells_radial,
            cells_circ,
            cells_axial,
            layer,
            out,
        } => {
            check_dim(shape.cell(), dim as usize)?;
            let layers = if layer.is_empty() {
                if !(outer_radius > inner_radius) {
                    return Err(Failure::Usage(format!(
                        "--outer-radius {outer_radius} must exceed --inner-radius {inner_radius}"
                    )));
                }
                vec![mesher::Layer {
                    name: "wall".into(),
                    thickness: outer_radius - inner_radius,
                }]
            } else {
                layer
            };
            if !(length > 0.0) {
                return Err(Failure::Usage(format!(
                    "--length {length} must be positive"
                )));
            }
            let m = mesher::quarter_tube(
                shape.cell(),
                inner_radius,
                length,
                [
                    cells_radial as usize,
                    cells_circ as usize,
                    cells_axial as usize,
                ],
                &layers,
            )
            .map_err(usage)?;
            (m, out)
        }
        Command::Lumen {
            radius,
            length,
            cells_core,
            cells_outer,
            cells_axial,
            out,
        } => {
            let m = mesher::lumen(
                fem::CellShape::Hex,
                radius,
                length,
                [
                    cells_core as usize,
                    cells_outer as usize,
                    cells_axial as usize,
                ],
            )
            .map_err(usage)?;
            (m, out)
        }
        Command::Convert { input, output } => {
            let m = fem::io::read_mesh(&input).map_err(|e| Failure::Run(e.to_string()))?;
            (m, output)
        }
        Command::Info { file } => {
            let m = fem::io::read_mesh(&file).map_err(|e| Failure::Run(e.to_string()))?;
            let (lo, hi) = m.bounding_box();
            wire::cli::print_line(&format!("{}: {}", file.display(), describe(&m)));
            wire::cli::print_line(&format!("bounding box {lo:?} .. {hi:?}"));
            return Ok(());
        }
    };
    match out.extension().and_then(|e| e.to_str()) {
        Some("msh" | "vtu") => {}
        _ => {
            return Err(Failure::Usage(format!(
                "output '{}' has an unknown extension (allowed: .msh, .vtu)",
                out.display()
            )))
        }
    }
    // every generator's options are checked, and this is the net under them: no mesh
    // with an inverted or flat cell is written
    let (q, cell) = mesher::grid::min_scaled_jacobian(&mesh, &mesh.nodes);
    if !(q > 0.0) {
        return Err(Failure::Usage(format!(
            "the mesh would have an inverted or flat cell {cell} (scaled Jacobian {q:.3e}): check the dimensions given; nothing written"
        )));
    }
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| Failure::Run(format!("cannot create {}: {e}", dir.display())))?;
    }
    fem::io::write_mesh(&out, &mesh).map_err(|e| Failure::Run(e.to_string()))?;
    wire::cli::print_line(&format!("wrote {}: {}", out.display(), describe(&mesh)));
    Ok(())
}

fn check_dim(shape: CellShape, dim: usize) -> Result<(), Failure> {
    mesher::check_shape_dim(shape, dim).map_err(|e| Failure::Usage(e.to_string()))
}

fn main() -> std::process::ExitCode {
    wire::cli::main("mesher", |cli: Cli| run(cli).map(|()| String::new()))
}
