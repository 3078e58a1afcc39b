//! Robot model of the ballbot controller: URDF -> kinematic tree, spatial algebra, and the
//! rigid-body algorithms every controller, the simulator and the planner compute with.
//!
//! The split follows Pinocchio: an immutable [`Model`] (joints, bodies, frames) and a reusable
//! [`Data`] workspace; once both exist no algorithm allocates. Conventions (SPEC.md §3): SI
//! units, spatial vectors and Jacobians `[linear; angular]`, Jacobians LOCAL_WORLD_ALIGNED (the
//! [`ReferenceFrame`] variants `*_in` give LOCAL and WORLD),
//! centroidal momentum `[l; k]` about the COM, one coordinate per moving joint (nq = nv),
//! joints in depth-first order with children in document order, frames named after the URDF
//! links and joints. Results agree with Pinocchio to 1e-9 relative (tests/pinocchio.rs).

mod algorithms;
pub mod ballbot;
mod centroidal_derivatives;
mod data;
mod error;
mod model;
mod reference;
pub mod spatial;
mod terms;
mod urdf;

pub use data::Data;
pub use error::ModelError;
pub use model::{AxisKind, Frame, FrameId, FrameKind, Joint, JointKind, Model, PointMass};
pub use reference::ReferenceFrame;
pub use spatial::{Force, Inertia, InertiaAtOrigin, Motion, Se3};
pub use urdf::{
    inertia_tolerance, read_urdf, InertiaDefect, UrdfOptions, UrdfWarning, INERTIA_ABS_TOLERANCE,
    INERTIA_REL_TOLERANCE, MAX_URDF_BYTES, MAX_URDF_DEPTH,
};
