//! Inverse kinematics, side by side in one run on the same targets: ours (`dexmouse-kinematics`), Pinocchio's
//! standard CLIK loop (through its Python bindings, as documented, and the same loop as Gauss–Newton), and the
//! `k` crate's `JacobianIkSolver`. Two workloads on the Kinova Gen3 7-DoF:
//! (a) teleoperation steps: 5 mm and 2° from the current pose (through the Jacobian, so reachable), seeded with
//!     the current joints;
//! (b) random reachable targets (the pose of random joints) from random seeds.
//! A solve succeeds when the result is within 0.1 mm and 1 mrad of the target and inside the joint limits, checked
//! with our FK (itself checked against Pinocchio to 1e-15). Times include failures.
//!
//! Run: `cargo bench --bench ik` (Pinocchio comes from `./scripts/test.sh`'s target/pyenv, or DEXMOUSE_PYTHON).

use std::time::Instant;

use dexmouse_kinematics::{ArmModel, GEN3_URDF, IkConfig, IkSolver, Isometry3, Vector3, pose_error};
use k::prelude::InverseKinematicsSolver;

const TRIALS: usize = 2000;
const POS_TOL_M: f64 = 1e-4;
const ROT_TOL_RAD: f64 = 1e-3;

/// The seeded generator (fastrand), with the sampling the cases need.
struct Rng(fastrand::Rng);
impl Rng {
    fn new(seed: u64) -> Self {
        Self(fastrand::Rng::with_seed(seed))
    }
    fn next(&mut self) -> f64 {
        self.0.f64()
    }
    fn unit(&mut self) -> Vector3<f64> {
        loop {
            let v = Vector3::new(self.next() - 0.5, self.next() - 0.5, self.next() - 0.5);
            if v.norm() > 0.05 && v.norm() < 0.5 {
                return v.normalize();
            }
        }
    }
    fn config(&mut self, m: &ArmModel, fraction: f64) -> Vec<f64> {
        m.joints
            .iter()
            .map(|j| {
                let (lo, hi) = if j.is_limited() {
                    (j.lower_rad, j.upper_rad)
                } else {
                    (-std::f64::consts::PI, std::f64::consts::PI)
                };
                0.5 * (lo + hi) + fraction * (self.next() - 0.5) * (hi - lo)
            })
            .collect()
    }
}

struct Case {
    seed: Vec<f64>,
    target: Isometry3<f64>,
}

#[derive(Default)]
struct Outcome {
    times_us: Vec<f64>,
    ok: usize,
    ok_within_1ms: usize,
    iterations: Vec<f64>,
}

impl Outcome {
    fn record(&mut self, model: &ArmModel, case: &Case, us: f64, q: Option<&[f64]>, iterations: f64) {
        self.times_us.push(us);
        self.iterations.push(iterations);
        let good = q.is_some_and(|q| {
            let inside = model.joints.iter().zip(q).all(|(j, v)| j.contains(*v));
            let (d, a) = pose_error(&model.fk(q).expect("fk"), &case.target);
            inside && d <= POS_TOL_M * 1.0001 && a <= ROT_TOL_RAD * 1.0001
        });
        if good {
            self.ok += 1;
            if us <= 1000.0 {
                self.ok_within_1ms += 1;
            }
        }
    }
}

fn pct(v: &[f64], p: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[((s.len() - 1) as f64 * p).round() as usize]
}

fn cases(model: &ArmModel, teleop: bool, rng: &mut Rng) -> Vec<Case> {
    (0..TRIALS)
        .map(|_| {
            if teleop {
                // A step of 5 mm and 2° about random axes, mapped to joints through the Jacobian's pseudo-inverse
                // and taken as the pose of those joints: reachable by construction (a naive 5 mm step from a
                // stretched elbow can leave the workspace, and then every solver fails it).
                let seed = rng.config(model, 0.6);
                let (_, jac) = model.fk_jacobian(&seed).expect("jacobian");
                let (v, w) = (rng.unit() * 0.005, rng.unit() * 2f64.to_radians());
                let twist = dexmouse_kinematics::nalgebra::DVector::from_column_slice(&[v.x, v.y, v.z, w.x, w.y, w.z]);
                let dq = jac.to_matrix().pseudo_inverse(1e-9).expect("pseudo-inverse") * twist;
                let goal: Vec<f64> =
                    model.joints.iter().zip(seed.iter().zip(dq.iter())).map(|(j, (a, b))| j.clamp(a + b)).collect();
                Case { target: model.fk(&goal).expect("fk"), seed }
            } else {
                let goal = rng.config(model, 1.0);
                Case { target: model.fk(&goal).expect("fk"), seed: rng.config(model, 1.0) }
            }
        })
        .collect()
}

fn ours(model: &ArmModel, cases: &[Case]) -> Outcome {
    let mut ik = IkSolver::new(model.clone(), IkConfig::default());
    let mut out = Outcome::default();
    let mut q = vec![0.0; model.dof()];
    for c in cases {
        let t = Instant::now();
        let r = ik.solve(&c.target, &c.seed, &mut q);
        let us = t.elapsed().as_secs_f64() * 1e6;
        let it = match &r {
            Ok(rep) => f64::from(rep.iterations),
            Err(dexmouse_kinematics::IkError::Failed(f)) => f64::from(f.iterations),
            Err(_) => 0.0,
        };
        out.record(model, c, us, r.is_ok().then_some(&q[..]), it);
    }
    out
}

