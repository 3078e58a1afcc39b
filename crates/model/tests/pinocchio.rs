//! Cross-validation against Pinocchio 4.1.
//!
//! Every `tests/fixtures/*.json` was written by `scripts/gen_pinocchio_fixtures.py` from Pinocchio
//! on the URDF it names. For each sample we recompute every quantity with our library, map
//! Pinocchio's joint order to ours by joint name, and require
//! `max |ours - pinocchio| <= 1e-9 * max(1, max |pinocchio|)` per array.
//!
//! Run with `cargo test -p ballbot-model --release --test pinocchio -- --nocapture` to see the
//! worst relative error per robot and quantity.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use ballbot_model::{Data, Model, ReferenceFrame};
use nalgebra::{DMatrix, DVector};
use serde::Deserialize;

const TOL: f64 = 1e-9;

#[derive(Deserialize)]
struct Fixture {
    robot: String,
    urdf: String,
    pinocchio_version: String,
    gravity: Vec<f64>,
    joint_names: Vec<String>,
    joint_types: Vec<String>,
    nv: usize,
    total_mass: f64,
    frame_names_checked: Vec<String>,
    samples: Vec<Sample>,
}

#[derive(Deserialize)]
struct Sample {
    q: Vec<f64>,
    v: Vec<f64>,
    a: Vec<f64>,
    tau: Vec<f64>,
    rnea: Vec<f64>,
    crba: Vec<Vec<f64>>,
    aba: Option<Vec<f64>>,
    gravity: Vec<f64>,
    nle: Vec<f64>,
    coriolis: Vec<Vec<f64>>,
    com: Vec<f64>,
    com_velocity: Vec<f64>,
    com_jacobian: Vec<Vec<f64>>,
    ag: Vec<Vec<f64>>,
    hg: Vec<f64>,
    dhg: Vec<f64>,
    frames: BTreeMap<String, FrameRef>,
}

#[derive(Deserialize)]
struct FrameRef {
    pose: Vec<Vec<f64>>,
    jacobian: Option<Vec<Vec<f64>>>,
    djv: Option<Vec<f64>>,
    jacobian_local: Option<Vec<Vec<f64>>>,
    jacobian_world: Option<Vec<Vec<f64>>>,
    jacobian_dot_lwa: Option<Vec<Vec<f64>>>,
    jacobian_dot_local: Option<Vec<Vec<f64>>>,
    jacobian_dot_world: Option<Vec<Vec<f64>>>,
}

/// Worst error of one comparison.
#[derive(Clone, Debug)]
struct Worst {
    rel: f64,
    abs: f64,
    scale: f64,
    at: String,
}

/// Accumulates the worst relative error per quantity and every tolerance violation.
struct Report {
    robot: String,
    worst: BTreeMap<&'static str, Worst>,
    failures: Vec<String>,
}

impl Report {
    fn new(robot: &str) -> Report {
        Report { robot: robot.to_owned(), worst: BTreeMap::new(), failures: Vec::new() }
    }

    /// Compare `ours` with `reference` (same shape: rows of equal length; a vector is one row).
    /// `entry_name(i, j)` names entry (i, j) in the reference's indexing for error messages.
    fn check(
        &mut self,
        sample: usize,
        quantity: &'static str,
        what: &str,
        reference: &[Vec<f64>],
        ours: &dyn Fn(usize, usize) -> f64,
        entry_name: &dyn Fn(usize, usize) -> String,
    ) {
        let scale = reference.iter().flatten().fold(1.0f64, |m, x| m.max(x.abs()));
        let mut max_abs = 0.0f64;
        let mut at = (0, 0);
        let mut nan = false;
        for (i, row) in reference.iter().enumerate() {
            for (j, &r) in row.iter().enumerate() {
                let o = ours(i, j);
                let e = (o - r).abs();
                if !e.is_finite() {
                    nan = true;
                    at = (i, j);
                    max_abs = f64::INFINITY;
                } else if e > max_abs && !nan {
                    max_abs = e;
                    at = (i, j);
                }
            }
        }
        let rel = max_abs / scale;
        let location = format!("sample {sample}{what}, entry {}", entry_name(at.0, at.1));
        if rel.is_nan() || rel > TOL {
            let (i, j) = at;
            self.failures.push(format!(
                "{}: {quantity} mismatch at {location}: ours {:e}, pinocchio {:e}, |err| {:e} > {TOL:e} * {:e} (rel {:e})",
                self.robot,
                ours(i, j),
                reference[i][j],
                max_abs,
                scale,
                rel
            ));
        }
        let w = self.worst.entry(quantity).or_insert(Worst { rel: -1.0, abs: 0.0, scale: 1.0, at: String::new() });
        if rel > w.rel || rel.is_nan() {
            *w = Worst { rel, abs: max_abs, scale, at: location };
        }
    }
}

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join("..")
}

