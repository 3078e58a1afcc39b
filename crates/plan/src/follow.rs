//! Following a plan with the balancing controller (6.3.1, 6.3.2): the lean of the COM-aligned
//! virtual ballbot at each knot is the cascade's lean feed-forward, read along the knots. One
//! definition for the whole-body scenarios and the daemon.

use ballbot_model::ballbot::{BALL_X, BALL_Y};
use ballbot_model::{Data, Model};

/// The lean of the COM-aligned virtual ballbot (3.2.4) at `q`: the COM's angle about the
/// ball centre, in x and y (rad); zero where the COM cannot be computed.
pub fn virtual_lean(model: &Model, data: &mut Data, q: &[f64]) -> [f64; 2] {
    let ball_height = model.joints().first().map(|j| j.placement.trans.z).unwrap_or(0.0);
    let (Some(&x), Some(&y)) = (q.get(BALL_X), q.get(BALL_Y)) else { return [0.0; 2] };
    match model.center_of_mass(data, q) {
        Ok(c) => [(c.x - x).atan2(c.z - ball_height), (c.y - y).atan2(c.z - ball_height)],
        Err(_) => [0.0; 2],
    }
}

/// Value (linear between knots) and rate (of the interval) at fractional knot `s` of a
/// per-knot series with knots `dt` apart; held at the last knot, zero for an empty series.
pub fn along(series: &[[f64; 2]], s: f64, dt: f64) -> ([f64; 2], [f64; 2]) {
    let last = series.len().saturating_sub(1);
    let k = (s.max(0.0).floor() as usize).min(last);
    let (Some(a), b) = (series.get(k), series.get(k + 1)) else { return ([0.0; 2], [0.0; 2]) };
    let b = b.unwrap_or(a);
    let f = (s - k as f64).clamp(0.0, 1.0);
    ([a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])], [(b[0] - a[0]) / dt, (b[1] - a[1]) / dt])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn along_interpolates_between_knots_and_holds_the_last() {
        let series = [[0.0, 0.0], [1.0, 2.0]];
        assert_eq!(along(&series, 0.5, 0.1), ([0.5, 1.0], [10.0, 20.0]));
        assert_eq!(along(&series, 7.0, 0.1), ([1.0, 2.0], [0.0, 0.0]));
        assert_eq!(along(&series, -1.0, 0.1), ([0.0, 0.0], [10.0, 20.0]));
        assert_eq!(along(&[], 0.5, 0.1), ([0.0; 2], [0.0; 2]));
    }

    #[test]
    fn the_virtual_lean_follows_the_ball_away_from_under_the_com() {
        let model = Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../../robots/cmu_ballbot_7dof.urdf"))
            .unwrap_or_else(|e| panic!("{e}"));
        let mut data = Data::new(&model);
        let mut q = vec![0.0; model.nv()];
        let upright = virtual_lean(&model, &mut data, &q);
        q[BALL_X] = 0.1;
        let moved = virtual_lean(&model, &mut data, &q);
        // The whole robot moves with the ball: the COM stays above it.
        assert!((moved[0] - upright[0]).abs() < 1e-12 && (moved[1] - upright[1]).abs() < 1e-12);
        assert_eq!(virtual_lean(&model, &mut data, &[]), [0.0; 2]);
    }
}
