//! Finite-element kernel of the FSI co-simulation (van de Vosse et al., sections 3.1–3.2).
//!
//! * [`element`]: reference cells, the P2+P1 and Q2P1 Crouzeix–Raviart elements (Figure 7)
//!   with isoparametric quadratic geometry;
//! * [`quadrature`]: rules of stated exact degree on every reference cell;
//! * [`mesh`], [`dofmap`]: meshes with named regions, velocity and pressure DOFs;
//! * [`fe`]: basis values, gradients, normals and Jacobians on physical (curved) cells and
//!   facets;
//! * [`sparse`], [`assembly`], [`constraints`], [`linsolve`]: pattern once per mesh,
//!   element residual and Jacobian from one routine, Dirichlet and normal/tangential
//!   constraints (eq. 4), sparse LU with the symbolic factorization reused;
//! * [`stokes`]: the Stokes kernel (the linear part of eq. 9) used to verify the pairs;
//! * [`interface`]: the trace of the velocity space on a boundary region; consistent
//!   nodal forces and nodal values at the exchange (geometry) nodes;
//! * [`locate`]: the cell holding a point and its reference coordinates (the inverse
//!   isoparametric map on curved cells), for immersed (fictitious-domain) interfaces;
//! * [`io`]: Gmsh MSH 4.1 and VTK XML (`.vtu`, `.pvd`) files;
//! * [`verify`]: the finite-difference check of Jacobians used by every process's tests;
//! * [`scene`]: what every process's TOML scene shares (`--set` overrides, sections);
//!   [`plot`]: log–log SVG plots; [`study`]: what the studies share (CSV, plots, h).

pub mod assembly;
pub mod constraints;
pub mod dofmap;
pub mod element;
pub mod fe;
pub mod interface;
pub mod io;
pub mod krylov;
pub mod linsolve;
pub mod locate;
pub mod mesh;
pub mod plot;
pub mod quadrature;
pub mod saddle;
pub mod scene;
pub mod size;
pub mod sparse;
pub mod stokes;
pub mod study;
pub mod verify;

pub use dofmap::DofMap;
pub use element::{CellShape, RefElement};
pub use mesh::{BoundaryFacet, Mesh, Region};

/// One error message naming what is wrong and where.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Error(pub String);

impl Error {
    pub fn new(msg: impl Into<String>) -> Error {
        Error(msg.into())
    }

    /// Prefix the message with where it happened (a file, a key).
    pub fn context(self, what: impl std::fmt::Display) -> Error {
        Error(format!("{what}: {}", self.0))
    }
}

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Error {}

impl From<String> for Error {
    fn from(msg: String) -> Error {
        Error(msg)
    }
}
