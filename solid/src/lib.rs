//! Solid process (paper sections 2.2, 4.2, 5.1): updated-Lagrange finite-strain solid on
//! the Crouzeix–Raviart pairs of `fem`, in 3D and in plane strain (2D meshes),
//! quasi-static or with inertia.
//!
//! * [`material`]: constitutive laws with their consistent spatial tangents (eq. 18–22,
//!   32–34): neo-Hookean, fibre-reinforced (Holzapfel–Gasser–Ogden), compressible
//!   neo-Hookean, St Venant–Kirchhoff;
//! * [`kernel`]: the mixed displacement–pressure element, residual and consistent
//!   Jacobian from one routine (eq. 23–31), with an initial deformation `F₀` at the
//!   integration points for residual stress, 3D or plane strain;
//! * [`dynamics`]: inertia, the generalized-α integrator, the consistent mass;
//! * [`seat`]: one-sided supports of nodes (a flexible valve's seat, by penalty);
//! * [`solver`]: follower pressure, dead tractions, load paths with automatic cutback;
//! * [`reference`]: uniaxial tension, beam bending, the layered tube with residual
//!   stress (semi-analytic);
//! * [`scene`], [`run`], [`study`]: TOML scenes, runs with checks against the
//!   reference, error against size and run time;
//! * [`serve`]: the solid as a process of a coupled run (the `wire` protocol).

pub mod dynamics;
pub mod immersed;
pub mod kernel;
pub mod material;
pub mod reference;
pub mod run;
pub mod scene;
pub mod seat;
pub mod serve;
pub mod solver;
pub mod study;
