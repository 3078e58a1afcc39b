//! Spatial algebra (Featherstone, as Pinocchio writes it): motions and forces are ordered
//! `[linear; angular]`, a placement `aMb` maps coordinates of frame `b` to frame `a`.

use nalgebra::{Matrix3, Matrix4, Matrix6, Vector3, Vector6};

/// Skew-symmetric matrix `[v]x` such that `[v]x w = v x w`.
#[inline]
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Rotation of angle `angle` about the unit axis `axis` (Rodrigues' formula).
#[inline]
pub fn axis_angle(axis: &Vector3<f64>, angle: f64) -> Matrix3<f64> {
    let (s, c) = angle.sin_cos();
    let t = 1.0 - c;
    let (x, y, z) = (axis.x, axis.y, axis.z);
    Matrix3::new(
        c + t * x * x,
        t * x * y - s * z,
        t * x * z + s * y,
        t * x * y + s * z,
        c + t * y * y,
        t * y * z - s * x,
        t * x * z - s * y,
        t * y * z + s * x,
        c + t * z * z,
    )
}

/// Rotation from URDF roll-pitch-yaw angles: `Rz(yaw) Ry(pitch) Rx(roll)`.
pub fn rpy(roll: f64, pitch: f64, yaw: f64) -> Matrix3<f64> {
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let (sy, cy) = yaw.sin_cos();
    Matrix3::new(
        cy * cp,
        cy * sp * sr - sy * cr,
        cy * sp * cr + sy * sr,
        sy * cp,
        sy * sp * sr + cy * cr,
        sy * sp * cr - cy * sr,
        -sp,
        cp * sr,
        cp * cr,
    )
}

/// Spatial motion vector (twist or spatial acceleration): linear part at the frame origin,
/// angular part.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Motion {
    pub lin: Vector3<f64>,
    pub ang: Vector3<f64>,
}

/// Spatial force vector (wrench): force and moment about the frame origin.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Force {
    pub lin: Vector3<f64>,
    pub ang: Vector3<f64>,
}

impl Motion {
    pub const ZERO: Motion = Motion { lin: Vector3::new(0.0, 0.0, 0.0), ang: Vector3::new(0.0, 0.0, 0.0) };

    #[inline]
    pub fn new(lin: Vector3<f64>, ang: Vector3<f64>) -> Self {
        Motion { lin, ang }
    }
    #[inline]
    pub fn to_vector(&self) -> Vector6<f64> {
        Vector6::new(self.lin.x, self.lin.y, self.lin.z, self.ang.x, self.ang.y, self.ang.z)
    }
    #[inline]
    pub fn from_vector(v: &Vector6<f64>) -> Self {
        Motion { lin: Vector3::new(v[0], v[1], v[2]), ang: Vector3::new(v[3], v[4], v[5]) }
    }
    /// Motion cross product `self x m` (derivative of `m` moving with velocity `self`).
    #[inline]
    pub fn cross(&self, m: &Motion) -> Motion {
        Motion { lin: self.ang.cross(&m.lin) + self.lin.cross(&m.ang), ang: self.ang.cross(&m.ang) }
    }
    /// Dual cross product `self x* f`.
    #[inline]
    pub fn cross_force(&self, f: &Force) -> Force {
        Force { lin: self.ang.cross(&f.lin), ang: self.ang.cross(&f.ang) + self.lin.cross(&f.lin) }
    }
    /// Power pairing `self . f`.
    #[inline]
    pub fn dot(&self, f: &Force) -> f64 {
        self.lin.dot(&f.lin) + self.ang.dot(&f.ang)
    }
    #[inline]
    pub fn scale(&self, s: f64) -> Motion {
        Motion { lin: self.lin * s, ang: self.ang * s }
    }
}

impl core::ops::Add for Motion {
    type Output = Motion;
    #[inline]
    fn add(self, o: Motion) -> Motion {
        Motion { lin: self.lin + o.lin, ang: self.ang + o.ang }
    }
}
impl core::ops::AddAssign for Motion {
    #[inline]
    fn add_assign(&mut self, o: Motion) {
        self.lin += o.lin;
        self.ang += o.ang;
    }
}

