//! Fluid process: unsteady ALE Navier–Stokes with generalized-Newtonian (Carreau–Yasuda)
//! blood on the Crouzeix–Raviart pairs of `fem` (paper sections 2.1, 2.3, 4.1).
//!
//! * [`kernel`]: element residual and Jacobian (weak form eq. 9, Newton eq. 11–14, ALE
//!   convective velocity eq. 39–41);
//! * [`viscosity`]: Carreau–Yasuda (eq. 7–8);
//! * [`solver`]: [`solver::FluidSolver`], one time step at a time (`begin_step` →
//!   `solve` → interface outputs → `commit` or `rollback`): backward Euler (eq. 10) or
//!   BDF2, Newton with reuse of the factorization, boundary conditions (eq. 4), ALE mesh
//!   motion, consistent boundary forces, output;
//! * [`run`]: a run of a scene, standalone a loop over the solver's lifecycle;
//! * [`scene`]: TOML scenes; [`exact`]: Beltrami flow (eq. 66–67), Taylor–Green vortices;
//! * [`study`]: error against spacing, DOFs and run time (Figures 9–10);
//! * [`serve`]: the fluid as a process of a coupled run (the `wire` protocol);
//! * [`immersed`]: the fictitious-domain interface Γ_fd (eq. 46, 48, 65): an immersed
//!   polyline, its coupling operator and the multiplier solve for a prescribed motion.

pub mod exact;
pub mod history;
pub mod immersed;
pub mod kernel;
pub mod run;
pub mod scene;
pub mod serve;
pub mod solver;
pub mod study;
pub mod viscosity;
