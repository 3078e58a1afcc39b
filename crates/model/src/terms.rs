//! Every rigid-body term a control tick reads, from one pass of the kinematics (Pinocchio's
//! `computeAllTerms`): the mass matrix, gravity, nonlinear effects and `C(q, v)^T v` at
//! `(q, v)`, after which frame Jacobians, `J̇ q̇` and `C^T w` for other velocities `w` at the
//! same configuration are read without recomputing the placements; and the centre of mass with
//! its Jacobian from one pass. Each result equals the one of the stand-alone algorithm bit for
//! bit (the same operations in the same order).

use nalgebra::{DMatrix, DVector, Vector3, Vector6};

use crate::data::Data;
use crate::error::ModelError;
use crate::model::{FrameId, Model, PointMass};
use crate::spatial::{Motion, Se3};

impl Model {
    /// `M(q)` into `data.mass_matrix`, `g(q)` into `data.gravity`, `h(q, v) = C(q, v) v + g(q)`
    /// into `data.nle` and `C(q, v)^T v` into `data.coriolis_transpose_v`, with the placements
    /// and world velocities of `(q, v)` kept for the `*_at_terms` readers.
    pub fn compute_all_terms(&self, data: &mut Data, q: &[f64], v: &[f64]) -> Result<(), ModelError> {
        self.check_data(data)?;
        // A refused pass leaves no terms of an earlier one to read.
        data.all_terms = false;
        self.check_len("q", q)?;
        self.check_len("v", v)?;
        self.reference_kinematics(data, q);
        self.world_velocities_from_placements(data, v);
        self.composite_inertias_from_placements(data);
        self.coriolis_transpose_v_from_twists(data, false);
        data.coriolis_transpose_v.copy_from(&data.tau);
        self.crba_from_composites(data);
        self.rnea_from_placements(data, None, None);
        data.gravity.copy_from(&data.tau);
        self.rnea_from_placements(data, Some(v), None);
        data.nle.copy_from(&data.tau);
        data.all_terms = true;
        Ok(())
    }

