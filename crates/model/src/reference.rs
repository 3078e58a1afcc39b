//! Frame Jacobians, their time derivatives and the frames' bias accelerations in each of
//! Pinocchio's reference frames. The control path's LOCAL_WORLD_ALIGNED functions
//! ([`Model::frame_jacobian`], [`Model::frame_jacobian_time_variation_v`]) stay as they are;
//! the functions here express their results in another frame, in place, without allocating.
//!
//! With `p`, `R` the frame's world position and orientation, `ω` its angular velocity and `ṗ`
//! the velocity of its origin (all world axes), a LOCAL_WORLD_ALIGNED column `[j_v; j_ω]` is
//! `[j_v + p × j_ω; j_ω]` in WORLD (the velocity of the point at the world origin moving with
//! the frame) and `[Rᵀ j_v; Rᵀ j_ω]` in LOCAL.

use std::fmt;
use std::str::FromStr;

use nalgebra::{DMatrix, Matrix3, Vector3, Vector6};

use crate::data::Data;
use crate::error::ModelError;
use crate::model::{FrameId, Model};

/// The frame a Jacobian or a spatial velocity or acceleration is expressed in (Pinocchio's
/// `pinocchio::ReferenceFrame`); `[linear; angular]` in each.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum ReferenceFrame {
    /// The frame's own axes, linear part at the frame origin.
    Local,
    /// World axes, linear part at the world origin (spatial, not the frame origin's velocity).
    World,
    /// World axes, linear part at the frame origin (the default of this crate).
    #[default]
    LocalWorldAligned,
}

impl ReferenceFrame {
    /// The three frames, in Pinocchio's enum order.
    pub const ALL: [ReferenceFrame; 3] =
        [ReferenceFrame::World, ReferenceFrame::Local, ReferenceFrame::LocalWorldAligned];

    /// Pinocchio's name of the frame: `"LOCAL"`, `"WORLD"` or `"LOCAL_WORLD_ALIGNED"`.
    pub fn as_str(self) -> &'static str {
        match self {
            ReferenceFrame::Local => "LOCAL",
            ReferenceFrame::World => "WORLD",
            ReferenceFrame::LocalWorldAligned => "LOCAL_WORLD_ALIGNED",
        }
    }

    /// The frame named `name` (Pinocchio's name, any case).
    pub fn parse(name: &str) -> Result<ReferenceFrame, ModelError> {
        ReferenceFrame::ALL
            .into_iter()
            .find(|r| r.as_str().eq_ignore_ascii_case(name))
            .ok_or_else(|| ModelError::UnknownReferenceFrame { name: name.to_owned() })
    }
}

impl fmt::Display for ReferenceFrame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for ReferenceFrame {
    type Err = ModelError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ReferenceFrame::parse(s)
    }
}

/// Column `k` of a 6-row matrix as `(linear, angular)`.
fn read_column(m: &DMatrix<f64>, k: usize) -> (Vector3<f64>, Vector3<f64>) {
    let c = m.column(k);
    (Vector3::new(c[0], c[1], c[2]), Vector3::new(c[3], c[4], c[5]))
}

/// Write `(linear, angular)` into column `k` of a 6-row matrix.
fn write_column(m: &mut DMatrix<f64>, k: usize, lin: &Vector3<f64>, ang: &Vector3<f64>) {
    let mut c = m.column_mut(k);
    c[0] = lin.x;
    c[1] = lin.y;
    c[2] = lin.z;
    c[3] = ang.x;
    c[4] = ang.y;
    c[5] = ang.z;
}

/// A LOCAL_WORLD_ALIGNED `[lin; ang]` at `p` in `reference` (WORLD `[lin + p × ang; ang]`, LOCAL `Rᵀ`).
fn express(
    reference: ReferenceFrame,
    rot: &Matrix3<f64>,
    p: &Vector3<f64>,
    lin: Vector3<f64>,
    ang: Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    match reference {
        ReferenceFrame::LocalWorldAligned => (lin, ang),
        ReferenceFrame::World => (lin + p.cross(&ang), ang),
        ReferenceFrame::Local => (rot.tr_mul(&lin), rot.tr_mul(&ang)),
    }
}

