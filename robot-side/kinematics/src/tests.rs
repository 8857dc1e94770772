use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use super::*;

/// The seeded generator (fastrand), with the joint-space sampling the tests share.
struct Rng(fastrand::Rng);
impl Rng {
    fn new(seed: u64) -> Self {
        Self(fastrand::Rng::with_seed(seed))
    }
    fn next(&mut self) -> f64 {
        self.0.f64()
    }
    fn config(&mut self, m: &ArmModel, fraction: f64) -> Vec<f64> {
        m.joints
            .iter()
            .map(|j| {
                let (lo, hi) = if j.is_limited() { (j.lower_rad, j.upper_rad) } else { (-3.0, 3.0) };
                let mid = 0.5 * (lo + hi);
                mid + fraction * (self.next() - 0.5) * (hi - lo)
            })
            .collect()
    }
}

fn gen3() -> ArmModel {
    ArmModel::builtin("gen3").unwrap()
}

#[test]
fn gen3_straight_up_matches_the_urdf_sum() {
    let m = gen3();
    assert_eq!(m.dof(), 7);
    let p = m.fk(&[0.0; 7]).unwrap();
    // 0.15643 + 0.12838 + 0.21038 + 0.21038 + 0.20843 + 0.10593 + 0.10593 + 0.061525
    assert!((p.translation.z - 1.18738).abs() < 1e-5, "{}", p.translation.z);
    assert!((p.translation.y + 0.02486).abs() < 1e-5, "{}", p.translation.y);
    assert!(p.translation.x.abs() < 1e-12);
    assert_eq!(m.joints[1].upper_rad, 2.24);
    assert_eq!(m.joints[0].kind, JointKind::Continuous);
    assert_eq!(m.joints[6].max_acceleration_rad_s2, 8.6);
}

#[test]
fn fr5_is_six_revolute_joints() {
    let m = ArmModel::builtin("fr5").unwrap();
    assert_eq!(m.dof(), 6);
    assert!(m.joints.iter().all(|j| j.is_limited()));
    assert_eq!(m.joints[1].lower_rad, -4.6251);
    assert_eq!(m.tip_link, "wrist3_link");
}

#[test]
fn the_jacobian_is_the_derivative_of_the_pose() {
    let mut rng = Rng::new(7);
    for name in ["gen3", "fr5"] {
        let m = ArmModel::builtin(name).unwrap();
        for _ in 0..50 {
            let q = rng.config(&m, 0.9);
            let (pose, jac) = m.fk_jacobian(&q).unwrap();
            for i in 0..m.dof() {
                let h = 1e-6;
                let mut qp = q.clone();
                qp[i] += h;
                let mut qm = q.clone();
                qm[i] -= h;
                let (pp, pm) = (m.fk(&qp).unwrap(), m.fk(&qm).unwrap());
                let v = (pp.translation.vector - pm.translation.vector) / (2.0 * h);
                let w = (pp.rotation * pm.rotation.inverse()).scaled_axis() / (2.0 * h);
                let col = jac.column(i);
                assert!((col.fixed_rows::<3>(0) - v).norm() < 1e-7, "{name} joint {i}");
                assert!((col.fixed_rows::<3>(3) - w).norm() < 1e-7, "{name} joint {i}");
            }
            assert!(pose.rotation.coords.norm() - 1.0 < 1e-12);
        }
    }
}

#[test]
fn rotation_log_is_accurate_near_zero_and_near_pi() {
    for angle in [0.0, 1e-12, 1e-8, 1e-3, 1.0, 3.0, std::f64::consts::PI - 1e-9, std::f64::consts::PI] {
        for axis in [Vector3::x(), Vector3::new(1.0, -2.0, 0.5).normalize(), -Vector3::z()] {
            let r = UnitQuaternion::from_scaled_axis(axis * angle).to_rotation_matrix();
            let v = rotation_log(r.matrix());
            let back = UnitQuaternion::from_scaled_axis(v);
            assert!(back.angle_to(&UnitQuaternion::from_rotation_matrix(&r)) < 1e-9, "{angle} {axis:?}");
            assert!((v.norm() - angle).abs() < 1e-9, "{angle}: {}", v.norm());
        }
    }
}

