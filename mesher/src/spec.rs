//! One mesh specification for every process: the `mesh = { ... }` table of a scene
//! section (`[fluid]`, `[solid]`, `[grid]`) means the same in each.
//!
//! ```toml
//! mesh = { generator = "box", shape = "hex", cells = 4, min = -1.0, max = 1.0 }
//! mesh = { file = "bend.msh" }          # Gmsh MSH 4.1 or .vtu, relative to the scene file
//! ```
//!
//! | generator | keys (defaults) |
//! |---|---|
//! | `box` | `cells` (one number or one per direction), `min` (0), `max` (1): the cube `[min, max]^dim`; `perturb` (0): move interior nodes by up to this fraction of a cell |
//! | `skewed` | as `box`, with `angle` (0): vertical edges lean by this many degrees (Figure 11) |
//! | `beam` | `size` ([10, 1, 1]): length, height, width; `cells`: n across the height (n·length/height along), [along, across], or [along, across the height, across the width] |
//! | `tube` | quarter tube about z: `inner_radius` (1), `length` (1), `cells` = [radial, circumferential, axial]; the wall layers are the process's (the solid's `[[solid.layer]]`), else one layer `thickness` (1) named after the process |
//! | `lumen` | the O-grid of the quarter pipe inside such a tube: `inner_radius` (1), `length` (1), `cells` = [core, outer, axial] |
//!
//! `tube` and `lumen` also take `half = true` (the half `y ≥ 0`, symmetry plane `ysym`;
//! hexahedra) and `bend = { radius, angle, inlet, outlet }` (the centreline bent towards
//! +x in the plane y = 0 through `angle` degrees after a straight `inlet`, then straight
//! for `outlet`; instead of `length`). The same keys on the lumen and the tube give
//! conforming interfaces. The faces keep their names (the lumen's `inlet`/`outlet`, the
//! tube's `zmin`/`zmax` are the ends; at 90° the outflow end is the plane
//! x = radius + outlet). The grid process slides nodes on Cartesian planes only, so a
//! coupled bend's outflow end must be one: angles of 90° or 180°.
//!
//! `shape` is `quad` or `tri` for `scene.dim = 2`, `hex` or `tet` for 3.

use crate::Layer;
use fem::scene::Cells;
use fem::{CellShape, Error, Mesh};
use serde::Deserialize;
use std::path::Path;

/// The generators.
pub const GENERATORS: [&str; 6] = ["box", "skewed", "beam", "channel", "tube", "lumen"];

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshSpec {
    /// one of [`GENERATORS`] (or leave out and give `file`)
    pub generator: Option<String>,
    /// a .msh or .vtu file (relative to the scene file)
    pub file: Option<String>,
    pub shape: Option<String>,
    #[serde(default)]
    pub cells: Cells,
    /// box, skewed: the cube `[min, max]^dim`
    #[serde(default)]
    pub min: f64,
    #[serde(default = "unit")]
    pub max: f64,
    /// skewed: lean of the vertical edges in degrees
    #[serde(default)]
    pub angle: f64,
    /// box: move every node by up to this fraction of a cell off its regular place,
    /// keeping boundary nodes on their faces (irregular, curved cells)
    #[serde(default)]
    pub perturb: f64,
    /// beam, channel: [length, height, width]
    #[serde(default = "beam_size")]
    pub size: [f64; 3],
    /// every generated mesh: moved by this vector (a channel's wall layer above it)
    #[serde(default)]
    pub origin: [f64; 3],
    /// tube, lumen: the inner radius (of the tube; the lumen's radius)
    #[serde(default = "unit")]
    pub inner_radius: f64,
    /// tube, lumen: axial length (default 1; with `bend`, the bend's centreline length)
    pub length: Option<f64>,
    /// tube, lumen: the half `y ≥ 0` (two quarters, symmetry plane `ysym`; hexahedra)
    #[serde(default)]
    pub half: bool,
    /// tube, lumen: along a bent centreline ([`crate::Bend`]: `radius`, `angle` in
    /// degrees, straight `inlet` and `outlet` lengths) instead of the z axis
    pub bend: Option<crate::Bend>,
    /// tube: the wall thickness where the process gives no layers
    #[serde(default = "unit")]
    pub thickness: f64,
}

fn unit() -> f64 {
    1.0
}

fn beam_size() -> [f64; 3] {
    [10.0, 1.0, 1.0]
}

impl MeshSpec {
    pub fn shape(&self) -> Option<CellShape> {
        self.shape.as_deref().and_then(CellShape::parse)
    }

