//! Solid process (paper sections 2.2, 4.2, 5.1): updated-Lagrange finite-strain solid.
//!
//! So far: the constitutive laws with their consistent spatial tangents ([`material`]) and
//! the mixed displacement–pressure element with its consistent Jacobian ([`kernel`]);
//! load stepping, loads, scenes and the `solid` binary follow (issue 4).

pub mod kernel;
pub mod material;
pub mod solver;