#[test]
fn urdf_errors_name_the_problem() {
    let cases = [
        ("<robot", "not valid XML"),
        ("<model/>", "not <robot>"),
        (
            r#"<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="prismatic"><parent link="a"/><child link="b"/><limit lower="0" upper="1" velocity="1"/></joint></robot>"#,
            "prismatic",
        ),
        (
            r#"<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="revolute"><parent link="a"/><child link="b"/></joint></robot>"#,
            "needs <limit",
        ),
        (
            r#"<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0 x 0"/><limit lower="0" upper="1" velocity="1"/></joint></robot>"#,
            "not a number",
        ),
        (
            r#"<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="fixed"><parent link="a"/><child link="b"/></joint></robot>"#,
            "no movable joint",
        ),
        (
            r#"<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="revolute"><parent link="a"/><child link="b"/><limit lower="0" upper="1" velocity="inf"/></joint></robot>"#,
            "finite <limit velocity",
        ),
        (
            r#"<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="revolute"><parent link="a"/><child link="b"/><limit lower="-inf" upper="1" velocity="1"/></joint></robot>"#,
            "finite limits",
        ),
    ];
    for (text, want) in cases {
        let e = ArmModel::from_urdf(text, None, None).unwrap_err().to_string();
        assert!(e.contains(want), "{e:?} should mention {want:?}");
    }
    assert!(matches!(ArmModel::load("ur10"), Err(KinematicsError::UnknownArm(..))));
    let m = gen3();
    assert!(matches!(m.fk(&[0.0; 6]), Err(KinematicsError::JointCount { expected: 7, got: 6 })));
    assert!(matches!(m.fk(&[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0]), Err(KinematicsError::NonFinite(_))));
}

#[test]
fn fixed_joints_fold_into_the_chain() {
    // The Gen3 with an extra fixed joint in the middle and a tool: the same poses, shifted by the tool.
    let urdf = GEN3_URDF
        .replace(
            r#"<joint name="joint_4" type="revolute">
    <parent link="half_arm_2_link"/>"#,
            r#"<joint name="spacer" type="fixed">
    <parent link="half_arm_2_link"/>
    <child link="spacer_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <joint name="joint_4" type="revolute">
    <parent link="spacer_link"/>"#,
        )
        .replace("<link name=\"forearm_link\"/>", "<link name=\"forearm_link\"/><link name=\"spacer_link\"/><link name=\"tool\"/>")
        .replace(
            "</robot>",
            r#"<joint name="tool_joint" type="fixed"><parent link="end_effector_link"/><child link="tool"/><origin xyz="0 0 0.1"/></joint></robot>"#,
        );
    let with_tool = ArmModel::from_urdf(&urdf, None, None).unwrap();
    assert_eq!(with_tool.tip_link, "tool");
    assert_eq!(with_tool.dof(), 7);
    let m = gen3();
    let mut rng = Rng::new(3);
    for _ in 0..20 {
        let q = rng.config(&m, 0.8);
        let expected = m.fk(&q).unwrap() * Translation3::new(0.0, 0.0, 0.1);
        let got = with_tool.fk(&q).unwrap();
        assert!((expected.translation.vector - got.translation.vector).norm() < 1e-12);
    }
}

fn solver(name: &str) -> IkSolver {
    IkSolver::new(ArmModel::builtin(name).unwrap(), IkConfig::default())
}

fn check_solution(ik: &IkSolver, target: &Isometry3<f64>, q: &[f64]) {
    let m = ik.model();
    for (j, q) in m.joints.iter().zip(q) {
        assert!(j.contains(*q), "joint {} at {q} is outside its limits", j.name);
    }
    let (d, a) = pose_error(&m.fk(q).unwrap(), target);
    assert!(
        d <= ik.config().position_tolerance_m * 1.000001 && a <= ik.config().orientation_tolerance_rad * 1.000001,
        "{d} {a}"
    );
}

#[test]
fn ik_reaches_random_reachable_targets_from_random_seeds() {
    for name in ["gen3", "fr5"] {
        let mut ik = solver(name);
        let mut rng = Rng::new(11);
        let trials = 300;
        let mut ok = 0;
        for _ in 0..trials {
            let goal = rng.config(ik.model(), 0.9);
            let target = ik.model().fk(&goal).unwrap();
            let seed = rng.config(ik.model(), 0.9);
            let mut q = vec![0.0; ik.model().dof()];
            if ik.solve(&target, &seed, &mut q).is_ok() {
                check_solution(&ik, &target, &q);
                ok += 1;
            }
        }
        assert!(ok as f64 >= 0.99 * trials as f64, "{name}: {ok}/{trials}");
    }
}

#[test]
fn ik_of_a_small_step_stays_near_the_seed() {
    let mut ik = solver("gen3");
    let mut rng = Rng::new(5);
    let mut jumps = Vec::new();
    for _ in 0..200 {
        let mut seed = rng.config(ik.model(), 0.6);
        // Away from the stretched elbow, where a step outward is out of reach (the singular cases have their
        // own test).
        if seed[3].abs() < 0.3 {
            seed[3] = 0.3f64.copysign(seed[3]);
        }
        let here = ik.model().fk(&seed).unwrap();
        let step = Isometry3::from_parts(
            Translation3::new(0.003 * (rng.next() - 0.5), 0.003 * (rng.next() - 0.5), 0.003 * (rng.next() - 0.5)),
            UnitQuaternion::from_scaled_axis(Vector3::new(rng.next() - 0.5, rng.next() - 0.5, rng.next() - 0.5) * 0.03),
        );
        let target = step * here;
        let mut q = seed.clone();
        let report = ik.solve(&target, &seed, &mut q).unwrap();
        check_solution(&ik, &target, &q);
        assert_eq!(report.restarts, 0, "{seed:?} {report:?}");
        assert!(report.iterations <= 10, "{report:?}");
        let jump = q.iter().zip(&seed).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        jumps.push(jump);
    }
    // Near the wrist singularity a small rotation takes a larger joint motion; typically it is a few degrees.
    jumps.sort_by(f64::total_cmp);
    assert!(jumps[jumps.len() / 2] < 0.05, "median {}", jumps[jumps.len() / 2]);
    assert!(jumps[jumps.len() - 1] < 0.5, "max {}", jumps[jumps.len() - 1]);
}