    /// Check the specification for a scene of dimension `dim`; `key` is where it stands
    /// (`fluid.mesh`). The message names the key, the value and what is allowed.
    pub fn validate(&self, key: &str, dim: usize) -> Result<(), String> {
        let g = match (&self.generator, &self.file) {
            (None, None) => {
                return Err(format!(
                    "{key}: give a generator ({}) or a file",
                    GENERATORS.join(", ")
                ))
            }
            (Some(_), Some(_)) => return Err(format!("{key}: give generator or file, not both")),
            (None, Some(_)) => return Ok(()),
            (Some(g), None) => g.as_str(),
        };
        if !GENERATORS.contains(&g) {
            return Err(format!(
                "{key}.generator = \"{g}\": allowed {}",
                GENERATORS.join(", ")
            ));
        }
        let shape = self.shape.as_deref().unwrap_or("(missing)");
        let allowed = if dim == 2 {
            ["quad", "tri"]
        } else {
            ["hex", "tet"]
        };
        if !allowed.contains(&shape) {
            return Err(format!(
                "{key}.shape = \"{shape}\": allowed {} for scene.dim = {dim}",
                allowed.join(", ")
            ));
        }
        let cells = self.cells.to_vec();
        if cells.is_empty() || cells.iter().any(|&c| c == 0 || c > 1000) {
            return Err(format!("{key}.cells = {cells:?}: each count in 1..=1000"));
        }
        if matches!(g, "tube" | "lumen") && cells.len() != 3 {
            return Err(format!(
                "{key}.cells = {cells:?}: the {g} needs [{}]",
                if g == "tube" {
                    "radial, circumferential, axial"
                } else {
                    "core, outer, axial"
                }
            ));
        }
        if !(self.max > self.min) {
            return Err(format!(
                "{key}.max = {}: must exceed {key}.min = {}",
                self.max, self.min
            ));
        }
        if !(self.perturb >= 0.0 && self.perturb < 0.25) {
            return Err(format!(
                "{key}.perturb = {}: allowed 0 <= perturb < 0.25 (of a cell)",
                self.perturb
            ));
        }
        let positive = [
            ("inner_radius", self.inner_radius),
            ("length", self.length()),
            ("thickness", self.thickness),
        ];
        if (self.half || self.bend.is_some()) && !matches!(g, "tube" | "lumen") {
            return Err(format!(
                "{key}: half and bend are for the tube and lumen generators (got \"{g}\")"
            ));
        }
        if self.half && shape != "hex" {
            return Err(format!(
                "{key}.half = true: hexahedra only (shape = \"hex\"; got \"{shape}\")"
            ));
        }
        if let Some(b) = &self.bend {
            if self.length.is_some() {
                return Err(format!(
                    "{key}: give length or bend, not both (the bend's length is inlet + radius * angle + outlet)"
                ));
            }
            if ![b.radius, b.angle, b.inlet, b.outlet]
                .iter()
                .all(|v| v.is_finite())
            {
                return Err(format!("{key}.bend = {b:?}: every value must be finite"));
            }
            if !(b.radius > 0.0 && b.angle > 0.0 && b.angle <= 180.0) {
                return Err(format!(
                    "{key}.bend: radius = {}, angle = {}: the radius must be positive, the angle in (0, 180] degrees",
                    b.radius, b.angle
                ));
            }
            if !(b.inlet >= 0.0 && b.outlet >= 0.0) {
                return Err(format!(
                    "{key}.bend: inlet = {}, outlet = {}: lengths must be >= 0",
                    b.inlet, b.outlet
                ));
            }
        }
        if let Some((k, v)) = positive.iter().find(|(_, v)| !(*v > 0.0)) {
            return Err(format!("{key}.{k} = {v}: must be positive"));
        }
        if self.origin.iter().any(|v| !v.is_finite()) {
            return Err(format!("{key}.origin = {:?}: must be finite", self.origin));
        }
        if self.size.iter().any(|v| !(*v > 0.0)) {
            return Err(format!("{key}.size = {:?}: must be positive", self.size));
        }
        Ok(())
    }

    /// The axial length of a tube or lumen: `length`, the bend's, or 1.
    pub fn length(&self) -> f64 {
        match (&self.bend, self.length) {
            (Some(b), _) => b.length(),
            (None, Some(l)) => l,
            (None, None) => 1.0,
        }
    }