impl Force {
    pub const ZERO: Force = Force { lin: Vector3::new(0.0, 0.0, 0.0), ang: Vector3::new(0.0, 0.0, 0.0) };

    #[inline]
    pub fn new(lin: Vector3<f64>, ang: Vector3<f64>) -> Self {
        Force { lin, ang }
    }
    #[inline]
    pub fn to_vector(&self) -> Vector6<f64> {
        Vector6::new(self.lin.x, self.lin.y, self.lin.z, self.ang.x, self.ang.y, self.ang.z)
    }
    #[inline]
    pub fn from_vector(v: &Vector6<f64>) -> Self {
        Force { lin: Vector3::new(v[0], v[1], v[2]), ang: Vector3::new(v[3], v[4], v[5]) }
    }
}

impl core::ops::Add for Force {
    type Output = Force;
    #[inline]
    fn add(self, o: Force) -> Force {
        Force { lin: self.lin + o.lin, ang: self.ang + o.ang }
    }
}
impl core::ops::AddAssign for Force {
    #[inline]
    fn add_assign(&mut self, o: Force) {
        self.lin += o.lin;
        self.ang += o.ang;
    }
}

/// Rigid placement `aMb`: rotation and translation of frame `b` in frame `a`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Se3 {
    pub rot: Matrix3<f64>,
    pub trans: Vector3<f64>,
}

impl Default for Se3 {
    fn default() -> Self {
        Se3::IDENTITY
    }
}

impl Se3 {
    pub const IDENTITY: Se3 =
        Se3 { rot: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0), trans: Vector3::new(0.0, 0.0, 0.0) };

    #[inline]
    pub fn new(rot: Matrix3<f64>, trans: Vector3<f64>) -> Self {
        Se3 { rot, trans }
    }
    /// Composition `aMc = aMb * bMc`.
    #[inline]
    pub fn compose(&self, o: &Se3) -> Se3 {
        Se3 { rot: self.rot * o.rot, trans: self.trans + self.rot * o.trans }
    }
    #[inline]
    pub fn inverse(&self) -> Se3 {
        let rt = self.rot.transpose();
        Se3 { rot: rt, trans: -(rt * self.trans) }
    }
    /// Point of frame `b` expressed in frame `a`.
    #[inline]
    pub fn act_point(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rot * p + self.trans
    }
    /// Motion of frame `b` coordinates expressed in frame `a`.
    #[inline]
    pub fn act_motion(&self, m: &Motion) -> Motion {
        let ang = self.rot * m.ang;
        Motion { lin: self.rot * m.lin + self.trans.cross(&ang), ang }
    }
    /// Motion of frame `a` coordinates expressed in frame `b`.
    #[inline]
    pub fn act_inv_motion(&self, m: &Motion) -> Motion {
        let rt = self.rot.transpose();
        Motion { lin: rt * (m.lin - self.trans.cross(&m.ang)), ang: rt * m.ang }
    }
    /// Force of frame `b` coordinates expressed in frame `a`.
    #[inline]
    pub fn act_force(&self, f: &Force) -> Force {
        let lin = self.rot * f.lin;
        Force { lin, ang: self.rot * f.ang + self.trans.cross(&lin) }
    }
    /// Force of frame `a` coordinates expressed in frame `b`.
    #[inline]
    pub fn act_inv_force(&self, f: &Force) -> Force {
        let rt = self.rot.transpose();
        Force { lin: rt * f.lin, ang: rt * (f.ang - self.trans.cross(&f.lin)) }
    }
    /// Homogeneous 4x4 matrix.
    pub fn to_homogeneous(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.rot);
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.trans);
        m
    }
    /// Inertia `I_b` (expressed in frame `b`) expressed in frame `a`.
    #[inline(always)]
    pub fn act_inertia(&self, i: &Inertia) -> Inertia {
        Inertia { mass: i.mass, com: self.act_point(&i.com), rot_com: self.rot * i.rot_com * self.rot.transpose() }
    }
    /// Symmetric 6x6 (articulated) inertia of frame `b` expressed in frame `a`: `X* I X^-1`.
    pub fn act_matrix6(&self, m: &Matrix6<f64>) -> Matrix6<f64> {
        let r = &self.rot;
        let rt = r.transpose();
        let a = r * m.fixed_view::<3, 3>(0, 0) * rt;
        let b = r * m.fixed_view::<3, 3>(0, 3) * rt;
        let c = r * m.fixed_view::<3, 3>(3, 3) * rt;
        let p = skew(&self.trans);
        let pa = p * a;
        let b_new = b - a * p; // A P^T + B with P^T = -P
        let pb = p * b;
        let c_new = c + pb + pb.transpose() - pa * p;
        let mut out = Matrix6::zeros();
        out.fixed_view_mut::<3, 3>(0, 0).copy_from(&a);
        out.fixed_view_mut::<3, 3>(0, 3).copy_from(&b_new);
        out.fixed_view_mut::<3, 3>(3, 0).copy_from(&b_new.transpose());
        out.fixed_view_mut::<3, 3>(3, 3).copy_from(&c_new);
        out
    }
}

