//! Partial derivatives of the centroidal momentum `h = A(q) v` with respect to `q`, the
//! first derivatives the whole-body planner needs for momentum consistency (eq. 6.11) and
//! the momentum-rate cost (eq. 6.8). One forward and two backward passes, no allocation.
//!
//! Derivation (world-aligned frame at `p_ref`): moving coordinate `i` by `dq` moves every
//! body of its subtree by the twist `S_i dq`, so `dI_b = S_i x* I_b - I_b S_i x` and, for the
//! bodies below joint `i`, `dV_b = S_i x (V_b - V_lambda(i)) dq`. Summed over the subtree the
//! terms collapse to `d h_O / dq_i = S_i x* H_i - I_i (S_i x V_lambda(i))`, with `H_i` and `I_i`
//! the momentum and composite inertia of the subtree. About the COM `c`:
//! `dk_G = dk_O - dc x l - c x dl`, `dc = (w_i x h_i + m_i v_i) / m` (`h_i` the subtree's first
//! moment).

use nalgebra::{DMatrix, Vector3, Vector6};

use crate::data::Data;
use crate::error::ModelError;
use crate::model::Model;
use crate::spatial::{Force, InertiaAtOrigin};

impl Model {
    /// Centroidal momentum `h = [l; k]` (about the COM) and its partial derivative with respect
    /// to `q` at fixed `v`, written into `dh_dq` (6 x nv). The derivative with respect to `v`
    /// is the centroidal momentum matrix `A(q)` (eq. 6.4).
    pub fn centroidal_momentum_derivatives(
        &self,
        data: &mut Data,
        q: &[f64],
        v: &[f64],
        dh_dq: &mut DMatrix<f64>,
    ) -> Result<Vector6<f64>, ModelError> {
        self.check_data(data)?;
        self.check_len("q", q)?;
        self.check_len("v", v)?;
        let nv = self.joints.len();
        if dh_dq.nrows() != 6 || dh_dq.ncols() != nv {
            return Err(ModelError::DimensionMismatch {
                argument: "dh_dq",
                expected: 6 * nv,
                got: dh_dq.nrows() * dh_dq.ncols(),
            });
        }
        self.world_velocities(data, q, v);
        data.o_yc[0] = InertiaAtOrigin::ZERO;
        data.f[0] = Force::ZERO;
        for b in 1..self.nbodies() {
            let inertia = InertiaAtOrigin::from_inertia(&data.o_m_r[b].act_inertia(&self.inertias[b]));
            data.f[b] = inertia.mul_motion(&data.o_v[b]);
            data.o_yc[b] = inertia;
        }
        // Subtree sums: after this pass `o_yc[b]` and `f[b]` hold the subtree of body `b`.
        for b in (1..self.nbodies()).rev() {
            let p = self.parents[b];
            let (yc, hb) = (data.o_yc[b], data.f[b]);
            data.o_yc[p].add_assign(&yc);
            data.f[p] += hb;
        }
        let total = data.o_yc[0];
        let m = if total.mass > 0.0 { total.mass } else { 1.0 };
        let c = total.h / m;
        let l = data.f[0].lin;
        let k = data.f[0].ang - c.cross(&l);
        for b in 1..self.nbodies() {
            let s = data.o_s[b];
            let sub = &data.o_yc[b];
            let vp = data.o_v[self.parents[b]];
            let d = s.cross_force(&data.f[b]);
            let e = sub.mul_motion(&s.cross(&vp));
            let dl: Vector3<f64> = d.lin - e.lin;
            let dk_o: Vector3<f64> = d.ang - e.ang;
            let dc = (s.ang.cross(&sub.h) + s.lin * sub.mass) / m;
            let dk = dk_o - dc.cross(&l) - c.cross(&dl);
            let mut col = dh_dq.column_mut(b - 1);
            col[0] = dl.x;
            col[1] = dl.y;
            col[2] = dl.z;
            col[3] = dk.x;
            col[4] = dk.y;
            col[5] = dk.z;
        }
        data.com = c + data.p_ref;
        Ok(Vector6::new(l.x, l.y, l.z, k.x, k.y, k.z))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> Model {
        Model::from_urdf_str(crate::ballbot::Variant::SevenDof.urdf()).unwrap()
    }

    fn state(nv: usize, seed: f64) -> (Vec<f64>, Vec<f64>) {
        let q = (0..nv).map(|i| 0.3 * ((i as f64 + 1.0) * seed).sin() + if i < 2 { 2.0 } else { 0.0 }).collect();
        let v = (0..nv).map(|i| 0.7 * ((i as f64 + 2.0) * seed * 1.3).cos()).collect();
        (q, v)
    }

    #[test]
    fn momentum_matches_the_centroidal_momentum() {
        let m = model();
        let mut data = Data::new(&m);
        let (q, v) = state(m.nv(), 0.37);
        let mut d = DMatrix::zeros(6, m.nv());
        let h = m.centroidal_momentum_derivatives(&mut data, &q, &v, &mut d).unwrap();
        let h_ref = m.centroidal_momentum(&mut data, &q, &v).unwrap();
        assert!((h - h_ref).norm() < 1e-10 * (1.0 + h_ref.norm()), "{h} vs {h_ref}");
    }

    #[test]
    fn derivative_matches_central_differences() {
        let m = model();
        let mut data = Data::new(&m);
        for seed in [0.37, 1.1, 2.9] {
            let (q, v) = state(m.nv(), seed);
            let mut d = DMatrix::zeros(6, m.nv());
            m.centroidal_momentum_derivatives(&mut data, &q, &v, &mut d).unwrap();
            let eps = 1e-6;
            for j in 0..m.nv() {
                let mut qp = q.clone();
                let mut qm = q.clone();
                qp[j] += eps;
                qm[j] -= eps;
                let hp = m.centroidal_momentum(&mut data, &qp, &v).unwrap();
                let hm = m.centroidal_momentum(&mut data, &qm, &v).unwrap();
                let fd = (hp - hm) / (2.0 * eps);
                for r in 0..6 {
                    assert!(
                        (d[(r, j)] - fd[r]).abs() < 1e-6 * (1.0 + fd[r].abs()),
                        "seed {seed} row {r} col {j}: {} vs {}",
                        d[(r, j)],
                        fd[r]
                    );
                }
            }
        }
    }

    #[test]
    fn directional_derivative_along_v_is_a_dot_v() {
        // d/dt h at zero acceleration = (dh/dq) v: the model's independent A-dot v.
        let m = model();
        let mut data = Data::new(&m);
        let (q, v) = state(m.nv(), 0.8);
        let mut d = DMatrix::zeros(6, m.nv());
        m.centroidal_momentum_derivatives(&mut data, &q, &v, &mut d).unwrap();
        let dv = &d * nalgebra::DVector::from_column_slice(&v);
        let adv = m.centroidal_momentum_time_variation(&mut data, &q, &v).unwrap();
        for r in 0..6 {
            assert!((dv[r] - adv[r]).abs() < 1e-9 * (1.0 + adv[r].abs()), "row {r}: {} vs {}", dv[r], adv[r]);
        }
    }

    #[test]
    fn wrong_output_shape_is_an_error() {
        let m = model();
        let mut data = Data::new(&m);
        let (q, v) = state(m.nv(), 0.3);
        let mut d = DMatrix::zeros(6, 3);
        assert!(matches!(
            m.centroidal_momentum_derivatives(&mut data, &q, &v, &mut d),
            Err(ModelError::DimensionMismatch { argument: "dh_dq", .. })
        ));
    }
}
