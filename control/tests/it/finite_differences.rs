//! Finite-difference checks of the analytic Jacobians (arm, global) at many configurations,
//! near-singular ones included, and of a chain that is not the UR5.

use hvs_control::Error;
use hvs_control::kinematics::{
    ArmJoints, BasePose, LinkNames, MobileManipulator, SerialChain, default_robot, parse_urdf,
};
use nalgebra::{Isometry3, Vector6};

/// Deterministic pseudo-random numbers in [-1, 1) (SplitMix64).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

/// The twist (world axes, at the origin) that takes `a` to `b` over `2h`, by central difference.
fn central_twist(minus: &Isometry3<f64>, plus: &Isometry3<f64>, h: f64) -> Vector6<f64> {
    let v = (plus.translation.vector - minus.translation.vector) / (2.0 * h);
    let w = (plus.rotation * minus.rotation.inverse()).scaled_axis() / (2.0 * h);
    Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
}

const H: f64 = 1e-6;
/// Central differences have O(h²) truncation and O(ε/h) rounding error: about 1e-9 here.
const TOL: f64 = 1e-7;

fn configurations() -> Vec<(String, ArmJoints)> {
    let mut rng = Rng(7);
    let mut out = Vec::new();
    for i in 0..150 {
        let q = ArmJoints::from_fn(|_, _| rng.next() * std::f64::consts::PI);
        out.push((format!("random {i}"), q));
    }
    for i in 0..20 {
        let mut q = ArmJoints::from_fn(|_, _| rng.next() * std::f64::consts::PI);
        q[2] = 1e-5 * rng.next(); // elbow stretched
        out.push((format!("elbow {i}"), q));
        let mut q = ArmJoints::from_fn(|_, _| rng.next() * std::f64::consts::PI);
        q[4] = 1e-5 * rng.next(); // wrist axes 4 and 6 aligned
        out.push((format!("wrist {i}"), q));
    }
    out
}

#[test]
fn arm_jacobian_matches_finite_differences() {
    let mm = MobileManipulator::from_urdf(&default_robot(), &LinkNames::default()).unwrap();
    let arm = mm.arm();
    for (name, q) in configurations() {
        let j = arm.jacobian(q.as_slice()).unwrap();
        for i in 0..6 {
            let (mut qp, mut qm) = (q, q);
            qp[i] += H;
            qm[i] -= H;
            let fd = central_twist(
                &arm.forward(qm.as_slice()).unwrap(),
                &arm.forward(qp.as_slice()).unwrap(),
                H,
            );
            let err = (j.column(i) - fd).amax();
            assert!(err < TOL, "{name}: column {i} off by {err:e}");
        }
    }
}

#[test]
fn global_jacobian_matches_finite_differences() {
    let mm = MobileManipulator::from_urdf(&default_robot(), &LinkNames::default()).unwrap();
    let mut rng = Rng(99);
    for (name, q) in configurations() {
        let base = BasePose::new(
            4.0 * rng.next(),
            4.0 * rng.next(),
            std::f64::consts::PI * rng.next(),
        );
        let k = mm.kinematics(&base, &q);
        let gripper = |b: &BasePose, q: &ArmJoints| mm.kinematics(b, q).world_from_gripper;
        for i in 0..8 {
            let fd = match i {
                0..=5 => {
                    let (mut qp, mut qm) = (q, q);
                    qp[i] += H;
                    qm[i] -= H;
                    central_twist(&gripper(&base, &qm), &gripper(&base, &qp), H)
                }
                // ω: the base turns about its own origin (Eq. 12).
                6 => {
                    let turn = |s: f64| BasePose::new(base.x, base.y, base.alpha + s);
                    central_twist(&gripper(&turn(-H), &q), &gripper(&turn(H), &q), H)
                }
                // v: the base moves along its heading (Eqs. 10-11).
                _ => {
                    let (s, c) = base.alpha.sin_cos();
                    let drive = |d: f64| BasePose::new(base.x + d * c, base.y + d * s, base.alpha);
                    central_twist(&gripper(&drive(-H), &q), &gripper(&drive(H), &q), H)
                }
            };
            let err = (k.global_jacobian.column(i) - fd).amax();
            assert!(err < TOL, "{name}: global column {i} off by {err:e}");
        }
    }
}

