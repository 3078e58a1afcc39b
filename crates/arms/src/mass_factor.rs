//! The Cholesky factor of the whole-model mass matrix (eq. 5.4's `M`), computed once a tick and
//! shared by both arms' task-space laws, with the one solve they need: `J M^-1` for an
//! end-effector Jacobian `J` (eqs. 5.9, 5.32), its six rows solved together.

use nalgebra::SMatrix;

use crate::taskspace::NV;

/// `M = L L^T` of the 19-DOF mass matrix.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MassFactor {
    /// Rows of `L` (lower triangular): `rows[k][i] = L[k, i]`.
    rows: [[f64; NV]; NV],
}

impl MassFactor {
    /// The factor of `mass` (nalgebra's Cholesky), or `None` when it is not positive definite.
    pub fn new(mass: &SMatrix<f64, NV, NV>) -> Option<MassFactor> {
        let lt = mass.cholesky()?.unpack().transpose();
        let mut rows = [[0.0; NV]; NV];
        for (r, c) in rows.iter_mut().zip(lt.as_slice().chunks_exact(NV)) {
            r.copy_from_slice(c);
        }
        Some(MassFactor { rows })
    }

    /// `J M^-1` (6 x 19) for a 6 x 19 `J`: `Z L^T = J` forward, then `X L = Z` backward, each
    /// column of `X` a 6-vector.
    pub fn right_solve(&self, j: &SMatrix<f64, 6, NV>) -> SMatrix<f64, 6, NV> {
        let mut x = [[0.0; 6]; NV];
        for (xk, jk) in x.iter_mut().zip(j.column_iter()) {
            for (d, s) in xk.iter_mut().zip(jk.iter()) {
                *d = *s;
            }
        }
        // Z[:, k] = (J[:, k] - sum_{i<k} Z[:, i] L[k, i]) / L[k, k].
        for (k, row) in self.rows.iter().enumerate() {
            let Some((done, rest)) = x.split_at_mut_checked(k) else { break };
            let (Some(xk), Some(d)) = (rest.first_mut(), row.get(k)) else { break };
            for (zi, lki) in done.iter().zip(row.iter()) {
                axpy(xk, zi, *lki);
            }
            scale(xk, *d);
        }
        // X[:, k] = (Z[:, k] - sum_{i>k} X[:, i] L[i, k]) / L[k, k], the sum in the order of
        // nalgebra's dot product (eight partial sums), so that the result is its solve's bit
        // for bit.
        for k in (0..NV).rev() {
            let Some((head, later)) = x.split_at_mut_checked(k + 1) else { break };
            let (Some(xk), Some(d)) = (head.last_mut(), self.rows.get(k).and_then(|r| r.get(k))) else { break };
            let below = self.rows.get(k + 1..).unwrap_or(&[]);
            let mut acc = [[0.0; 6]; 8];
            for (xs, ls) in later.chunks_exact(8).zip(below.chunks_exact(8)) {
                for ((a, xi), li) in acc.iter_mut().zip(xs.iter()).zip(ls.iter()) {
                    let l = li.get(k).copied().unwrap_or(0.0);
                    for (ac, xc) in a.iter_mut().zip(xi.iter()) {
                        *ac += l * xc;
                    }
                }
            }
            let mut dot = [0.0; 6];
            let (low, high) = acc.split_at(4);
            for (a, b) in low.iter().zip(high.iter()) {
                for ((r, x), y) in dot.iter_mut().zip(a.iter()).zip(b.iter()) {
                    *r += x + y;
                }
            }
            let blocks = later.len() / 8 * 8;
            for (xi, li) in later.iter().zip(below.iter()).skip(blocks) {
                let l = li.get(k).copied().unwrap_or(0.0);
                for (r, xc) in dot.iter_mut().zip(xi.iter()) {
                    *r += l * xc;
                }
            }
            for (xc, r) in xk.iter_mut().zip(dot.iter()) {
                *xc = (*xc - r) / *d;
            }
        }
        let mut out = SMatrix::<f64, 6, NV>::zeros();
        for (mut col, xk) in out.column_iter_mut().zip(x.iter()) {
            for (d, s) in col.iter_mut().zip(xk.iter()) {
                *d = *s;
            }
        }
        out
    }
}

/// `acc -= x * l`.
#[inline(always)]
fn axpy(acc: &mut [f64; 6], x: &[f64; 6], l: f64) {
    for (a, xi) in acc.iter_mut().zip(x.iter()) {
        *a -= xi * l;
    }
}

/// `acc /= d`.
#[inline(always)]
fn scale(acc: &mut [f64; 6], d: f64) {
    for a in acc.iter_mut() {
        *a /= d;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn right_solve_is_j_times_the_inverse_mass() {
        let a = SMatrix::<f64, NV, NV>::from_fn(|r, c| ((r * NV + c) as f64 * 0.61).sin());
        let m = a * a.transpose() + SMatrix::<f64, NV, NV>::identity() * 0.5;
        let j = SMatrix::<f64, 6, NV>::from_fn(|r, c| ((r + 3 * c) as f64 * 0.23).cos());
        let x = MassFactor::new(&m).unwrap().right_solve(&j);
        let reference = j * m.try_inverse().unwrap();
        assert!((x - reference).norm() < 1e-9 * reference.norm(), "{}", (x - reference).norm());
        assert!((x * m - j).norm() < 1e-10 * j.norm());
        assert!(MassFactor::new(&(-m)).is_none());
        let mut nan = m;
        nan[(4, 4)] = f64::NAN;
        assert!(MassFactor::new(&nan).is_none());
        // The factor and the solve are nalgebra's bit for bit.
        assert_eq!(x.transpose(), m.cholesky().unwrap().solve(&j.transpose()));
        let f = MassFactor::new(&m).unwrap();
        let l = m.cholesky().unwrap().unpack();
        assert_eq!(SMatrix::<f64, NV, NV>::from_fn(|r, c| f.rows[r][c]), l);
    }
}