    /// Build the mesh (a file relative to `base`, which must be of dimension `dim`).
    /// `wall` gives the tube's inner radius and layers where the process has its own (the
    /// solid's layered, residually stressed wall); else the tube is `inner_radius` with
    /// one layer of `thickness` named `region`. Errors name `key`.
    pub fn build(
        &self,
        key: &str,
        base: &Path,
        dim: usize,
        region: &str,
        wall: Option<(f64, Vec<Layer>)>,
    ) -> Result<Mesh, Error> {
        if let Some(file) = &self.file {
            let mesh = fem::io::read_mesh(&base.join(file))
                .map_err(|e| e.context(format!("{key}.file")))?;
            if mesh.dim() != dim {
                return Err(Error::new(format!(
                    "{key}.file = {file}: a {}D mesh for scene.dim = {dim}",
                    mesh.dim()
                )));
            }
            return Ok(mesh);
        }
        let shape = self.shape().expect("validated");
        let cells = self.cells.to_vec();
        let c = |i: usize| *cells.get(i).unwrap_or(&cells[0]);
        let (lo, hi) = ([self.min; 3], [self.max; 3]);
        let mesh = match self.generator.as_deref().expect("validated") {
            "box" => {
                let mut mesh = crate::box_mesh(shape, &cells, lo, hi)?;
                if self.perturb > 0.0 {
                    let h = (self.max - self.min) / *cells.iter().max().expect("cells") as f64;
                    perturb(&mut mesh, self.min, self.max, self.perturb * h);
                }
                mesh
            }
            "skewed" => crate::skewed_box(shape, &cells, lo, hi, self.angle)?,
            "beam" | "channel" => {
                let cells = match cells.as_slice() {
                    [n] => {
                        let along = ((self.size[0] / self.size[1]).round() as usize).max(1) * n;
                        [along, *n, *n]
                    }
                    [a, b] => [*a, *b, *b],
                    _ => [cells[0], cells[1], cells[2]],
                };
                let faces = if self.generator.as_deref() == Some("beam") {
                    crate::BEAM_FACES
                } else {
                    crate::CHANNEL_FACES
                };
                crate::block(shape, cells, self.size, faces)?
            }
            "lumen" => crate::lumen(shape, self.inner_radius, self.length(), [c(0), c(1), c(2)])?,
            _ => {
                let (ri, layers) = wall.unwrap_or_else(|| {
                    (
                        self.inner_radius,
                        vec![Layer {
                            name: region.to_string(),
                            thickness: self.thickness,
                        }],
                    )
                });
                crate::quarter_tube(shape, ri, self.length(), [c(0), c(1), c(2)], &layers)?
            }
        };
        let mut mesh = if self.half {
            crate::half_about_y(&mesh).map_err(|e| e.context(format!("{key}.half")))?
        } else {
            mesh
        };
        if let Some(b) = &self.bend {
            // the tube's outer radius (its layers may be the process's)
            let outer = mesh
                .nodes
                .iter()
                .map(|x| x[0].hypot(x[1]))
                .fold(0.0, f64::max);
            if !(outer < b.radius) {
                return Err(Error::new(format!(
                    "{key}.bend.radius = {}: must exceed the tube's outer radius {outer} (the wall would fold)",
                    b.radius
                )));
            }
            for x in mesh.nodes.iter_mut() {
                *x = b.map(*x);
            }
            mesh.validate()
                .map_err(|e| e.context(format!("{key}.bend")))?;
        }
        if self.origin != [0.0; 3] {
            for x in mesh.nodes.iter_mut() {
                for k in 0..3 {
                    x[k] += self.origin[k];
                }
            }
        }
        Ok(mesh)
    }
}

/// Move every node off its regular place by up to `amp` (a smooth pseudo-random field),
/// keeping nodes on the faces of the cube `[lo, hi]³` on those faces.
fn perturb(mesh: &mut Mesh, lo: f64, hi: f64, amp: f64) {
    let dim = mesh.dim();
    let tol = 1e-12 * (hi - lo);
    let shift = |v: f64, w: f64| {
        if v > lo + tol && v < hi - tol {
            amp * w.sin()
        } else {
            0.0
        }
    };
    for x in mesh.nodes.iter_mut() {
        let s = [0, 1, 2].map(|k| (x[k] - lo) / (hi - lo) * 10.0);
        let (a, b, c) = (x[0], x[1], x[2]);
        x[0] += shift(a, 7.0 * s[1] + 3.0 * s[2] + 1.0);
        x[1] += shift(b, 5.0 * s[0] + 2.0 * s[2] + 2.0);
        if dim == 3 {
            x[2] += shift(c, 3.0 * s[0] + 4.0 * s[1] + 3.0);
        }
    }
}
