//! HPPS offline tooling, beside the robot-side core crate `hpps`: the synthetic airport
//! renderer ([`synth`]), the closed-loop planner simulator ([`sim`]), the paper's
//! localisation evaluation ([`eval`]) with Xiao's EPnP baseline ([`epnp`]), and PNG
//! plots ([`plot`]). Nothing here is needed on a robot; the dependency runs one way
//! (this crate uses `hpps`, never the reverse).
#![warn(missing_docs)]
pub mod epnp;
pub mod eval;
#[doc(hidden)]
pub mod font;
mod linalg;
pub mod plot;
pub mod sim;
pub mod synth;
