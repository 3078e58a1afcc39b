//! `coriolis_transpose_v` (the O(n) `C(q, v)^T v`) against the Coriolis matrix on both
//! ballbots and at configurations far from the origin.

use ballbot_model::ballbot::Variant;
use ballbot_model::{Data, Model};

const URDFS: [&str; 2] = [Variant::SevenDof.urdf(), Variant::TwoDof.urdf()];

#[test]
fn matches_the_transpose_of_the_coriolis_matrix_times_v() {
    for urdf in URDFS {
        let model = Model::from_urdf_str(urdf).unwrap();
        let mut data = Data::new(&model);
        let n = model.nv();
        for seed in 0..5 {
            let q: Vec<f64> = (0..n)
                .map(|i| ((i * 7 + seed * 13) as f64 * 0.37).sin() * 1.5 + if i < 2 { 40.0 } else { 0.0 })
                .collect();
            let v: Vec<f64> = (0..n).map(|i| ((i * 3 + seed * 5) as f64 * 0.91).cos() * 2.0).collect();
            let c = model.coriolis_matrix(&mut data, &q, &v).unwrap().clone();
            let expected: Vec<f64> = (0..n).map(|k| (0..n).map(|r| c[(r, k)] * v[r]).sum()).collect();
            let got = model.coriolis_transpose_v(&mut data, &q, &v).unwrap().clone();
            let scale = expected.iter().fold(1.0f64, |a, x| a.max(x.abs()));
            for k in 0..n {
                assert!((got[k] - expected[k]).abs() <= 1e-9 * scale, "coordinate {k}: {} vs {}", got[k], expected[k]);
            }
        }
    }
}
