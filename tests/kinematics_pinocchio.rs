//! Our forward kinematics and Jacobians against Pinocchio's (`pin` from PyPI, installed by scripts/test.sh), on a
//! thousand random configurations of each built-in arm and of a URDF read from a file: they must agree to 1e-9 m
//! and 1e-9 rad.

mod common;

use std::process::Command;

use dexmouse_kinematics::{ArmModel, FR5_URDF, GEN3_URDF, IkConfig, IkSolver};

/// The seeded generator of the tests (fastrand), floats in [0, 1).
struct Rng(fastrand::Rng);
impl Rng {
    fn new(seed: u64) -> Self {
        Self(fastrand::Rng::with_seed(seed))
    }
    fn next(&mut self) -> f64 {
        self.0.f64()
    }
}

/// A URDF of our own: a 7-joint arm with tilted axes, offsets in every direction and fixed joints between, so the
/// comparison covers more than z axes.
const ODD_ARM: &str = r#"<?xml version="1.0"?>
<robot name="odd">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="l2b"/><link name="l3"/><link name="l4"/>
  <link name="l5"/><link name="l6"/><link name="l7"/><link name="tool"/>
  <joint name="a1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0.01 -0.02 0.2" rpy="0.1 0.2 0.3"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="2" effort="1"/></joint>
  <joint name="a2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0.05 0.1" rpy="1.5707963267948966 0 0"/><axis xyz="0 1 1"/><limit lower="-2" upper="2" velocity="2" effort="1"/></joint>
  <joint name="f1" type="fixed"><parent link="l2"/><child link="l2b"/><origin xyz="0.03 0 0.02" rpy="0 0.4 0"/></joint>
  <joint name="a3" type="continuous"><parent link="l2b"/><child link="l3"/><origin xyz="0.3 0 0" rpy="0 0 0.7"/><axis xyz="1 0 0"/><limit effort="1" velocity="2"/></joint>
  <joint name="a4" type="revolute"><parent link="l3"/><child link="l4"/><origin xyz="0 0 0.25" rpy="-0.3 0 0"/><axis xyz="0.2 -0.5 0.8"/><limit lower="-2.5" upper="2.5" velocity="2" effort="1"/></joint>
  <joint name="a5" type="revolute"><parent link="l4"/><child link="l5"/><origin xyz="0.02 0.2 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" velocity="2" effort="1"/></joint>
  <joint name="a6" type="revolute"><parent link="l5"/><child link="l6"/><origin xyz="0 0 0.1" rpy="0.5 -0.5 0.5"/><axis xyz="-1 0 0"/><limit lower="-2" upper="2" velocity="2" effort="1"/></joint>
  <joint name="a7" type="continuous"><parent link="l6"/><child link="l7"/><origin xyz="0 0 0.08" rpy="3.14159 0 0"/><axis xyz="0 0 -1"/><limit effort="1" velocity="2"/></joint>
  <joint name="t" type="fixed"><parent link="l7"/><child link="tool"/><origin xyz="0.01 0.02 0.12" rpy="0 1.5707963267948966 0"/></joint>
</robot>
"#;

/// Runs tests/pinocchio_fk.py on `configs`; returns Pinocchio's (position, row-major rotation, Jacobian) for each.
fn pinocchio(dir: &common::TempDir, urdf: &std::path::Path, tip: &str, configs: &[Vec<f64>]) -> Vec<serde_json::Value> {
    let request = dir.path().join("request.json");
    let response = dir.path().join("response.json");
    let body = serde_json::json!({ "urdf": urdf, "tip": tip, "q": configs });
    std::fs::write(&request, body.to_string()).unwrap();
    let out = Command::new(common::python())
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/pinocchio_fk.py"))
        .args([&request, &response])
        .output()
        .expect("run python");
    assert!(out.status.success(), "pinocchio_fk.py failed: {}", String::from_utf8_lossy(&out.stderr));
    let theirs: Vec<serde_json::Value> = serde_json::from_str(&std::fs::read_to_string(&response).unwrap()).unwrap();
    assert_eq!(theirs.len(), configs.len());
    theirs
}