/// A made-up robot with a prismatic joint, fixed joints between movable ones, a rotated
/// axis and a continuous joint: the chain code is not UR5-specific.
const TOY: &str = r#"<robot name="toy">
  <link name="a"/><link name="b"/><link name="c"/><link name="d"/><link name="e"/><link name="tip"/>
  <joint name="j1" type="revolute"><parent link="a"/><child link="b"/>
    <origin xyz="0.1 0 0.2" rpy="0.3 0 0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="fixed1" type="fixed"><parent link="b"/><child link="c"/><origin xyz="0 0.3 0" rpy="0 0.5 0.2"/></joint>
  <joint name="slide" type="prismatic"><parent link="c"/><child link="d"/>
    <origin xyz="0.05 0 0" rpy="0 0 0"/><axis xyz="1 1 0"/><limit lower="0" upper="0.5" effort="1" velocity="1"/></joint>
  <joint name="spin" type="continuous"><parent link="d"/><child link="e"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 -1 0.3"/></joint>
  <joint name="tool" type="fixed"><parent link="e"/><child link="tip"/><origin xyz="0.2 0.1 0" rpy="0.1 0.2 0.3"/></joint>
</robot>"#;

#[test]
fn any_urdf_chain_matches_finite_differences() {
    let robot = parse_urdf(TOY, "toy").unwrap();
    let chain = SerialChain::from_urdf(&robot, "a", "tip").unwrap();
    assert_eq!(chain.dof(), 3);
    assert!(chain.joints()[2].limits.upper.is_infinite());
    let mut rng = Rng(3);
    for case in 0..50 {
        let q: Vec<f64> = (0..3).map(|_| rng.next()).collect();
        let j = chain.jacobian(&q).unwrap();
        for i in 0..3 {
            let (mut qp, mut qm) = (q.clone(), q.clone());
            qp[i] += H;
            qm[i] -= H;
            let fd = central_twist(
                &chain.forward(&qm).unwrap(),
                &chain.forward(&qp).unwrap(),
                H,
            );
            let err = (j.column(i) - fd).amax();
            assert!(err < TOL, "case {case}: column {i} off by {err:e}");
        }
    }
}

#[test]
fn bad_chains_are_clear_errors() {
    let robot = parse_urdf(TOY, "toy").unwrap();
    match SerialChain::from_urdf(&robot, "a", "nope") {
        Err(Error::LinkNotFound { link, .. }) => assert_eq!(link, "nope"),
        other => panic!("expected LinkNotFound, got {other:?}"),
    }
    assert!(matches!(
        SerialChain::from_urdf(&robot, "tip", "a"),
        Err(Error::NotAChain { .. })
    ));
    assert!(matches!(
        SerialChain::from_urdf(&robot, "a", "tip")
            .unwrap()
            .forward(&[0.0; 2]),
        Err(Error::LengthMismatch {
            expected: 3,
            actual: 2,
            ..
        })
    ));
    let floating = TOY.replace(r#"type="prismatic""#, r#"type="floating""#);
    let robot = parse_urdf(&floating, "toy").unwrap();
    assert!(matches!(
        SerialChain::from_urdf(&robot, "a", "tip"),
        Err(Error::UnsupportedJoint { .. })
    ));
    let zero_axis = TOY.replace(r#"<axis xyz="1 1 0"/>"#, r#"<axis xyz="0 0 0"/>"#);
    let robot = parse_urdf(&zero_axis, "toy").unwrap();
    assert!(matches!(
        SerialChain::from_urdf(&robot, "a", "tip"),
        Err(Error::InvalidAxis { .. })
    ));
    assert!(matches!(
        parse_urdf("<robot", "broken.urdf"),
        Err(Error::UrdfParse { .. })
    ));
    // The mobile manipulator needs a rigid mount and exactly six arm joints.
    let names = LinkNames {
        flange: "wrist_2_link".into(),
        ..LinkNames::default()
    };
    assert!(matches!(
        MobileManipulator::from_urdf(&default_robot(), &names),
        Err(Error::LengthMismatch {
            expected: 6,
            actual: 5,
            ..
        })
    ));
    let names = LinkNames {
        base: "left_wheel_link".into(),
        ..LinkNames::default()
    };
    assert!(MobileManipulator::from_urdf(&default_robot(), &names).is_err());
}