    /// The centre of mass (as [`Model::center_of_mass`], also in `data.com`) and its Jacobian
    /// (as [`Model::com_jacobian`]) from one pass of the kinematics.
    pub fn center_of_mass_and_jacobian<'d>(
        &self,
        data: &'d mut Data,
        q: &[f64],
    ) -> Result<(Vector3<f64>, &'d DMatrix<f64>), ModelError> {
        self.check_data(data)?;
        self.check_len("q", q)?;
        self.reference_kinematics(data, q);
        self.com_jacobian_from_placements(data);
        let com = self.com_from_placements(data);
        data.com = com;
        Ok((com, &data.com_jacobian))
    }

    /// The centre of mass and its Jacobian (as [`Self::center_of_mass_and_jacobian`]) of the
    /// model with the point masses `points` added to their bodies, at the configuration of the
    /// last [`Model::compute_all_terms`]; the terms stay readable.
    pub fn center_of_mass_and_jacobian_at_terms<'d>(
        &self,
        data: &'d mut Data,
        points: &[PointMass],
    ) -> Result<(Vector3<f64>, &'d DMatrix<f64>), ModelError> {
        self.check_terms(data, "center_of_mass_and_jacobian_at_terms")?;
        let count = self.nbodies();
        if let Some(p) =
            points.iter().find(|p| p.body == 0 || p.body >= count || !(p.mass >= 0.0 && p.mass.is_finite()))
        {
            return Err(ModelError::InvalidPointMass { body: p.body, count, mass: p.mass });
        }
        self.com_jacobian_with_points_from_placements(data, points);
        Ok((data.com, &data.com_jacobian))
    }

    pub(crate) fn check_terms(&self, data: &Data, algorithm: &'static str) -> Result<(), ModelError> {
        self.check_data(data)?;
        if data.all_terms {
            Ok(())
        } else {
            Err(ModelError::TermsNotComputed { algorithm })
        }
    }

    /// `C(q, w)^T w` (as [`Model::coriolis_transpose_v`]) at the configuration of the last
    /// [`Model::compute_all_terms`], for another velocity `w`; result in `data.tau`. The world
    /// velocities of the terms stay as they were.
    pub fn coriolis_transpose_v_at_terms<'d>(
        &self,
        data: &'d mut Data,
        w: &[f64],
    ) -> Result<&'d DVector<f64>, ModelError> {
        self.check_terms(data, "coriolis_transpose_v_at_terms")?;
        self.check_len("w", w)?;
        // The twists of `w` in the scratch `data.v`, with the subspaces of the terms.
        data.v[0] = Motion::ZERO;
        for (k, joint) in self.joints.iter().enumerate() {
            let b = k + 1;
            data.v[b] = data.v[joint.parent] + data.o_s[b].scale(w[k]);
        }
        self.coriolis_transpose_v_from_twists(data, true);
        Ok(&data.tau)
    }

    /// Frame Jacobian (as [`Model::frame_jacobian`]) at the configuration of the last
    /// [`Model::compute_all_terms`]; also sets the frame's placement.
    pub fn frame_jacobian_at_terms<'d>(
        &self,
        data: &'d mut Data,
        frame: FrameId,
    ) -> Result<&'d DMatrix<f64>, ModelError> {
        self.check_terms(data, "frame_jacobian_at_terms")?;
        self.frame_jacobian_from_placements(data, frame)
    }

    /// World placement of a frame (as after [`Model::forward_kinematics`]) at the configuration
    /// of the last [`Model::compute_all_terms`]; also sets it in `data`.
    pub fn frame_placement_at_terms(&self, data: &mut Data, frame: FrameId) -> Result<Se3, ModelError> {
        self.check_terms(data, "frame_placement_at_terms")?;
        let fr = self.check_frame(frame)?;
        let placement = data.o_m_i.get(fr.body).copied().unwrap_or_default().compose(&fr.placement);
        if let Some(f) = data.o_m_f.get_mut(frame) {
            *f = placement;
        }
        Ok(placement)
    }

    /// `J̇ q̇` of a frame (as [`Model::frame_jacobian_time_variation_v`]) at the configuration
    /// and velocity of the last [`Model::compute_all_terms`].
    pub fn frame_jacobian_time_variation_v_at_terms(
        &self,
        data: &mut Data,
        frame: FrameId,
    ) -> Result<Vector6<f64>, ModelError> {
        self.check_terms(data, "frame_jacobian_time_variation_v_at_terms")?;
        self.frame_jacobian_time_variation_from_velocities(data, frame)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ballbot::Variant;

    const URDF7: &str = Variant::SevenDof.urdf();

    fn state(model: &Model, seed: f64) -> (Vec<f64>, Vec<f64>) {
        let n = model.nv();
        let q = (0..n).map(|i| 0.4 * (seed + 1.3 * i as f64).sin() + if i < 2 { 3.0 } else { 0.0 }).collect();
        let v = (0..n).map(|i| 0.9 * (seed * 0.7 + 2.1 * i as f64).cos()).collect();
        (q, v)
    }

    #[test]
    fn all_terms_equal_the_stand_alone_algorithms_bit_for_bit() {
        let model = Model::from_urdf_str(URDF7).unwrap();
        let mut fused = Data::new(&model);
        let mut single = Data::new(&model);
        let frames = [model.frame("ee_left").unwrap(), model.frame("ee_right").unwrap()];
        for seed in [0.0, 0.37, 2.5] {
            let (q, v) = state(&model, seed);
            let mut w = v.clone();
            w[..5].fill(0.0);
            model.compute_all_terms(&mut fused, &q, &v).unwrap();
            assert_eq!(fused.mass_matrix, *model.crba(&mut single, &q).unwrap());
            assert_eq!(fused.gravity, *model.generalized_gravity(&mut single, &q).unwrap());
            assert_eq!(fused.nle, *model.nonlinear_effects(&mut single, &q, &v).unwrap());
            assert_eq!(fused.coriolis_transpose_v, *model.coriolis_transpose_v(&mut single, &q, &v).unwrap());
            assert_eq!(
                *model.coriolis_transpose_v_at_terms(&mut fused, &w).unwrap(),
                *model.coriolis_transpose_v(&mut single, &q, &w).unwrap()
            );
            for f in frames {
                // After C^T w the velocities of the terms are still those of `v`.
                assert_eq!(
                    model.frame_jacobian_time_variation_v_at_terms(&mut fused, f).unwrap(),
                    model.frame_jacobian_time_variation_v(&mut single, &q, &v, f).unwrap()
                );
                assert_eq!(
                    *model.frame_jacobian_at_terms(&mut fused, f).unwrap(),
                    *model.frame_jacobian(&mut single, &q, f).unwrap()
                );
                assert_eq!(fused.frame_placement(f), single.frame_placement(f));
                model.forward_kinematics(&mut single, &q).unwrap();
                assert_eq!(Some(&model.frame_placement_at_terms(&mut fused, f).unwrap()), single.frame_placement(f));
            }
        }
    }

    #[test]
    fn com_and_its_jacobian_equal_the_stand_alone_algorithms_bit_for_bit() {
        let model = Model::from_urdf_str(URDF7).unwrap();
        let mut fused = Data::new(&model);
        let mut single = Data::new(&model);
        let (q, _) = state(&model, 0.8);
        let (c, j) = model.center_of_mass_and_jacobian(&mut fused, &q).unwrap();
        assert_eq!(*j, *model.com_jacobian(&mut single, &q).unwrap());
        assert_eq!(c, model.center_of_mass(&mut single, &q).unwrap());
        assert_eq!(fused.joint_placement(3), single.joint_placement(3));
    }

    #[test]
    fn com_at_terms_with_point_masses_is_the_com_of_the_loaded_model() {
        let model = Model::from_urdf_str(URDF7).unwrap();
        let mut data = Data::new(&model);
        let (q, v) = state(&model, 0.6);
        let hand = &model.frames()[model.frame("ee_right").unwrap()];
        let point = crate::spatial::Inertia::new(
            3.0,
            hand.placement.act_point(&Vector3::new(0.0, 0.0, 0.05)),
            nalgebra::Matrix3::zeros(),
        );
        let mut loaded = model.clone();
        loaded.set_body_inertia(hand.body, loaded.body_inertia(hand.body).unwrap().add(&point)).unwrap();
        let (c_ref, j_ref) =
            loaded.center_of_mass_and_jacobian(&mut Data::new(&loaded), &q).map(|(c, j)| (c, j.clone())).unwrap();
        model.compute_all_terms(&mut data, &q, &v).unwrap();
        let mass = PointMass { body: hand.body, point: point.com, mass: 3.0 };
        let (c, j) = model.center_of_mass_and_jacobian_at_terms(&mut data, &[mass]).unwrap();
        assert!((c - c_ref).norm() < 1e-13, "{c} vs {c_ref}");
        assert!((j - &j_ref).abs().max() < 1e-13);
        // The terms are still readable, and bad point masses are typed errors.
        assert!(model.frame_jacobian_at_terms(&mut data, model.frame("ee_left").unwrap()).is_ok());
        for bad in [PointMass { body: 0, ..mass }, PointMass { mass: -1.0, ..mass }, PointMass { body: 999, ..mass }] {
            assert!(matches!(
                model.center_of_mass_and_jacobian_at_terms(&mut data, &[bad]),
                Err(ModelError::InvalidPointMass { .. })
            ));
        }
    }

    #[test]
    fn readers_refuse_terms_another_algorithm_has_overwritten() {
        let model = Model::from_urdf_str(URDF7).unwrap();
        let mut data = Data::new(&model);
        let (q, v) = state(&model, 1.0);
        let frame = model.frame("ee_right").unwrap();
        assert!(matches!(model.frame_jacobian_at_terms(&mut data, frame), Err(ModelError::TermsNotComputed { .. })));
        model.compute_all_terms(&mut data, &q, &v).unwrap();
        assert!(model.frame_jacobian_at_terms(&mut data, frame).is_ok());
        model.generalized_gravity(&mut data, &q).unwrap();
        assert!(matches!(model.coriolis_transpose_v_at_terms(&mut data, &v), Err(ModelError::TermsNotComputed { .. })));
        model.compute_all_terms(&mut data, &q, &v).unwrap();
        model.forward_kinematics(&mut data, &q).unwrap();
        assert!(matches!(
            model.frame_jacobian_time_variation_v_at_terms(&mut data, frame),
            Err(ModelError::TermsNotComputed { .. })
        ));
        assert!(model.coriolis_transpose_v_at_terms(&mut data, &v[..3]).is_err());
        model.compute_all_terms(&mut data, &q, &v).unwrap();
        assert!(model.compute_all_terms(&mut data, &q, &v[..3]).is_err());
        assert!(matches!(model.frame_jacobian_at_terms(&mut data, frame), Err(ModelError::TermsNotComputed { .. })));
    }
}
