//! The rigid-body algorithms. Each takes the model, its workspace and the state in coordinate
//! order, checks the lengths, and writes its result into `Data` without allocating.
//! Local-frame recursions (RNEA, ABA) follow Featherstone; the world-frame ones (CRBA,
//! Jacobians, Coriolis, centroidal) follow Pinocchio's formulation.

use nalgebra::{DMatrix, DVector, Matrix6, Vector3, Vector6};

use crate::data::Data;
use crate::error::ModelError;
use crate::model::{FrameId, Model, PointMass};
use crate::spatial::{force_cross_bar_matrix, ArticulatedInertia, Force, InertiaAtOrigin, Motion};

impl Model {
    /// Placements of every body (`liMi`, `oMi`) for configuration `q`.
    fn kinematics(&self, data: &mut Data, q: &[f64]) {
        data.all_terms = false;
        for (k, joint) in self.joints.iter().enumerate() {
            let b = k + 1;
            let li = self.joint_transform(joint, q[k]);
            data.o_m_i[b] = data.o_m_i[joint.parent].compose(&li);
            data.li_m_i[b] = li;
        }
    }

    /// World twists `o_v`, joint-subspace columns `o_s` and their derivatives `o_ds`, and the
    /// bias accelerations `o_a` (spatial, at zero joint acceleration).
    pub(crate) fn world_velocities(&self, data: &mut Data, q: &[f64], v: &[f64]) {
        self.reference_kinematics(data, q);
        self.world_velocities_from_placements(data, v);
    }

    /// [`Self::world_velocities`] at the placements already in `data`.
    pub(crate) fn world_velocities_from_placements(&self, data: &mut Data, v: &[f64]) {
        data.o_v[0] = Motion::ZERO;
        data.o_a[0] = Motion::ZERO;
        for (k, joint) in self.joints.iter().enumerate() {
            let b = k + 1;
            let p = joint.parent;
            let os = data.o_m_r[b].act_motion(&self.subspaces[b]);
            let vj = os.scale(v[k]);
            let ov = data.o_v[p] + vj;
            let ds = ov.cross(&os);
            data.o_a[b] = data.o_a[p] + ds.scale(v[k]);
            data.o_v[b] = ov;
            data.o_s[b] = os;
            data.o_ds[b] = ds;
        }
    }

    /// Kinematics plus the placements `o_m_r` of the bodies in a world-aligned frame at the
    /// mean of the body origins `p_ref`. The world-frame algorithms work in that frame: their
    /// results do not depend on it, and it keeps their lever arms short however far the robot
    /// is from the world origin (no cancellation at 1 km).
    pub(crate) fn reference_kinematics(&self, data: &mut Data, q: &[f64]) {
        self.kinematics(data, q);
        let mut p = Vector3::zeros();
        for b in 1..self.nbodies() {
            p += data.o_m_i[b].trans;
        }
        // A model without moving joints (nv = 0) has no body but the world: p_ref is the origin.
        p /= self.joints.len().max(1) as f64;
        data.p_ref = p;
        for b in 0..self.nbodies() {
            let m = &data.o_m_i[b];
            data.o_m_r[b] = crate::spatial::Se3::new(m.rot, m.trans - p);
        }
    }

    /// Forward kinematics: world placement of every body and every frame.
    pub fn forward_kinematics(&self, data: &mut Data, q: &[f64]) -> Result<(), ModelError> {
        self.check_data(data)?;
        self.check_len("q", q)?;
        self.kinematics(data, q);
        for (i, frame) in self.frames.iter().enumerate() {
            data.o_m_f[i] = data.o_m_i[frame.body].compose(&frame.placement);
        }
        Ok(())
    }