/// Spatial inertia of a rigid body: mass, centre of mass and rotational inertia about the COM,
/// all in the body's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inertia {
    pub mass: f64,
    pub com: Vector3<f64>,
    pub rot_com: Matrix3<f64>,
}

impl Default for Inertia {
    fn default() -> Self {
        Inertia::ZERO
    }
}

impl Inertia {
    pub const ZERO: Inertia = Inertia {
        mass: 0.0,
        com: Vector3::new(0.0, 0.0, 0.0),
        rot_com: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    pub fn new(mass: f64, com: Vector3<f64>, rot_com: Matrix3<f64>) -> Self {
        Inertia { mass, com, rot_com }
    }
    /// Momentum `I v` of the body moving with twist `v`.
    #[inline]
    pub fn mul_motion(&self, v: &Motion) -> Force {
        let lin = (v.lin - self.com.cross(&v.ang)) * self.mass;
        Force { lin, ang: self.rot_com * v.ang + self.com.cross(&lin) }
    }
    /// Sum of two inertias expressed in the same frame (parallel-axis theorem).
    pub fn add(&self, o: &Inertia) -> Inertia {
        let m = self.mass + o.mass;
        if m <= 0.0 {
            return Inertia { mass: 0.0, com: Vector3::zeros(), rot_com: self.rot_com + o.rot_com };
        }
        let com = (self.com * self.mass + o.com * o.mass) / m;
        let d1 = skew(&(self.com - com));
        let d2 = skew(&(o.com - com));
        let rot_com = self.rot_com + o.rot_com - d1 * d1 * self.mass - d2 * d2 * o.mass;
        Inertia { mass: m, com, rot_com }
    }
    /// The 6x6 matrix of this inertia (`[linear; angular]` ordering).
    pub fn to_matrix(&self) -> Matrix6<f64> {
        let m = self.mass;
        let c = skew(&self.com);
        let mc = c * m;
        let mut out = Matrix6::zeros();
        out.fixed_view_mut::<3, 3>(0, 0).copy_from(&(Matrix3::identity() * m));
        out.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-mc));
        out.fixed_view_mut::<3, 3>(3, 0).copy_from(&mc);
        out.fixed_view_mut::<3, 3>(3, 3).copy_from(&(self.rot_com - mc * c));
        out
    }
}

/// Spatial inertia about its frame's origin in first-moment form: mass, first moment
/// `h = m c` and rotational inertia about the origin. Sums are plain sums, which makes it
/// the form for composite inertias.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct InertiaAtOrigin {
    pub mass: f64,
    pub h: Vector3<f64>,
    pub rot_o: Matrix3<f64>,
}

