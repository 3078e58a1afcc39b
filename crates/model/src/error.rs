//! Typed errors of model loading and of the algorithms' inputs.

use thiserror::Error;

use crate::urdf::InertiaDefect;

/// Everything that can be wrong with a URDF or with an algorithm's input. Each variant names
/// the element (link, joint, frame or argument) and the problem.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ModelError {
    #[error("cannot read URDF file {path}: {reason}")]
    Io { path: String, reason: String },
    #[error("malformed URDF XML: {reason}")]
    Xml { reason: String },
    #[error("the URDF is {bytes} bytes, more than the {limit} read")]
    UrdfTooLarge { bytes: u64, limit: usize },
    #[error("the URDF nests its elements deeper than {limit} levels")]
    UrdfTooDeep { limit: usize },
    #[error("URDF has no <robot> root element (found <{found}>)")]
    NotARobot { found: String },
    #[error("{element} is missing the attribute `{attribute}`")]
    MissingAttribute { element: String, attribute: &'static str },
    #[error("link `{link}` is defined twice")]
    DuplicateLink { link: String },
    #[error("joint `{joint}` is defined twice")]
    DuplicateJoint { joint: String },
    #[error("joint `{joint}` refers to {role} link `{link}`, which is not defined")]
    MissingLink { joint: String, role: &'static str, link: String },
    #[error("link `{link}` is the child of two joints, `{first}` and `{second}`")]
    MultipleParents { link: String, first: String, second: String },
    #[error("the kinematic graph has a cycle through link `{link}`")]
    Cycle { link: String },
    #[error("the URDF has several root links: {roots:?}")]
    MultipleRoots { roots: Vec<String> },
    #[error("the URDF has no links")]
    NoLinks,
    #[error("joint `{joint}` has unknown type `{kind}`")]
    UnknownJointType { joint: String, kind: String },
    #[error(
        "joint `{joint}` has type `{kind}`, which this model does not support (fixed, revolute, continuous, prismatic)"
    )]
    UnsupportedJointType { joint: String, kind: String },
    #[error("joint `{joint}` of type `{kind}` has no <limit> element")]
    MissingLimit { joint: String, kind: String },
    #[error("joint `{joint}` has an invalid limit: {reason}")]
    InvalidLimit { joint: String, reason: String },
    #[error("joint `{joint}` has a zero-length axis")]
    ZeroAxis { joint: String },
    #[error("link `{link}` has a negative mass {mass}")]
    NegativeMass { link: String, mass: f64 },
    /// `excess` (kg m^2) is `-m0` for a negative moment, `m2 - m0 - m1` for the triangle
    /// inequality; `tolerance` is what the options tolerated (lenient: `inertia_tolerance`,
    /// strict: eigen-solver rounding).
    #[error("link `{link}` has an inertia with {defect}, by {excess:e} kg m^2, more than the {tolerance:e} kg m^2 tolerated (principal moments {moments:?})")]
    InvalidInertia { link: String, defect: InertiaDefect, moments: [f64; 3], excess: f64, tolerance: f64 },
    #[error("{element}: `{field}` = {value:e} is beyond the physical range (|x| <= {max:e})")]
    OutOfRange { element: String, field: &'static str, value: f64, max: f64 },
    #[error("{element}: `{field}` is not a finite number")]
    NonFinite { element: String, field: &'static str },
    #[error("argument `{argument}` has length {got}, expected {expected}")]
    DimensionMismatch { argument: &'static str, expected: usize, got: usize },
    #[error("the Data workspace was made for another model ({data_bodies} bodies, the model has {model_bodies})")]
    DataMismatch { data_bodies: usize, model_bodies: usize },
    #[error("joint `{joint}`: armature {value} must be finite and non-negative")]
    InvalidArmature { joint: String, value: f64 },
    #[error("no frame named `{name}`")]
    UnknownFrame { name: String },
    #[error("unknown reference frame `{name}`: expected LOCAL, WORLD or LOCAL_WORLD_ALIGNED (any case)")]
    UnknownReferenceFrame { name: String },
    #[error("frame index {index} is out of range (the model has {count} frames)")]
    FrameOutOfRange { index: usize, count: usize },
    #[error("point mass on body {body}: the model has bodies 1..{count}, and the mass {mass} must be finite and not negative")]
    InvalidPointMass { body: usize, count: usize, mass: f64 },
    #[error(
        "{algorithm} reads the terms of `compute_all_terms`, and another algorithm has run since (or none has run)"
    )]
    TermsNotComputed { algorithm: &'static str },
    #[error("not a ballbot: joint `{joint}` is missing or not coordinate {index}")]
    NotABallbot { joint: &'static str, index: usize },
    #[error("not a ballbot: the ball radius (the `ball_x` joint's height) {value} m must be positive")]
    BallRadius { value: f64 },
    #[error("not a ballbot: {got} arm joints, at most {max}")]
    ArmJoints { got: usize, max: usize },
    #[error("the {variant} ballbot has {nv} coordinates, the model {got}")]
    VariantMismatch { variant: &'static str, nv: usize, got: usize },
    #[error(
        "the articulated inertia of joint `{joint}` is singular: the subtree it moves has no inertia along its axis"
    )]
    SingularJointInertia { joint: String },
}