#[test]
fn ik_respects_joint_limits_for_targets_at_the_limits() {
    let mut ik = solver("gen3");
    let mut rng = Rng::new(9);
    for _ in 0..100 {
        let mut goal = rng.config(ik.model(), 0.8);
        // Elbow and wrist exactly at their limits.
        goal[3] = 2.57;
        goal[5] = -2.09;
        let target = ik.model().fk(&goal).unwrap();
        let seed = rng.config(ik.model(), 0.8);
        let mut q = vec![0.0; 7];
        ik.solve(&target, &seed, &mut q).unwrap();
        check_solution(&ik, &target, &q);
    }
}

#[test]
fn ik_works_at_and_near_singular_configurations() {
    let mut ik = solver("gen3");
    // Straight up: joints 1, 3, 5 and 7 share one axis. Reach the singular pose itself, and move from it.
    let straight = [0.0; 7];
    let target = ik.model().fk(&straight).unwrap();
    let mut q = vec![0.0; 7];
    ik.solve(&target, &[0.1, 0.2, -0.1, 0.3, 0.1, -0.2, 0.0], &mut q).unwrap();
    check_solution(&ik, &target, &q);
    let down = Isometry3::from_parts(Translation3::new(0.0, 0.0, -0.02), UnitQuaternion::identity()) * target;
    ik.solve(&down, &straight, &mut q).unwrap();
    check_solution(&ik, &down, &q);
    // Wrist singular (joint 6 at 0): a rotation about the aligned axes.
    let wrist = [0.3, 0.8, 0.0, 1.2, 0.0, 0.0, 0.0];
    let here = ik.model().fk(&wrist).unwrap();
    let turned =
        Isometry3::from_parts(Translation3::identity(), UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.03, 0.0)))
            * here;
    ik.solve(&turned, &wrist, &mut q).unwrap();
    check_solution(&ik, &turned, &q);
}

#[test]
fn ik_reports_failure_for_unreachable_targets_and_leaves_the_output() {
    let mut ik = solver("gen3");
    let far = Isometry3::translation(2.0, 0.0, 0.5);
    let mut q = vec![0.25; 7];
    let e = ik.solve(&far, &[0.0; 7], &mut q).unwrap_err();
    match e {
        IkError::Failed(f) => {
            assert_eq!(f.reason, IkFailureReason::NotConverged);
            assert!(f.position_error_m > 0.5);
            assert_eq!(f.iterations, ik.config().max_total_iterations);
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(q, vec![0.25; 7]);
    let bad = Isometry3::translation(f64::NAN, 0.0, 0.0);
    assert!(matches!(ik.solve(&bad, &[0.0; 7], &mut q), Err(IkError::Input(_))));
}

#[test]
fn ik_refuses_solutions_that_jump_from_the_seed() {
    let mut ik = solver("gen3");
    ik.config_mut().max_joint_jump_rad = Some(0.2);
    let seed = [0.0, 0.5, 0.0, 1.5, 0.0, 1.0, 0.0];
    let goal = [1.5, -0.5, 0.5, -1.0, 0.5, -1.0, 0.5];
    let target = ik.model().fk(&goal).unwrap();
    let mut q = vec![0.0; 7];
    let e = ik.solve(&target, &seed, &mut q).unwrap_err();
    assert!(matches!(
        e,
        IkError::Failed(IkFailure { reason: IkFailureReason::TooFarFromSeed | IkFailureReason::NotConverged, .. })
    ));
}

#[test]
fn the_posture_term_moves_only_the_null_space() {
    let mut ik = solver("gen3");
    let seed = [0.4, 0.6, -0.3, 1.4, 0.2, 0.9, -0.1];
    let target = ik.model().fk(&seed).unwrap();
    let step = Isometry3::translation(0.01, 0.0, 0.0) * target;
    let mut with = vec![0.0; 7];
    ik.solve(&step, &seed, &mut with).unwrap();
    check_solution(&ik, &step, &with);
    ik.config_mut().posture_gain = 0.0;
    let mut without = vec![0.0; 7];
    ik.solve(&step, &seed, &mut without).unwrap();
    check_solution(&ik, &step, &without);
    // Pulled toward the posture (mid-range, 0 for continuous joints): closer to it than without the term.
    let dist = |q: &[f64]| q.iter().map(|v| v * v).sum::<f64>();
    assert!(dist(&with) <= dist(&without) + 1e-9);
}