    /// Jacobian of `frame` (6 x nv, LOCAL_WORLD_ALIGNED, `[linear; angular]`).
    pub fn frame_jacobian<'d>(
        &self,
        data: &'d mut Data,
        q: &[f64],
        frame: FrameId,
    ) -> Result<&'d DMatrix<f64>, ModelError> {
        self.check_data(data)?;
        self.check_len("q", q)?;
        self.check_frame(frame)?;
        self.kinematics(data, q);
        self.frame_jacobian_from_placements(data, frame)
    }

    /// [`Self::frame_jacobian`] at the placements already in `data`.
    pub(crate) fn frame_jacobian_from_placements<'d>(
        &self,
        data: &'d mut Data,
        frame: FrameId,
    ) -> Result<&'d DMatrix<f64>, ModelError> {
        let fr = self.check_frame(frame)?;
        let o_m_f = data.o_m_i[fr.body].compose(&fr.placement);
        data.o_m_f[frame] = o_m_f;
        let p = o_m_f.trans;
        data.jacobian.fill(0.0);
        let mut b = fr.body;
        while b != 0 {
            let m = &data.o_m_i[b];
            // Joint column about the frame origin, without a detour through the world origin.
            let os = crate::spatial::Se3::new(m.rot, m.trans - p).act_motion(&self.subspaces[b]);
            let lin = os.lin;
            let mut col = data.jacobian.column_mut(b - 1);
            col[0] = lin.x;
            col[1] = lin.y;
            col[2] = lin.z;
            col[3] = os.ang.x;
            col[4] = os.ang.y;
            col[5] = os.ang.z;
            b = self.parents[b];
        }
        Ok(&data.jacobian)
    }

    /// Time derivative of the frame Jacobian times v (LOCAL_WORLD_ALIGNED): the classical
    /// acceleration of the frame origin and the angular acceleration at zero joint acceleration.
    pub fn frame_jacobian_time_variation_v(
        &self,
        data: &mut Data,
        q: &[f64],
        v: &[f64],
        frame: FrameId,
    ) -> Result<Vector6<f64>, ModelError> {
        self.check_data(data)?;
        self.check_len("q", q)?;
        self.check_len("v", v)?;
        self.check_frame(frame)?;
        self.world_velocities(data, q, v);
        self.frame_jacobian_time_variation_from_velocities(data, frame)
    }

    /// [`Self::frame_jacobian_time_variation_v`] at the placements and world velocities already
    /// in `data`.
    pub(crate) fn frame_jacobian_time_variation_from_velocities(
        &self,
        data: &mut Data,
        frame: FrameId,
    ) -> Result<Vector6<f64>, ModelError> {
        let fr = self.check_frame(frame)?;
        let o_m_f = data.o_m_i[fr.body].compose(&fr.placement);
        data.o_m_f[frame] = o_m_f;
        let p = o_m_f.trans - data.p_ref;
        let ov = data.o_v[fr.body];
        let oa = data.o_a[fr.body];
        let vp = ov.lin + ov.ang.cross(&p);
        let ap = oa.lin + oa.ang.cross(&p) + ov.ang.cross(&vp);
        Ok(Vector6::new(ap.x, ap.y, ap.z, oa.ang.x, oa.ang.y, oa.ang.z))
    }

    /// Recursive Newton-Euler: `tau = M(q) a + C(q, v) v + g(q)`.
    pub fn rnea<'d>(
        &self,
        data: &'d mut Data,
        q: &[f64],
        v: &[f64],
        a: &[f64],
    ) -> Result<&'d DVector<f64>, ModelError> {
        self.check_data(data)?;
        self.check_len("q", q)?;
        self.check_len("v", v)?;
        self.check_len("a", a)?;
        self.rnea_into_tau(data, q, Some(v), Some(a));
        Ok(&data.tau)
    }

    /// RNEA with optional velocity and acceleration (None = zero), result in `data.tau`.
    fn rnea_into_tau(&self, data: &mut Data, q: &[f64], v: Option<&[f64]>, a: Option<&[f64]>) {
        data.all_terms = false;
        for (k, joint) in self.joints.iter().enumerate() {
            data.li_m_i[k + 1] = self.joint_transform(joint, q[k]);
        }
        self.rnea_from_placements(data, v, a);
    }

    /// RNEA at the joint placements `li_m_i` already in `data`, result in `data.tau`.
    pub(crate) fn rnea_from_placements(&self, data: &mut Data, v: Option<&[f64]>, a: Option<&[f64]>) {
        data.v[0] = Motion::ZERO;
        data.a[0] = Motion::new(-self.gravity, Vector3::zeros());
        for (k, joint) in self.joints.iter().enumerate() {
            let b = k + 1;
            let p = joint.parent;
            let li = data.li_m_i[b];
            let s = &self.subspaces[b];
            let inertia = &self.inertias[b];
            let mut acc = li.act_inv_motion(&data.a[p]);
            let force = match v {
                Some(v) => {
                    let vj = s.scale(v[k]);
                    let vb = li.act_inv_motion(&data.v[p]) + vj;
                    acc += vb.cross(&vj);
                    if let Some(a) = a {
                        acc += s.scale(a[k]);
                    }
                    data.v[b] = vb;
                    inertia.mul_motion(&acc) + vb.cross_force(&inertia.mul_motion(&vb))
                }
                None => {
                    if let Some(a) = a {
                        acc += s.scale(a[k]);
                    }
                    inertia.mul_motion(&acc)
                }
            };
            data.a[b] = acc;
            data.f[b] = force;
        }
        for b in (1..self.nbodies()).rev() {
            let fb = data.f[b];
            data.tau[b - 1] = self.subspaces[b].dot(&fb);
            if let Some(acc) = a {
                data.tau[b - 1] += self.armature[b - 1] * acc[b - 1];
            }
            let p = self.parents[b];
            if p != 0 {
                let fp = data.li_m_i[b].act_force(&fb);
                data.f[p] += fp;
            }
        }
    }

    /// Generalised gravity `g(q)`.
    pub fn generalized_gravity<'d>(&self, data: &'d mut Data, q: &[f64]) -> Result<&'d DVector<f64>, ModelError> {
        self.check_data(data)?;
        self.check_len("q", q)?;
        self.rnea_into_tau(data, q, None, None);
        data.gravity.copy_from(&data.tau);
        Ok(&data.gravity)
    }

    /// Nonlinear effects `C(q, v) v + g(q)`.
    pub fn nonlinear_effects<'d>(
        &self,
        data: &'d mut Data,
        q: &[f64],
        v: &[f64],
    ) -> Result<&'d DVector<f64>, ModelError> {
        self.check_data(data)?;
        self.check_len("q", q)?;
        self.check_len("v", v)?;
        self.rnea_into_tau(data, q, Some(v), None);
        data.nle.copy_from(&data.tau);
        Ok(&data.nle)
    }

    /// World-frame joint subspaces and body inertias; the backward passes of CRBA and CMM sum
    /// them into composites (`o_yc[b]`: the subtree of body `b`, `o_yc[0]`: the whole robot).
    fn composite_inertias(&self, data: &mut Data, q: &[f64]) {
        self.reference_kinematics(data, q);
        self.composite_inertias_from_placements(data);
    }

    /// [`Self::composite_inertias`] at the placements already in `data`.
    pub(crate) fn composite_inertias_from_placements(&self, data: &mut Data) {
        self.body_inertias_from_placements(data);
        data.o_yc[0] = InertiaAtOrigin::ZERO;
        for b in 1..self.nbodies() {
            data.o_s[b] = data.o_m_r[b].act_motion(&self.subspaces[b]);
            data.o_yc[b] = data.o_yb[b];
        }
    }

    /// World-frame inertias `o_yb` of the bodies at the placements already in `data`.
    fn body_inertias_from_placements(&self, data: &mut Data) {
        for b in 1..self.nbodies() {
            data.o_yb[b] = InertiaAtOrigin::from_inertia(&data.o_m_r[b].act_inertia(&self.inertias[b]));
        }
    }

    /// Composite-rigid-body algorithm: the joint-space mass matrix `M(q)` (full, symmetric).
    pub fn crba<'d>(&self, data: &'d mut Data, q: &[f64]) -> Result<&'d DMatrix<f64>, ModelError> {
        self.check_data(data)?;
        self.check_len("q", q)?;
        self.composite_inertias(data, q);
        self.crba_from_composites(data);
        Ok(&data.mass_matrix)
    }

    /// The backward pass of CRBA over the world-frame composites `o_yc` and subspaces `o_s`.
    pub(crate) fn crba_from_composites(&self, data: &mut Data) {
        for b in (1..self.nbodies()).rev() {
            let f = data.o_yc[b].mul_motion(&data.o_s[b]);
            data.mass_matrix[(b - 1, b - 1)] = self.armature[b - 1];
            let mut j = b;
            while j != 0 {
                let mij = data.o_s[j].dot(&f);
                if j == b {
                    data.mass_matrix[(b - 1, b - 1)] += mij;
                } else {
                    data.mass_matrix[(b - 1, j - 1)] = mij;
                    data.mass_matrix[(j - 1, b - 1)] = mij;
                }
                j = self.parents[j];
            }
            let p = self.parents[b];
            let yc = data.o_yc[b];
            data.o_yc[p].add_assign(&yc);
        }
    }

    /// Articulated-body algorithm: forward dynamics `a = M^-1 (tau - C v - g)`, in the
    /// world-aligned reference frame (Pinocchio's world-frame ABA: articulated inertias are
    /// summed without 6x6 transforms).
    pub fn aba<'d>(
        &self,
        data: &'d mut Data,
        q: &[f64],
        v: &[f64],
        tau: &[f64],
    ) -> Result<&'d DVector<f64>, ModelError> {
        self.check_data(data)?;
        self.check_len("q", q)?;
        self.check_len("v", v)?;
        self.check_len("tau", tau)?;
        self.aba_passes(data, q, v, tau, &[])?;
        Ok(&data.ddq)
    }

    /// [`Self::aba`] with the joints where `locked[k]` is true held at zero acceleration
    /// (Featherstone's hybrid dynamics, RBDA ch. 9): a locked joint passes its subtree's
    /// articulated inertia on whole, as a fixed joint would, and its torque is taken by the
    /// lock. The free joints' accelerations solve `M_ff a_f = tau_f - (C v + g)_f` with the
    /// full `v` (a locked joint may still be moving).
    pub fn aba_locked<'d>(
        &self,
        data: &'d mut Data,
        q: &[f64],
        v: &[f64],
        tau: &[f64],
        locked: &[bool],
    ) -> Result<&'d DVector<f64>, ModelError> {
        self.check_data(data)?;
        self.check_len("q", q)?;
        self.check_len("v", v)?;
        self.check_len("tau", tau)?;
        if locked.len() != self.joints.len() {
            return Err(ModelError::DimensionMismatch {
                argument: "locked",
                expected: self.joints.len(),
                got: locked.len(),
            });
        }
        self.aba_passes(data, q, v, tau, locked)?;
        Ok(&data.ddq)
    }

    /// The three passes of the ABA; `locked` is empty or one flag per joint (lengths checked).
    fn aba_passes(
        &self,
        data: &mut Data,
        q: &[f64],
        v: &[f64],
        tau: &[f64],
        locked: &[bool],
    ) -> Result<(), ModelError> {
        self.reference_kinematics(data, q);
        data.o_v[0] = Motion::ZERO;
        for (k, joint) in self.joints.iter().enumerate() {
            let b = k + 1;
            let os = data.o_m_r[b].act_motion(&self.subspaces[b]);
            let ov = data.o_v[joint.parent] + os.scale(v[k]);
            data.c[b] = ov.cross(&os).scale(v[k]);
            let inertia = &self.inertias[b];
            // A massless body without rotational inertia (a link between the axes of a
            // multi-axis joint: ball_x, lean_x, lean_y of the ballbot) adds nothing.
            if inertia.mass == 0.0 && inertia.rot_com.iter().all(|&x| x == 0.0) {
                data.ia[b] = ArticulatedInertia::ZERO;
                data.pa[b] = Force::ZERO;
            } else {
                let oi = InertiaAtOrigin::from_inertia(&data.o_m_r[b].act_inertia(inertia));
                data.ia[b] = ArticulatedInertia::from_rigid(&oi);
                data.pa[b] = ov.cross_force(&oi.mul_motion(&ov));
            }
            data.o_v[b] = ov;
            data.o_s[b] = os;
        }
        for b in (1..self.nbodies()).rev() {
            let p = self.parents[b];
            if locked.get(b - 1).copied().unwrap_or(false) {
                data.u[b] = Force::ZERO;
                data.d_inv[b] = 0.0;
                data.u_bias[b] = 0.0;
                if p != 0 {
                    let ia = data.ia[b];
                    let pa = data.pa[b] + ia.mul_motion(&data.c[b]);
                    data.ia[p].add_assign(&ia);
                    data.pa[p] += pa;
                }
                continue;
            }
            let s = data.o_s[b];
            let u = data.ia[b].mul_motion(&s);
            let d = s.dot(&u) + self.armature[b - 1];
            let scale = 1.0 + data.ia[b].trace();
            if d.is_nan() || d <= 1e-14 * scale {
                return Err(ModelError::SingularJointInertia { joint: self.joints[b - 1].name.clone() });
            }
            let d_inv = 1.0 / d;
            let ub = tau[b - 1] - s.dot(&data.pa[b]);
            data.u[b] = u;
            data.d_inv[b] = d_inv;
            data.u_bias[b] = ub;
            if p != 0 {
                let mut ia = data.ia[b];
                ia.sub_rank_one(&u, d_inv);
                let k = ub * d_inv;
                let pa = data.pa[b] + ia.mul_motion(&data.c[b]) + Force::new(u.lin * k, u.ang * k);
                data.ia[p].add_assign(&ia);
                data.pa[p] += pa;
            }
        }
        data.o_a[0] = Motion::new(-self.gravity, Vector3::zeros());
        for (k, joint) in self.joints.iter().enumerate() {
            let b = k + 1;
            let acc = data.o_a[joint.parent] + data.c[b];
            let u = &data.u[b];
            let qdd = (data.u_bias[b] - (u.lin.dot(&acc.lin) + u.ang.dot(&acc.ang))) * data.d_inv[b];
            data.ddq[k] = qdd;
            data.o_a[b] = acc + data.o_s[b].scale(qdd);
        }
        Ok(())
    }

    /// Coriolis matrix `C(q, v)` of the Christoffel symbols: `C v` is the Coriolis and
    /// centrifugal torque and `M-dot = C + C^T`.
    pub fn coriolis_matrix<'d>(
        &self,
        data: &'d mut Data,
        q: &[f64],
        v: &[f64],
    ) -> Result<&'d DMatrix<f64>, ModelError> {
        self.check_data(data)?;
        self.check_len("q", q)?;
        self.check_len("v", v)?;
        self.world_velocities(data, q, v);
        data.o_ycrb[0] = Matrix6::zeros();
        data.o_bcrb[0] = Matrix6::zeros();
        // Pairs of joints on different branches share no body: zero, never written below.
        data.coriolis.fill(0.0);
        for b in 1..self.nbodies() {
            let oi = InertiaAtOrigin::from_inertia(&data.o_m_r[b].act_inertia(&self.inertias[b]));
            let ov = data.o_v[b];
            let h = oi.mul_motion(&ov);
            // Body factor B = 1/2 (v x* I - I v x + (I v) x-bar), with B + B^T = I-dot;
            // v x* I = -(I v x)^T since I is symmetric.
            let x = oi.mul_cross_matrix(&ov);
            data.o_bcrb[b] = (force_cross_bar_matrix(&h) - x - x.transpose()) * 0.5;
            data.o_ycrb[b] = oi.to_matrix();
        }
        for b in (1..self.nbodies()).rev() {
            let os = data.o_s[b].to_vector();
            let ds = data.o_ds[b].to_vector();
            let yc = data.o_ycrb[b];
            let bc = data.o_bcrb[b];
            let f1 = yc * ds + bc * os;
            let f2 = yc * os;
            let f3 = bc.transpose() * os;
            data.coriolis[(b - 1, b - 1)] = os.dot(&f1);
            let mut j = self.parents[b];
            while j != 0 {
                let osj = data.o_s[j].to_vector();
                let dsj = data.o_ds[j].to_vector();
                data.coriolis[(j - 1, b - 1)] = osj.dot(&f1);
                data.coriolis[(b - 1, j - 1)] = f2.dot(&dsj) + f3.dot(&osj);
                j = self.parents[j];
            }
            let p = self.parents[b];
            data.o_ycrb[p] += yc;
            data.o_bcrb[p] += bc;
        }
        Ok(&data.coriolis)
    }

    /// `C(q, v)^T v` in O(n), without the Coriolis matrix: it is the gradient of the kinetic
    /// energy, `dT/dq_i = -H_i . (S_i x v_parent(i))`, with `H_i` the world spatial momentum of
    /// the subtree of joint `i` (turning joint `i` moves its subtree rigidly and re-aims the
    /// descendants' axes, which changes `T` only through the parent's twist seen from the
    /// subtree). Result in `data.tau`.
    pub fn coriolis_transpose_v<'d>(
        &self,
        data: &'d mut Data,
        q: &[f64],
        v: &[f64],
    ) -> Result<&'d DVector<f64>, ModelError> {
        self.check_data(data)?;
        self.check_len("q", q)?;
        self.check_len("v", v)?;
        self.world_velocities(data, q, v);
        self.body_inertias_from_placements(data);
        self.coriolis_transpose_v_from_twists(data, false);
        Ok(&data.tau)
    }

    /// The passes of [`Self::coriolis_transpose_v`] at the body inertias `o_yb` and world
    /// subspaces already in `data`, with the world twists in `o_v` or, if `scratch_twists`, in `v`;
    /// result in `data.tau`.
    pub(crate) fn coriolis_transpose_v_from_twists(&self, data: &mut Data, scratch_twists: bool) {
        data.f[0] = Force::ZERO;
        for b in 1..self.nbodies() {
            let ov = if scratch_twists { data.v[b] } else { data.o_v[b] };
            data.f[b] = data.o_yb[b].mul_motion(&ov);
        }
        for b in (1..self.nbodies()).rev() {
            let p = self.parents[b];
            let ovp = if scratch_twists { data.v[p] } else { data.o_v[p] };
            let w = data.o_s[b].cross(&ovp);
            data.tau[b - 1] = -w.dot(&data.f[b]);
            let h = data.f[b];
            data.f[p] += h;
        }
    }

    /// Centre of mass of the moving bodies, in the world frame.
    pub fn center_of_mass(&self, data: &mut Data, q: &[f64]) -> Result<Vector3<f64>, ModelError> {
        self.check_data(data)?;
        self.check_len("q", q)?;
        self.kinematics(data, q);
        data.com = self.com_from_placements(data);
        Ok(data.com)
    }

    pub(crate) fn com_from_placements(&self, data: &Data) -> Vector3<f64> {
        let mut mc = Vector3::zeros();
        for b in 1..self.nbodies() {
            let i = &self.inertias[b];
            mc += data.o_m_i[b].act_point(&i.com) * i.mass;
        }
        if self.total_mass > 0.0 {
            mc / self.total_mass
        } else {
            mc
        }
    }

    /// Velocity of the centre of mass.
    pub fn center_of_mass_velocity(&self, data: &mut Data, q: &[f64], v: &[f64]) -> Result<Vector3<f64>, ModelError> {
        let h = self.centroidal_momentum(data, q, v)?;
        let m = if self.total_mass > 0.0 { self.total_mass } else { 1.0 };
        Ok(Vector3::new(h[0], h[1], h[2]) / m)
    }

    /// Centroidal momentum matrix `A(q)` (6 x nv, `[l; k]` about the COM).
    pub fn centroidal_momentum_matrix<'d>(
        &self,
        data: &'d mut Data,
        q: &[f64],
    ) -> Result<&'d DMatrix<f64>, ModelError> {
        self.check_data(data)?;
        self.check_len("q", q)?;
        self.composite_inertias(data, q);
        // Columns about the reference point first; the COM is known once the root is summed.
        for b in (1..self.nbodies()).rev() {
            let f = data.o_yc[b].mul_motion(&data.o_s[b]);
            let mut col = data.ag.column_mut(b - 1);
            col[0] = f.lin.x;
            col[1] = f.lin.y;
            col[2] = f.lin.z;
            col[3] = f.ang.x;
            col[4] = f.ang.y;
            col[5] = f.ang.z;
            let p = self.parents[b];
            let yc = data.o_yc[b];
            data.o_yc[p].add_assign(&yc);
        }
        let c = data.o_yc[0].com();
        data.com = c + data.p_ref;
        for mut col in data.ag.column_iter_mut() {
            let l = Vector3::new(col[0], col[1], col[2]);
            let k = Vector3::new(col[3], col[4], col[5]) - c.cross(&l);
            col[3] = k.x;
            col[4] = k.y;
            col[5] = k.z;
        }
        Ok(&data.ag)
    }

    /// Jacobian of the centre of mass (3 x nv), from the subtree masses and COMs.
    pub fn com_jacobian<'d>(&self, data: &'d mut Data, q: &[f64]) -> Result<&'d DMatrix<f64>, ModelError> {
        self.check_data(data)?;
        self.check_len("q", q)?;
        self.reference_kinematics(data, q);
        self.com_jacobian_from_placements(data);
        Ok(&data.com_jacobian)
    }

    /// [`Self::com_jacobian`] at the placements already in `data`.
    pub(crate) fn com_jacobian_from_placements(&self, data: &mut Data) {
        self.com_jacobian_with_points_from_placements(data, &[]);
    }

    /// [`Self::com_jacobian_from_placements`] of the model with the point masses `points` added
    /// to their bodies (bodies out of range are skipped; the caller checks them).
    pub(crate) fn com_jacobian_with_points_from_placements(&self, data: &mut Data, points: &[PointMass]) {
        data.sub_mass[0] = 0.0;
        data.sub_mc[0] = Vector3::zeros();
        for b in 1..self.nbodies() {
            let i = &self.inertias[b];
            data.sub_mass[b] = i.mass;
            data.sub_mc[b] = data.o_m_r[b].act_point(&i.com) * i.mass;
        }
        let mut total = self.total_mass;
        for p in points {
            if let (Some(placement), Some(m), Some(mc)) =
                (data.o_m_r.get(p.body), data.sub_mass.get_mut(p.body), data.sub_mc.get_mut(p.body))
            {
                *m += p.mass;
                *mc += placement.act_point(&p.point) * p.mass;
                total += p.mass;
            }
        }
        for b in (1..self.nbodies()).rev() {
            let p = self.parents[b];
            let (m, mc) = (data.sub_mass[b], data.sub_mc[b]);
            data.sub_mass[p] += m;
            data.sub_mc[p] += mc;
        }
        let total = if total > 0.0 { total } else { 1.0 };
        data.com = data.sub_mc[0] / total + data.p_ref;
        for b in 1..self.nbodies() {
            let m = &data.o_m_r[b];
            let axis = m.rot * self.subspaces_axis(b);
            // d(sum m c)/dq of the subtree, about the joint: axis x (m_sub c_sub - m_sub p_joint).
            let col = match self.joints[b - 1].kind {
                crate::model::JointKind::Prismatic => axis * data.sub_mass[b],
                _ => axis.cross(&(data.sub_mc[b] - m.trans * data.sub_mass[b])),
            } / total;
            data.com_jacobian[(0, b - 1)] = col.x;
            data.com_jacobian[(1, b - 1)] = col.y;
            data.com_jacobian[(2, b - 1)] = col.z;
        }
    }

    /// Centroidal momentum `h = A(q) v` (`[l; k]` about the COM).
    pub fn centroidal_momentum(&self, data: &mut Data, q: &[f64], v: &[f64]) -> Result<Vector6<f64>, ModelError> {
        self.check_data(data)?;
        self.check_len("q", q)?;
        self.check_len("v", v)?;
        self.world_velocities(data, q, v);
        data.com = self.com_from_placements(data);
        let c = data.com - data.p_ref;
        let mut h = Force::ZERO;
        for b in 1..self.nbodies() {
            h += data.o_m_r[b].act_inertia(&self.inertias[b]).mul_motion(&data.o_v[b]);
        }
        let k = h.ang - c.cross(&h.lin);
        Ok(Vector6::new(h.lin.x, h.lin.y, h.lin.z, k.x, k.y, k.z))
    }

    /// Time variation of the centroidal momentum at zero joint acceleration: `A-dot(q, v) v`.
    pub fn centroidal_momentum_time_variation(
        &self,
        data: &mut Data,
        q: &[f64],
        v: &[f64],
    ) -> Result<Vector6<f64>, ModelError> {
        self.check_data(data)?;
        self.check_len("q", q)?;
        self.check_len("v", v)?;
        self.world_velocities(data, q, v);
        data.com = self.com_from_placements(data);
        let c = data.com - data.p_ref;
        let mut dh = Force::ZERO;
        for b in 1..self.nbodies() {
            let oi = data.o_m_r[b].act_inertia(&self.inertias[b]);
            let ov = data.o_v[b];
            dh += oi.mul_motion(&data.o_a[b]) + ov.cross_force(&oi.mul_motion(&ov));
        }
        // d/dt (k_O - c x l) = k_O-dot - c x l-dot, since c-dot x l = c-dot x m c-dot = 0.
        let k = dh.ang - c.cross(&dh.lin);
        Ok(Vector6::new(dh.lin.x, dh.lin.y, dh.lin.z, k.x, k.y, k.z))
    }
}