impl InertiaAtOrigin {
    pub const ZERO: InertiaAtOrigin = InertiaAtOrigin {
        mass: 0.0,
        h: Vector3::new(0.0, 0.0, 0.0),
        rot_o: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// `I_O = I_c + m (|c|^2 1 - c c^T)`.
    #[inline]
    pub fn from_inertia(i: &Inertia) -> InertiaAtOrigin {
        let c = &i.com;
        let m = i.mass;
        let mut rot_o = i.rot_com - (c * c.transpose()) * m;
        let d = m * c.norm_squared();
        rot_o[(0, 0)] += d;
        rot_o[(1, 1)] += d;
        rot_o[(2, 2)] += d;
        InertiaAtOrigin { mass: m, h: c * m, rot_o }
    }
    /// Momentum `I v`.
    #[inline]
    pub fn mul_motion(&self, v: &Motion) -> Force {
        Force { lin: v.lin * self.mass - self.h.cross(&v.ang), ang: self.h.cross(&v.lin) + self.rot_o * v.ang }
    }
    #[inline]
    pub fn add_assign(&mut self, o: &InertiaAtOrigin) {
        self.mass += o.mass;
        self.h += o.h;
        self.rot_o += o.rot_o;
    }
    /// The 6x6 matrix `[[m 1, -[h]x], [[h]x, I_O]]`.
    pub fn to_matrix(&self) -> Matrix6<f64> {
        let hx = skew(&self.h);
        let mut out = Matrix6::zeros();
        out.fixed_view_mut::<3, 3>(0, 0).copy_from(&(Matrix3::identity() * self.mass));
        out.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-hx));
        out.fixed_view_mut::<3, 3>(3, 0).copy_from(&hx);
        out.fixed_view_mut::<3, 3>(3, 3).copy_from(&self.rot_o);
        out
    }
    /// `I (v x)`: this inertia times the motion cross-product matrix of `v`, by blocks.
    pub fn mul_cross_matrix(&self, v: &Motion) -> Matrix6<f64> {
        let w = skew(&v.ang);
        let l = skew(&v.lin);
        let h = &self.h;
        // [a]x [b]x = b a^T - (a . b) 1
        let skew_skew = |a: &Vector3<f64>, b: &Vector3<f64>| b * a.transpose() - Matrix3::identity() * a.dot(b);
        let hw = skew_skew(h, &v.ang);
        let hv = skew_skew(h, &v.lin);
        let mut out = Matrix6::zeros();
        out.fixed_view_mut::<3, 3>(0, 0).copy_from(&(w * self.mass));
        out.fixed_view_mut::<3, 3>(0, 3).copy_from(&(l * self.mass - hw));
        out.fixed_view_mut::<3, 3>(3, 0).copy_from(&hw);
        out.fixed_view_mut::<3, 3>(3, 3).copy_from(&(hv + self.rot_o * w));
        out
    }
    /// Centre of mass (the origin for a massless inertia).
    pub fn com(&self) -> Vector3<f64> {
        if self.mass > 0.0 {
            self.h / self.mass
        } else {
            Vector3::zeros()
        }
    }
}

/// Symmetric 6x6 (articulated-body) inertia by 3x3 blocks `[[A, B], [B^T, C]]`, `A` and
/// `C` symmetric: the ABA's rank-one downdates, products and sums on 27 entries instead of
/// 36, with fixed-size 3x3 arithmetic.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct ArticulatedInertia {
    pub a: Matrix3<f64>,
    pub b: Matrix3<f64>,
    pub c: Matrix3<f64>,
}

impl Default for ArticulatedInertia {
    fn default() -> Self {
        ArticulatedInertia::ZERO
    }
}