fn k_crate(model: &ArmModel, urdf: &std::path::Path, cases: &[Case]) -> Outcome {
    let chain = k::Chain::<f64>::from_urdf_file(urdf).expect("k loads the URDF");
    let end = chain.find("end_effector").expect("the end effector joint");
    let arm = k::SerialChain::from_end(end);
    let solver = k::JacobianIkSolver::new(POS_TOL_M, ROT_TOL_RAD, 1.0, 100);
    let mut out = Outcome::default();
    for c in cases {
        arm.set_joint_positions_clamped(&c.seed);
        arm.update_transforms();
        let tr = c.target.translation.vector;
        let r = c.target.rotation;
        let target = k::Isometry3::from_parts(
            k::Translation3::new(tr.x, tr.y, tr.z),
            k::UnitQuaternion::from_quaternion(k::nalgebra::Quaternion::new(r.w, r.i, r.j, r.k)),
        );
        let t = Instant::now();
        let res = solver.solve(&arm, &target);
        let us = t.elapsed().as_secs_f64() * 1e6;
        let q = arm.joint_positions();
        out.record(model, c, us, res.is_ok().then_some(&q[..]), f64::NAN);
    }
    out
}

fn pinocchio(
    model: &ArmModel,
    urdf: &std::path::Path,
    cases: &[Case],
    dir: &std::path::Path,
) -> Vec<(String, Outcome)> {
    let python = std::env::var("DEXMOUSE_PYTHON").unwrap_or_else(|_| {
        let venv = concat!(env!("CARGO_MANIFEST_DIR"), "/target/pyenv/bin/python");
        if std::path::Path::new(venv).exists() { venv.to_owned() } else { "python3".to_owned() }
    });
    let variants = [
        ("Pinocchio CLIK (doc: DT 0.1, damp 1e-12)", 0.1, 1e-12),
        ("Pinocchio CLIK as Gauss-Newton (DT 1, damp 1e-6)", 1.0, 1e-6),
    ];
    let body = serde_json::json!({
        "urdf": urdf,
        "tip": model.tip_link,
        "cases": cases.iter().map(|c| {
            let r = c.target.rotation.to_rotation_matrix();
            serde_json::json!({
                "seed": c.seed,
                "p": [c.target.translation.x, c.target.translation.y, c.target.translation.z],
                "R": (0..9).map(|i| r[(i / 3, i % 3)]).collect::<Vec<_>>(),
            })
        }).collect::<Vec<_>>(),
        "variants": variants.iter().map(|(n, dt, damp)| serde_json::json!({"name": n, "dt": dt, "damp": damp})).collect::<Vec<_>>(),
    });
    let (req, resp) = (dir.join("request.json"), dir.join("response.json"));
    std::fs::write(&req, body.to_string()).expect("write request");
    let status = std::process::Command::new(&python)
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/benches/ik_pinocchio.py"))
        .args([&req, &resp])
        .status();
    if !status.is_ok_and(|s| s.success()) {
        eprintln!("Pinocchio did not run ({python}); install it with ./scripts/test.sh");
        return Vec::new();
    }
    let theirs: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&resp).expect("read")).expect("json");
    variants
        .iter()
        .map(|(name, ..)| {
            let mut out = Outcome::default();
            for (c, r) in cases.iter().zip(theirs[*name].as_array().expect("results")) {
                let q: Option<Vec<f64>> =
                    r["q"].as_array().map(|a| a.iter().map(|v| v.as_f64().expect("f64")).collect());
                out.record(model, c, r["us"].as_f64().expect("us"), q.as_deref(), r["it"].as_f64().unwrap_or(f64::NAN));
            }
            (name.to_string(), out)
        })
        .collect()
}

fn main() {
    let model = ArmModel::builtin("gen3").expect("gen3");
    let dir = std::env::temp_dir().join(format!("dexmouse-ik-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let urdf = dir.join("gen3.urdf");
    std::fs::write(&urdf, GEN3_URDF).expect("write urdf");
    let mut rng = Rng::new(0xD5EE_D00D);
    println!(
        "IK on the Kinova Gen3 7-DoF, {TRIALS} targets per workload; success = within {} mm and {} mrad, inside the limits",
        POS_TOL_M * 1e3,
        ROT_TOL_RAD * 1e3
    );
    for (label, teleop) in [
        ("(a) teleoperation steps, 5 mm + 2 deg, seeded with the current joints", true),
        ("(b) random reachable targets from random seeds", false),
    ] {
        let cases = cases(&model, teleop, &mut rng);
        let mut rows = vec![("dexmouse-kinematics (DLS, limits, restarts)".to_owned(), ours(&model, &cases))];
        rows.push((
            "k 0.32 JacobianIkSolver (1e-4 m, 1e-3 rad, x1.0, 100 tries)".to_owned(),
            k_crate(&model, &urdf, &cases),
        ));
        rows.extend(pinocchio(&model, &urdf, &cases, &dir));
        println!("\n{label}");
        println!("| solver | median µs | p99 µs | success | success ≤ 1 ms | median iterations |");
        println!("|---|---:|---:|---:|---:|---:|");
        for (name, o) in &rows {
            let n = o.times_us.len() as f64;
            let iters = if o.iterations.iter().all(|v| v.is_nan()) {
                "—".to_owned()
            } else {
                format!("{:.0}", pct(&o.iterations, 0.5))
            };
            println!(
                "| {name} | {:.1} | {:.1} | {:.2} % | {:.2} % | {iters} |",
                pct(&o.times_us, 0.5),
                pct(&o.times_us, 0.99),
                100.0 * o.ok as f64 / n,
                100.0 * o.ok_within_1ms as f64 / n,
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
