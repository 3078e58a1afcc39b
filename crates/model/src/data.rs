//! The reusable workspace of the algorithms (Pinocchio's `Data`): allocated once for a model,
//! then every algorithm runs without touching the heap.

use nalgebra::{DMatrix, DVector, Matrix6, Vector3};

use crate::model::{FrameId, Model};
use crate::spatial::{Force, Motion, Se3};

/// Workspace and results of the algorithms for one `Model`.
#[derive(Clone, Debug)]
pub struct Data {
    /// Placement of each body in its parent (`liMi`), index 0 the fixed root.
    pub(crate) li_m_i: Vec<Se3>,
    /// Placement of each body in the world (`oMi`).
    pub(crate) o_m_i: Vec<Se3>,
    /// Placement of each body in the world-aligned reference frame at `p_ref`.
    pub(crate) o_m_r: Vec<Se3>,
    pub(crate) p_ref: Vector3<f64>,
    /// Placement of each frame in the world (`oMf`).
    pub(crate) o_m_f: Vec<Se3>,
    /// Local twists, accelerations and forces of the recursive algorithms.
    pub(crate) v: Vec<Motion>,
    pub(crate) a: Vec<Motion>,
    pub(crate) f: Vec<Force>,
    /// World-frame joint motion subspaces, twists, accelerations and subspace derivatives.
    pub(crate) o_s: Vec<Motion>,
    pub(crate) o_v: Vec<Motion>,
    pub(crate) o_a: Vec<Motion>,
    pub(crate) o_ds: Vec<Motion>,
    /// World-frame composite inertias (CRBA, CMM), subtree masses and first moments (COM
    /// Jacobian).
    pub(crate) o_yc: Vec<crate::spatial::InertiaAtOrigin>,
    /// World-frame inertias of the bodies alone.
    pub(crate) o_yb: Vec<crate::spatial::InertiaAtOrigin>,
    pub(crate) sub_mass: Vec<f64>,
    pub(crate) sub_mc: Vec<Vector3<f64>>,
    /// World-frame composite inertias and Coriolis factors.
    pub(crate) o_ycrb: Vec<Matrix6<f64>>,
    pub(crate) o_bcrb: Vec<Matrix6<f64>>,
    /// Articulated-body quantities.
    pub(crate) ia: Vec<crate::spatial::ArticulatedInertia>,
    pub(crate) pa: Vec<Force>,
    pub(crate) u: Vec<Force>,
    pub(crate) d_inv: Vec<f64>,
    pub(crate) u_bias: Vec<f64>,
    pub(crate) c: Vec<Motion>,
    /// Joint torques from RNEA, gravity and nonlinear effects.
    pub tau: DVector<f64>,
    pub gravity: DVector<f64>,
    pub nle: DVector<f64>,
    /// Joint accelerations from ABA.
    pub ddq: DVector<f64>,
    /// Joint-space mass matrix from CRBA (full, symmetric).
    pub mass_matrix: DMatrix<f64>,
    /// Coriolis matrix `C(q, v)` with `M-dot = C + C^T`.
    pub coriolis: DMatrix<f64>,
    /// Frame Jacobian (6 x nv, LOCAL_WORLD_ALIGNED, or the frame of the last `frame_jacobian_in`).
    pub jacobian: DMatrix<f64>,
    /// Time derivative of a frame Jacobian (6 x nv), of [`Model::frame_jacobian_time_variation`].
    pub jacobian_time_variation: DMatrix<f64>,
    /// COM Jacobian (3 x nv).
    pub com_jacobian: DMatrix<f64>,
    /// Centroidal momentum matrix `A(q)` (6 x nv, `[l; k]` about the COM).
    pub ag: DMatrix<f64>,
    /// Centre of mass of the moving bodies in the world.
    pub com: Vector3<f64>,
    /// `C(q, v)^T v` of the last [`Model::compute_all_terms`].
    pub coriolis_transpose_v: DVector<f64>,
    /// The placements, world twists and composites still hold the configuration and velocity
    /// of the last [`Model::compute_all_terms`] (cleared by every other algorithm).
    pub(crate) all_terms: bool,
}

impl Data {
    /// Allocate the workspace for `model`.
    pub fn new(model: &Model) -> Data {
        let nb = model.nbodies();
        let nv = model.nv();
        Data {
            li_m_i: vec![Se3::IDENTITY; nb],
            o_m_i: vec![Se3::IDENTITY; nb],
            o_m_r: vec![Se3::IDENTITY; nb],
            p_ref: Vector3::zeros(),
            o_m_f: vec![Se3::IDENTITY; model.frames().len()],
            v: vec![Motion::ZERO; nb],
            a: vec![Motion::ZERO; nb],
            f: vec![Force::ZERO; nb],
            o_s: vec![Motion::ZERO; nb],
            o_v: vec![Motion::ZERO; nb],
            o_a: vec![Motion::ZERO; nb],
            o_ds: vec![Motion::ZERO; nb],
            o_yc: vec![crate::spatial::InertiaAtOrigin::ZERO; nb],
            o_yb: vec![crate::spatial::InertiaAtOrigin::ZERO; nb],
            sub_mass: vec![0.0; nb],
            sub_mc: vec![Vector3::zeros(); nb],
            o_ycrb: vec![Matrix6::zeros(); nb],
            o_bcrb: vec![Matrix6::zeros(); nb],
            ia: vec![crate::spatial::ArticulatedInertia::ZERO; nb],
            pa: vec![Force::ZERO; nb],
            u: vec![Force::ZERO; nb],
            d_inv: vec![0.0; nb],
            u_bias: vec![0.0; nb],
            c: vec![Motion::ZERO; nb],
            tau: DVector::zeros(nv),
            gravity: DVector::zeros(nv),
            nle: DVector::zeros(nv),
            ddq: DVector::zeros(nv),
            mass_matrix: DMatrix::zeros(nv, nv),
            coriolis: DMatrix::zeros(nv, nv),
            jacobian: DMatrix::zeros(6, nv),
            jacobian_time_variation: DMatrix::zeros(6, nv),
            com_jacobian: DMatrix::zeros(3, nv),
            ag: DMatrix::zeros(6, nv),
            com: Vector3::zeros(),
            coriolis_transpose_v: DVector::zeros(nv),
            all_terms: false,
        }
    }

    /// World placement of a frame, as of the last `forward_kinematics`.
    pub fn frame_placement(&self, frame: FrameId) -> Option<&Se3> {
        self.o_m_f.get(frame)
    }

    /// World placement of the body moved by joint `joint`, as of the last algorithm that ran
    /// the kinematics.
    pub fn joint_placement(&self, joint: usize) -> Option<&Se3> {
        self.o_m_i.get(joint + 1)
    }
}