fn compare(name: &str, urdf_text: &str, model: &ArmModel) {
    let dir = common::TempDir::new(&format!("pinocchio-{name}"));
    let urdf = dir.path().join(format!("{name}.urdf"));
    std::fs::write(&urdf, urdf_text).unwrap();
    let mut rng = Rng::new(0x5eed ^ name.len() as u64);
    let configs: Vec<Vec<f64>> = (0..1000)
        .map(|_| {
            model
                .joints
                .iter()
                .map(|j| {
                    let (lo, hi) = if j.is_limited() { (j.lower_rad, j.upper_rad) } else { (-6.0, 6.0) };
                    lo + rng.next() * (hi - lo)
                })
                .collect()
        })
        .collect();
    let theirs = pinocchio(&dir, &urdf, &model.tip_link, &configs);
    let n = model.dof();
    let (mut worst_p, mut worst_r, mut worst_j) = (0.0f64, 0.0f64, 0.0f64);
    for (q, t) in configs.iter().zip(&theirs) {
        let vals = |k: &str| -> Vec<f64> { t[k].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect() };
        let (p, r, j) = (vals("p"), vals("R"), vals("J"));
        let (pose, jac) = model.fk_jacobian(q).unwrap();
        let ours_r = pose.rotation.to_rotation_matrix();
        for k in 0..3 {
            worst_p = worst_p.max((pose.translation.vector[k] - p[k]).abs());
            for c in 0..3 {
                worst_r = worst_r.max((ours_r[(k, c)] - r[3 * k + c]).abs());
            }
        }
        let m = jac.to_matrix();
        for row in 0..6 {
            for col in 0..n {
                worst_j = worst_j.max((m[(row, col)] - j[row * n + col]).abs());
            }
        }
    }
    println!(
        "{name}: worst |Δp| {worst_p:.2e} m, |ΔR| {worst_r:.2e}, |ΔJ| {worst_j:.2e} over {} configurations",
        configs.len()
    );
    assert!(worst_p < 1e-9, "{name}: position differs by {worst_p:e} m");
    // Rotation-matrix entries differ by at most the angle between the rotations (to first order).
    assert!(worst_r < 1e-9, "{name}: rotation differs by {worst_r:e}");
    assert!(worst_j < 1e-9, "{name}: Jacobian differs by {worst_j:e}");
}

#[test]
fn gen3_agrees_with_pinocchio() {
    compare("gen3", GEN3_URDF, &ArmModel::builtin("gen3").unwrap());
}

#[test]
fn fr5_agrees_with_pinocchio() {
    compare("fr5", FR5_URDF, &ArmModel::builtin("fr5").unwrap());
}

#[test]
fn a_urdf_from_a_file_agrees_with_pinocchio() {
    let dir = common::TempDir::new("odd-arm");
    let path = dir.path().join("odd.urdf");
    std::fs::write(&path, ODD_ARM).unwrap();
    let model = ArmModel::load(path.to_str().unwrap()).unwrap();
    assert_eq!((model.dof(), model.tip_link.as_str()), (7, "tool"));
    compare("odd", ODD_ARM, &model);
}

/// Our IK's solutions, posed by Pinocchio: they reach the targets (to the solver's tolerance) on Pinocchio's model
/// too.
#[test]
fn ik_solutions_reach_their_targets_in_pinocchio() {
    for (name, urdf_text) in [("gen3", GEN3_URDF), ("fr5", FR5_URDF)] {
        let model = ArmModel::builtin(name).unwrap();
        let dir = common::TempDir::new(&format!("pinocchio-ik-{name}"));
        let urdf = dir.path().join(format!("{name}.urdf"));
        std::fs::write(&urdf, urdf_text).unwrap();
        let mut rng = Rng::new(0xfeed ^ name.len() as u64);
        let mut random = |m: &ArmModel| -> Vec<f64> {
            m.joints
                .iter()
                .map(|j| {
                    let (lo, hi) = if j.is_limited() { (j.lower_rad, j.upper_rad) } else { (-3.0, 3.0) };
                    lo + rng.next() * (hi - lo)
                })
                .collect()
        };
        let mut ik = IkSolver::new(model.clone(), IkConfig::default());
        let (mut targets, mut solutions) = (Vec::new(), Vec::new());
        for _ in 0..200 {
            let target = model.fk(&random(&model)).unwrap();
            let seed = random(&model);
            let mut q = vec![0.0; model.dof()];
            ik.solve(&target, &seed, &mut q).unwrap();
            targets.push(target);
            solutions.push(q);
        }
        let theirs = pinocchio(&dir, &urdf, &model.tip_link, &solutions);
        for (target, t) in targets.iter().zip(&theirs) {
            let p: Vec<f64> = t["p"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
            let r: Vec<f64> = t["R"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
            let d = (target.translation.vector - dexmouse_kinematics::Vector3::new(p[0], p[1], p[2])).norm();
            let ours = target.rotation.to_rotation_matrix();
            let m = dexmouse_kinematics::nalgebra::Matrix3::from_row_slice(&r);
            let angle = dexmouse_kinematics::rotation_log(&(ours.matrix() * m.transpose())).norm();
            assert!(d <= 1e-4 && angle <= 1e-3, "{name}: Pinocchio puts the solution {d} m, {angle} rad off");
        }
    }
}