impl ArticulatedInertia {
    pub const ZERO: ArticulatedInertia = ArticulatedInertia {
        a: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        b: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        c: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// The rigid-body inertia `[[m 1, -[h]x], [[h]x, I_O]]`.
    #[inline]
    pub fn from_rigid(i: &InertiaAtOrigin) -> ArticulatedInertia {
        ArticulatedInertia { a: Matrix3::from_diagonal_element(i.mass), b: -skew(&i.h), c: i.rot_o }
    }
    /// `I v`.
    #[inline]
    pub fn mul_motion(&self, v: &Motion) -> Force {
        Force { lin: self.a * v.lin + self.b * v.ang, ang: self.b.tr_mul(&v.lin) + self.c * v.ang }
    }
    /// `I - u u^T / d`, with `d_inv = 1 / d` (the articulated inertia a joint passes on).
    #[inline]
    pub fn sub_rank_one(&mut self, u: &Force, d_inv: f64) {
        let ul = u.lin * d_inv;
        let ua = u.ang * d_inv;
        self.a -= ul * u.lin.transpose();
        self.b -= ul * u.ang.transpose();
        self.c -= ua * u.ang.transpose();
    }
    #[inline]
    pub fn add_assign(&mut self, o: &ArticulatedInertia) {
        self.a += o.a;
        self.b += o.b;
        self.c += o.c;
    }
    #[inline]
    pub fn trace(&self) -> f64 {
        self.a.trace() + self.c.trace()
    }
    /// The full 6x6 matrix.
    #[cfg(test)]
    pub fn to_matrix(self) -> Matrix6<f64> {
        let mut out = Matrix6::zeros();
        out.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.a);
        out.fixed_view_mut::<3, 3>(0, 3).copy_from(&self.b);
        out.fixed_view_mut::<3, 3>(3, 0).copy_from(&self.b.transpose());
        out.fixed_view_mut::<3, 3>(3, 3).copy_from(&self.c);
        out
    }
}

/// 6x6 matrix of the motion cross product `v x .`.
pub fn motion_cross_matrix(v: &Motion) -> Matrix6<f64> {
    let w = skew(&v.ang);
    let l = skew(&v.lin);
    let mut out = Matrix6::zeros();
    out.fixed_view_mut::<3, 3>(0, 0).copy_from(&w);
    out.fixed_view_mut::<3, 3>(0, 3).copy_from(&l);
    out.fixed_view_mut::<3, 3>(3, 3).copy_from(&w);
    out
}