impl Model {
    /// Jacobian of `frame` (6 x nv, `[linear; angular]`) in `reference`: LOCAL_WORLD_ALIGNED as
    /// [`Self::frame_jacobian`], WORLD `[J_v + p × J_ω; J_ω]`, LOCAL `[Rᵀ J_v; Rᵀ J_ω]`.
    pub fn frame_jacobian_in<'d>(
        &self,
        data: &'d mut Data,
        q: &[f64],
        frame: FrameId,
        reference: ReferenceFrame,
    ) -> Result<&'d DMatrix<f64>, ModelError> {
        self.frame_jacobian(data, q, frame)?;
        self.express_jacobian(data, frame, reference);
        Ok(&data.jacobian)
    }

    /// [`Self::frame_jacobian_in`] at the configuration of the last [`Model::compute_all_terms`].
    pub fn frame_jacobian_at_terms_in<'d>(
        &self,
        data: &'d mut Data,
        frame: FrameId,
        reference: ReferenceFrame,
    ) -> Result<&'d DMatrix<f64>, ModelError> {
        self.frame_jacobian_at_terms(data, frame)?;
        self.express_jacobian(data, frame, reference);
        Ok(&data.jacobian)
    }

    /// The LOCAL_WORLD_ALIGNED `data.jacobian` of `frame` (placement in `data.o_m_f`) re-expressed in place.
    fn express_jacobian(&self, data: &mut Data, frame: FrameId, reference: ReferenceFrame) {
        if reference == ReferenceFrame::LocalWorldAligned {
            return;
        }
        let Some(m) = data.o_m_f.get(frame).copied() else { return };
        for k in 0..data.jacobian.ncols() {
            let (lin, ang) = read_column(&data.jacobian, k);
            let (lin, ang) = express(reference, &m.rot, &m.trans, lin, ang);
            write_column(&mut data.jacobian, k, &lin, &ang);
        }
    }

    /// Time derivative `dJ/dt` (6 x nv) of the Jacobian of `frame` in `reference` at `(q, v)`,
    /// as Pinocchio's `computeJointJacobiansTimeVariation` + `getFrameJacobianTimeVariation`;
    /// the frame's acceleration is `J a + dJ/dt v`. Result in `data.jacobian_time_variation`.
    pub fn frame_jacobian_time_variation<'d>(
        &self,
        data: &'d mut Data,
        q: &[f64],
        v: &[f64],
        frame: FrameId,
        reference: ReferenceFrame,
    ) -> Result<&'d DMatrix<f64>, ModelError> {
        self.check_data(data)?;
        self.check_len("q", q)?;
        self.check_len("v", v)?;
        self.check_frame(frame)?;
        self.world_velocities(data, q, v);
        self.jacobian_time_variation_from_velocities(data, frame, reference)?;
        Ok(&data.jacobian_time_variation)
    }

    /// [`Self::frame_jacobian_time_variation`] at the configuration and velocity of the last
    /// [`Model::compute_all_terms`].
    pub fn frame_jacobian_time_variation_at_terms<'d>(
        &self,
        data: &'d mut Data,
        frame: FrameId,
        reference: ReferenceFrame,
    ) -> Result<&'d DMatrix<f64>, ModelError> {
        self.check_terms(data, "frame_jacobian_time_variation_at_terms")?;
        self.jacobian_time_variation_from_velocities(data, frame, reference)?;
        Ok(&data.jacobian_time_variation)
    }

    /// `dJ/dt` from the world subspaces `o_s` and their rates `o_ds = v × S` (at the fixed point
    /// `p_ref`): LWA `[dS_v + dS_ω × r + S_ω × ṗ; dS_ω]` with `r = p - p_ref`, WORLD the rates at
    /// the world origin, LOCAL `Rᵀ (dJ_LWA - ω × J_LWA)` blockwise (from `dRᵀ/dt = -Rᵀ [ω]×`).
    fn jacobian_time_variation_from_velocities(
        &self,
        data: &mut Data,
        frame: FrameId,
        reference: ReferenceFrame,
    ) -> Result<(), ModelError> {
        let fr = self.check_frame(frame)?;
        let body = fr.body;
        let (Some(o_m_b), Some(twist)) = (data.o_m_i.get(body).copied(), data.o_v.get(body).copied()) else {
            return Err(ModelError::FrameOutOfRange { index: frame, count: self.frames().len() });
        };
        let o_m_f = o_m_b.compose(&fr.placement);
        if let Some(f) = data.o_m_f.get_mut(frame) {
            *f = o_m_f;
        }
        let r = o_m_f.trans - data.p_ref;
        let w = twist.ang;
        let p_dot = twist.lin + w.cross(&r);
        let p_ref = data.p_ref;
        data.jacobian_time_variation.fill(0.0);
        let mut b = body;
        while b != 0 {
            let (Some(s), Some(ds)) = (data.o_s.get(b).copied(), data.o_ds.get(b).copied()) else { break };
            let lwa_lin = ds.lin + ds.ang.cross(&r) + s.ang.cross(&p_dot);
            let (lin, ang) = match reference {
                ReferenceFrame::LocalWorldAligned => (lwa_lin, ds.ang),
                ReferenceFrame::World => (ds.lin + p_ref.cross(&ds.ang), ds.ang),
                ReferenceFrame::Local => {
                    let j_lin = s.lin + s.ang.cross(&r);
                    (o_m_f.rot.tr_mul(&(lwa_lin - w.cross(&j_lin))), o_m_f.rot.tr_mul(&(ds.ang - w.cross(&s.ang))))
                }
            };
            write_column(&mut data.jacobian_time_variation, b - 1, &lin, &ang);
            b = self.parents.get(b).copied().unwrap_or(0);
        }
        Ok(())
    }

    /// The acceleration of `frame` at zero joint acceleration, `dJ/dt v` in `reference`:
    /// LOCAL_WORLD_ALIGNED the classical acceleration of the frame origin and the angular
    /// acceleration (as [`Self::frame_jacobian_time_variation_v`]); WORLD and LOCAL the spatial
    /// acceleration (WORLD at the world origin, LOCAL `Rᵀ [a_p - ω × ṗ; α]`).
    pub fn frame_bias_acceleration(
        &self,
        data: &mut Data,
        q: &[f64],
        v: &[f64],
        frame: FrameId,
        reference: ReferenceFrame,
    ) -> Result<Vector6<f64>, ModelError> {
        let lwa = self.frame_jacobian_time_variation_v(data, q, v, frame)?;
        self.express_bias(data, frame, reference, lwa)
    }

    /// [`Self::frame_bias_acceleration`] at the configuration and velocity of the last
    /// [`Model::compute_all_terms`].
    pub fn frame_bias_acceleration_at_terms(
        &self,
        data: &mut Data,
        frame: FrameId,
        reference: ReferenceFrame,
    ) -> Result<Vector6<f64>, ModelError> {
        let lwa = self.frame_jacobian_time_variation_v_at_terms(data, frame)?;
        self.express_bias(data, frame, reference, lwa)
    }

    /// The LOCAL_WORLD_ALIGNED bias `[a_p; α]` of `frame` in `reference`, from the world twists in `data`.
    fn express_bias(
        &self,
        data: &Data,
        frame: FrameId,
        reference: ReferenceFrame,
        lwa: Vector6<f64>,
    ) -> Result<Vector6<f64>, ModelError> {
        let fr = self.check_frame(frame)?;
        let (Some(m), Some(twist), Some(acc)) = (data.o_m_f.get(frame), data.o_v.get(fr.body), data.o_a.get(fr.body))
        else {
            return Err(ModelError::FrameOutOfRange { index: frame, count: self.frames().len() });
        };
        let (lin, ang) = match reference {
            ReferenceFrame::LocalWorldAligned => return Ok(lwa),
            // Σ (v × S) v̇ = o_a, the spatial bias acceleration, moved from p_ref to the origin.
            ReferenceFrame::World => (acc.lin + data.p_ref.cross(&acc.ang), acc.ang),
            ReferenceFrame::Local => {
                let w = twist.ang;
                let p_dot = twist.lin + w.cross(&(m.trans - data.p_ref));
                let a_p = Vector3::new(lwa[0], lwa[1], lwa[2]);
                let alpha = Vector3::new(lwa[3], lwa[4], lwa[5]);
                (m.rot.tr_mul(&(a_p - w.cross(&p_dot))), m.rot.tr_mul(&alpha))
            }
        };
        Ok(Vector6::new(lin.x, lin.y, lin.z, ang.x, ang.y, ang.z))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_in_any_case_and_round_trip() {
        for r in ReferenceFrame::ALL {
            assert_eq!(ReferenceFrame::parse(r.as_str()), Ok(r));
            assert_eq!(r.as_str().to_lowercase().parse::<ReferenceFrame>(), Ok(r));
            assert_eq!(r.to_string(), r.as_str());
        }
        assert_eq!(ReferenceFrame::default(), ReferenceFrame::LocalWorldAligned);
        assert!(matches!(ReferenceFrame::parse("world_aligned"), Err(ModelError::UnknownReferenceFrame { .. })));
    }

    #[test]
    fn readers_at_terms_equal_the_stand_alone_functions_bit_for_bit() {
        let model = Model::from_urdf_str(crate::ballbot::Variant::SevenDof.urdf()).unwrap();
        let (mut fused, mut single) = (Data::new(&model), Data::new(&model));
        let q: Vec<f64> = (0..model.nv()).map(|i| 0.3 * (1.7 * i as f64).sin()).collect();
        let v: Vec<f64> = (0..model.nv()).map(|i| 0.8 * (0.9 * i as f64).cos()).collect();
        let frame = model.frame("ee_left").unwrap();
        model.compute_all_terms(&mut fused, &q, &v).unwrap();
        for rf in ReferenceFrame::ALL {
            assert_eq!(
                *model.frame_jacobian_at_terms_in(&mut fused, frame, rf).unwrap(),
                *model.frame_jacobian_in(&mut single, &q, frame, rf).unwrap()
            );
            assert_eq!(
                *model.frame_jacobian_time_variation_at_terms(&mut fused, frame, rf).unwrap(),
                *model.frame_jacobian_time_variation(&mut single, &q, &v, frame, rf).unwrap()
            );
            assert_eq!(
                model.frame_bias_acceleration_at_terms(&mut fused, frame, rf).unwrap(),
                model.frame_bias_acceleration(&mut single, &q, &v, frame, rf).unwrap()
            );
        }
        // LOCAL_WORLD_ALIGNED is the control path's function, and dJ/dt v its bias.
        let lwa = ReferenceFrame::LocalWorldAligned;
        let dj = model.frame_jacobian_time_variation(&mut single, &q, &v, frame, lwa).unwrap().clone();
        let bias = model.frame_jacobian_time_variation_v(&mut single, &q, &v, frame).unwrap();
        assert!((dj * nalgebra::DVector::from_column_slice(&v) - bias).abs().max() < 1e-13);
        model.generalized_gravity(&mut fused, &q).unwrap();
        assert!(matches!(
            model.frame_jacobian_time_variation_at_terms(&mut fused, frame, lwa),
            Err(ModelError::TermsNotComputed { .. })
        ));
    }
}
