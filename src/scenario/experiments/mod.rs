//! The thesis experiments, one file per experiment or per thesis section; each builds its
//! scenarios from the common setup and scripts them. None imports another, nor the registry.

pub(crate) mod arms_7dof;
pub(crate) mod box_pick;
pub(crate) mod dumbbell;
pub(crate) mod ee_min_jerk;
pub(crate) mod hold;
pub(crate) mod payload_2dof;
pub(crate) mod wholebody;
pub(crate) mod wrench;