/// 6x6 matrix of `m -> m x* f` (the force cross product with `f` fixed, "f x-bar").
pub fn force_cross_bar_matrix(f: &Force) -> Matrix6<f64> {
    let fl = -skew(&f.lin);
    let fa = -skew(&f.ang);
    let mut out = Matrix6::zeros();
    out.fixed_view_mut::<3, 3>(0, 3).copy_from(&fl);
    out.fixed_view_mut::<3, 3>(3, 0).copy_from(&fl);
    out.fixed_view_mut::<3, 3>(3, 3).copy_from(&fa);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_se3() -> Se3 {
        Se3::new(rpy(0.3, -0.7, 1.1), Vector3::new(0.2, -0.5, 0.9))
    }

    #[test]
    fn force_cross_bar_is_dual_of_motion_cross() {
        let f = Force::new(Vector3::new(1.0, 2.0, -3.0), Vector3::new(0.5, -0.1, 0.7));
        let v = Motion::new(Vector3::new(-0.3, 0.8, 0.1), Vector3::new(0.4, 0.2, -0.9));
        let a = force_cross_bar_matrix(&f) * v.to_vector();
        let b = v.cross_force(&f).to_vector();
        assert!((a - b).norm() < 1e-14);
    }

    #[test]
    fn motion_and_force_transforms_preserve_power() {
        let m = sample_se3();
        let v = Motion::new(Vector3::new(-0.3, 0.8, 0.1), Vector3::new(0.4, 0.2, -0.9));
        let f = Force::new(Vector3::new(1.0, 2.0, -3.0), Vector3::new(0.5, -0.1, 0.7));
        let p1 = v.dot(&f);
        let p2 = m.act_motion(&v).dot(&m.act_force(&f));
        assert!((p1 - p2).abs() < 1e-13);
        let back = m.act_inv_motion(&m.act_motion(&v));
        assert!((back.to_vector() - v.to_vector()).norm() < 1e-14);
        let backf = m.act_inv_force(&m.act_force(&f));
        assert!((backf.to_vector() - f.to_vector()).norm() < 1e-14);
    }

    #[test]
    fn inertia_matrix_transform_matches_structured_transform() {
        let m = sample_se3();
        let i = Inertia::new(
            2.5,
            Vector3::new(0.1, -0.2, 0.3),
            Matrix3::new(0.3, 0.01, 0.02, 0.01, 0.2, -0.03, 0.02, -0.03, 0.25),
        );
        let a = m.act_matrix6(&i.to_matrix());
        let b = m.act_inertia(&i).to_matrix();
        assert!((a - b).norm() < 1e-13);
        let v = Motion::new(Vector3::new(-0.3, 0.8, 0.1), Vector3::new(0.4, 0.2, -0.9));
        let f1 = i.mul_motion(&v).to_vector();
        let f2 = i.to_matrix() * v.to_vector();
        assert!((f1 - f2).norm() < 1e-13);
    }

    #[test]
    fn inertia_at_origin_matches_the_matrix_form() {
        let i = Inertia::new(
            2.5,
            Vector3::new(0.1, -0.2, 0.3),
            Matrix3::new(0.3, 0.01, 0.02, 0.01, 0.2, -0.03, 0.02, -0.03, 0.25),
        );
        let v = Motion::new(Vector3::new(-0.3, 0.8, 0.1), Vector3::new(0.4, 0.2, -0.9));
        let a = InertiaAtOrigin::from_inertia(&i).mul_motion(&v).to_vector();
        assert!((a - i.to_matrix() * v.to_vector()).norm() < 1e-14);
        assert!((InertiaAtOrigin::from_inertia(&i).com() - i.com).norm() < 1e-15);
        let io = InertiaAtOrigin::from_inertia(&i);
        assert!((io.to_matrix() - i.to_matrix()).norm() < 1e-14);
        assert!((io.mul_cross_matrix(&v) - i.to_matrix() * motion_cross_matrix(&v)).norm() < 1e-14);
    }

    #[test]
    fn articulated_inertia_blocks_match_the_6x6_algebra() {
        let i = Inertia::new(
            2.5,
            Vector3::new(0.1, -0.2, 0.3),
            Matrix3::new(0.3, 0.01, 0.02, 0.01, 0.2, -0.03, 0.02, -0.03, 0.25),
        );
        let full = i.to_matrix();
        let mut ai = ArticulatedInertia::from_rigid(&InertiaAtOrigin::from_inertia(&i));
        assert!((ai.to_matrix() - full).norm() < 1e-14);
        let v = Motion::new(Vector3::new(-0.3, 0.8, 0.1), Vector3::new(0.4, 0.2, -0.9));
        assert!((ai.mul_motion(&v).to_vector() - full * v.to_vector()).norm() < 1e-14);
        let u = Force::new(Vector3::new(0.7, -0.2, 0.4), Vector3::new(0.1, 0.5, -0.3));
        ai.sub_rank_one(&u, 0.8);
        let uv = u.to_vector();
        let down = full - uv * uv.transpose() * 0.8;
        assert!((ai.to_matrix() - down).norm() < 1e-14);
        let mut sum = ai;
        sum.add_assign(&ai);
        assert!((sum.to_matrix() - down * 2.0).norm() < 1e-14);
        assert!((ai.trace() - down.trace()).abs() < 1e-14);
    }

    #[test]
    fn rpy_matches_nalgebra_euler_angles() {
        let r = rpy(0.3, -0.7, 1.1);
        let n = nalgebra::Rotation3::from_euler_angles(0.3, -0.7, 1.1);
        assert!((r - n.matrix()).norm() < 1e-15);
        let a = Vector3::new(1.0, 2.0, 2.0) / 3.0;
        let aa = axis_angle(&a, 0.8);
        let n = nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(a), 0.8);
        assert!((aa - n.matrix()).norm() < 1e-15);
    }
}