fn fixture_files() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests").join("fixtures");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display()))
        .map(|e| e.expect("fixture dir entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    files
}

/// Entry `i` of a vector in our order, looked up by Pinocchio's index `i`.
fn pin_order(x: DVector<f64>, perm: Vec<usize>) -> impl Fn(usize, usize) -> f64 {
    move |i, _| x[perm[i]]
}

fn col(x: &[f64]) -> Vec<Vec<f64>> {
    x.iter().map(|&v| vec![v]).collect()
}

/// One robot: returns its report.
fn check_fixture(path: &Path) -> Report {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let fx: Fixture = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: bad fixture: {e}", path.display()));
    let mut rep = Report::new(&fx.robot);
    let urdf = repo_root().join(&fx.urdf);
    let model = match Model::from_urdf_file(&urdf) {
        Ok(m) => m,
        Err(e) => {
            rep.failures.push(format!("{}: cannot load {}: {e}", fx.robot, urdf.display()));
            return rep;
        }
    };
    let nv = fx.nv;
    if model.nv() != nv {
        rep.failures.push(format!("{}: nv: ours {} != pinocchio {}", fx.robot, model.nv(), nv));
        return rep;
    }
    assert_eq!(fx.joint_names.len(), nv, "{}: fixture joint_names", fx.robot);

    // perm[k]: our coordinate index of Pinocchio's k-th joint
    let ours_names = model.joint_names();
    let mut perm = Vec::with_capacity(nv);
    for name in &fx.joint_names {
        match ours_names.iter().position(|n| n == name) {
            Some(i) => perm.push(i),
            None => {
                rep.failures
                    .push(format!("{}: Pinocchio joint `{name}` is not a joint of ours ({ours_names:?})", fx.robot));
                return rep;
            }
        }
    }
    for (k, ty) in fx.joint_types.iter().enumerate() {
        let ours = model.joints()[perm[k]].kind.as_str();
        if ours != ty {
            rep.failures.push(format!("{}: joint `{}` type: ours {ours}, pinocchio {ty}", fx.robot, fx.joint_names[k]));
        }
    }
    let mass_err = (model.total_mass() - fx.total_mass).abs() / fx.total_mass.abs().max(1.0);
    if mass_err.is_nan() || mass_err > TOL {
        rep.failures.push(format!(
            "{}: total mass: ours {} != pinocchio {} (Pinocchio excludes bodies welded to the fixed base)",
            fx.robot,
            model.total_mass(),
            fx.total_mass
        ));
    }
    rep.worst.insert(
        "total_mass",
        Worst {
            rel: mass_err,
            abs: mass_err * fx.total_mass.abs().max(1.0),
            scale: fx.total_mass.abs().max(1.0),
            at: String::new(),
        },
    );
    let g = model.gravity();
    let g_err = (0..3).map(|i| (g[i] - fx.gravity[i]).abs()).fold(0.0, f64::max);
    if g_err.is_nan() || g_err > TOL * 9.81 {
        rep.failures.push(format!("{}: gravity: ours {:?} != pinocchio {:?}", fx.robot, g.as_slice(), fx.gravity));
    }

    let jn = |k: usize| fx.joint_names[k].clone();
    let mut frame_ids = BTreeMap::new();
    for name in &fx.frame_names_checked {
        match model.frame_id(name) {
            Some(id) => {
                frame_ids.insert(name.clone(), id);
            }
            None => rep.failures.push(format!("{}: frame `{name}` unknown to our model", fx.robot)),
        }
    }

    let mut data = Data::new(&model);
    // to our order: x_ours[perm[k]] = x_pin[k]
    let to_ours = |x: &[f64]| {
        let mut y = vec![0.0; nv];
        for (k, &p) in perm.iter().enumerate() {
            y[p] = x[k];
        }
        y
    };
    for (s, smp) in fx.samples.iter().enumerate() {
        let (q, v, a, tau) = (to_ours(&smp.q), to_ours(&smp.v), to_ours(&smp.a), to_ours(&smp.tau));
        let by_joint = |i: usize, _j: usize| format!("[{i}] ({})", jn(i));
        let by_joint_pair = |i: usize, j: usize| format!("[{i}][{j}] ({}, {})", jn(i), jn(j));
        let by_row_joint = |i: usize, j: usize| format!("[{i}][{j}] (row {i}, joint {})", jn(j));
        let by_index = |i: usize, _j: usize| format!("[{i}]");
        let by_rc = |i: usize, j: usize| format!("[{i}][{j}]");
        let vec_in_pin_order = |x: &DVector<f64>| pin_order(x.clone(), perm.clone());

        let r = model.rnea(&mut data, &q, &v, &a).expect("rnea").clone();
        rep.check(s, "rnea", "", &col(&smp.rnea), &vec_in_pin_order(&r), &by_joint);

        let m: DMatrix<f64> = model.crba(&mut data, &q).expect("crba").clone();
        rep.check(s, "crba", "", &smp.crba, &|i, j| m[(perm[i], perm[j])], &by_joint_pair);

        if let Some(aba_ref) = &smp.aba {
            let x = model.aba(&mut data, &q, &v, &tau).expect("aba").clone();
            rep.check(s, "aba", "", &col(aba_ref), &vec_in_pin_order(&x), &by_joint);
        }

        let gr = model.generalized_gravity(&mut data, &q).expect("generalized_gravity").clone();
        rep.check(s, "gravity", "", &col(&smp.gravity), &vec_in_pin_order(&gr), &by_joint);

        let nle = model.nonlinear_effects(&mut data, &q, &v).expect("nonlinear_effects").clone();
        rep.check(s, "nle", "", &col(&smp.nle), &vec_in_pin_order(&nle), &by_joint);

        let c: DMatrix<f64> = model.coriolis_matrix(&mut data, &q, &v).expect("coriolis_matrix").clone();
        rep.check(s, "coriolis", "", &smp.coriolis, &|i, j| c[(perm[i], perm[j])], &by_joint_pair);

        let com = model.center_of_mass(&mut data, &q).expect("center_of_mass");
        rep.check(s, "com", "", &col(&smp.com), &|i, _| com[i], &by_index);

        let vcom = model.center_of_mass_velocity(&mut data, &q, &v).expect("center_of_mass_velocity");
        rep.check(s, "com_velocity", "", &col(&smp.com_velocity), &|i, _| vcom[i], &by_index);

        let jcom: DMatrix<f64> = model.com_jacobian(&mut data, &q).expect("com_jacobian").clone();
        rep.check(s, "com_jacobian", "", &smp.com_jacobian, &|i, j| jcom[(i, perm[j])], &by_row_joint);

        let ag: DMatrix<f64> =
            model.centroidal_momentum_matrix(&mut data, &q).expect("centroidal_momentum_matrix").clone();
        rep.check(s, "ag", "", &smp.ag, &|i, j| ag[(i, perm[j])], &by_row_joint);

        let hg = model.centroidal_momentum(&mut data, &q, &v).expect("centroidal_momentum");
        rep.check(s, "hg", "", &col(&smp.hg), &|i, _| hg[i], &by_index);

        let dhg =
            model.centroidal_momentum_time_variation(&mut data, &q, &v).expect("centroidal_momentum_time_variation");
        rep.check(s, "dhg", "", &col(&smp.dhg), &|i, _| dhg[i], &by_index);

        model.forward_kinematics(&mut data, &q).expect("forward_kinematics");
        for (name, fr) in &smp.frames {
            let Some(&fid) = frame_ids.get(name) else { continue };
            let what = format!(", frame `{name}`");
            let pose = data.frame_placement(fid).expect("frame_placement").to_homogeneous();
            rep.check(s, "frame_pose", &what, &fr.pose, &|i, j| pose[(i, j)], &by_rc);
        }
        for (name, fr) in &smp.frames {
            let Some(&fid) = frame_ids.get(name) else { continue };
            let what = format!(", frame `{name}`");
            if let Some(jref) = &fr.jacobian {
                let jac: DMatrix<f64> = model.frame_jacobian(&mut data, &q, fid).expect("frame_jacobian").clone();
                rep.check(s, "frame_jacobian", &what, jref, &|i, j| jac[(i, perm[j])], &by_row_joint);
            }
            if let Some(dref) = &fr.djv {
                let djv = model
                    .frame_jacobian_time_variation_v(&mut data, &q, &v, fid)
                    .expect("frame_jacobian_time_variation_v");
                rep.check(s, "frame_djv", &what, &col(dref), &|i, _| djv[i], &by_index);
            }
            let jacobians = [
                ("jacobian_local", ReferenceFrame::Local, &fr.jacobian_local),
                ("jacobian_world", ReferenceFrame::World, &fr.jacobian_world),
            ];
            for (quantity, rf, jref) in jacobians {
                let Some(jref) = jref else { continue };
                let jac: DMatrix<f64> =
                    model.frame_jacobian_in(&mut data, &q, fid, rf).expect("frame_jacobian_in").clone();
                rep.check(s, quantity, &what, jref, &|i, j| jac[(i, perm[j])], &by_row_joint);
            }
            let rates = [
                ("jacobian_dot_lwa", "bias_acc_lwa", ReferenceFrame::LocalWorldAligned, &fr.jacobian_dot_lwa),
                ("jacobian_dot_local", "bias_acc_local", ReferenceFrame::Local, &fr.jacobian_dot_local),
                ("jacobian_dot_world", "bias_acc_world", ReferenceFrame::World, &fr.jacobian_dot_world),
            ];
            for (quantity, bias_quantity, rf, dref) in rates {
                let Some(dref) = dref else { continue };
                let dj: DMatrix<f64> = model
                    .frame_jacobian_time_variation(&mut data, &q, &v, fid, rf)
                    .expect("frame_jacobian_time_variation")
                    .clone();
                rep.check(s, quantity, &what, dref, &|i, j| dj[(i, perm[j])], &by_row_joint);
                // Pinocchio's dJ/dt v, the frame's acceleration at zero joint acceleration.
                let bias_ref: Vec<f64> =
                    dref.iter().map(|row| row.iter().zip(&smp.v).map(|(d, x)| d * x).sum()).collect();
                let bias = model.frame_bias_acceleration(&mut data, &q, &v, fid, rf).expect("frame_bias_acceleration");
                rep.check(s, bias_quantity, &what, &col(&bias_ref), &|i, _| bias[i], &by_index);
            }
        }
    }
    println!(
        "{}: nv {}, {} samples, {} frames (pinocchio {}, {})",
        fx.robot,
        nv,
        fx.samples.len(),
        fx.frame_names_checked.len(),
        fx.pinocchio_version,
        fx.urdf
    );
    for (q, w) in &rep.worst {
        println!("  {q:<16} worst rel {:9.2e}  (abs {:9.2e}, scale {:9.2e}) {}", w.rel, w.abs, w.scale, w.at);
    }
    rep
}

#[test]
fn pinocchio_fixtures() {
    let files = fixture_files();
    // Every robot's fixture has the Jacobians in all three frames and the dJ/dt matrices.
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        for key in ["jacobian_local", "jacobian_world", "jacobian_dot_lwa", "jacobian_dot_local", "jacobian_dot_world"]
        {
            assert!(text.contains(&format!("\"{key}\"")), "{}: no `{key}` (regenerate the fixtures)", f.display());
        }
    }
    assert!(!files.is_empty(), "no fixtures in tests/fixtures (run scripts/gen_pinocchio_fixtures.py)");
    let mut overall: BTreeMap<&'static str, (f64, String)> = BTreeMap::new();
    let mut failures = Vec::new();
    for f in &files {
        let rep = check_fixture(f);
        for (q, w) in &rep.worst {
            let e = overall.entry(q).or_insert((-1.0, String::new()));
            if w.rel > e.0 || w.rel.is_nan() {
                *e = (w.rel, format!("{} {}", rep.robot, w.at));
            }
        }
        failures.extend(rep.failures);
    }
    println!("worst relative error over all {} robots (tolerance {TOL:e}):", files.len());
    for (q, (rel, at)) in &overall {
        println!("  {q:<16} {rel:9.2e}  ({at})");
    }
    if !failures.is_empty() {
        let n = failures.len();
        let shown: Vec<_> = failures.into_iter().take(60).collect();
        let more = if n > 60 { "\n..." } else { "" };
        panic!(
            "{n} mismatches against Pinocchio (if a URDF changed, regenerate the fixtures with \
             `python3 scripts/gen_pinocchio_fixtures.py`):\n{}{more}",
            shown.join("\n")
        );
    }
}
