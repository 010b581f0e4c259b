//! One full control-law evaluation, as the servo loop does it each period: forward kinematics
//! and the 6x8 global Jacobian, L_i of four points and its pseudo-inverse, L_p, H, the HVS law
//! (Eq. 33), the joint command through J⁺ (Eq. 34), saturation, and one Kalman predict + correct.
#![allow(missing_docs, clippy::unwrap_used)]

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use hvs_control::camera::Intrinsics;
use hvs_control::ibvs::ImagePoints;
use hvs_control::kalman::{KalmanSettings, PoseKalmanFilter};
use hvs_control::kinematics::{ArmJoints, BasePose, LinkNames, MobileManipulator, default_robot};
use hvs_control::law::{ServoInputs, ServoLaw, joint_command};
use hvs_control::pinv::PseudoInverseMethod;
use hvs_control::saturation::{VelocityLimits, saturate};
use nalgebra::{Isometry3, Point3};

const SQUARE: [[f64; 2]; 4] = [[-0.1, 0.1], [0.1, 0.1], [0.1, -0.1], [-0.1, -0.1]];

fn view(
    world_from_camera: &Isometry3<f64>,
    world_from_marker: &Isometry3<f64>,
    k: &Intrinsics,
) -> ImagePoints {
    let camera_from_marker = world_from_camera.inverse() * world_from_marker;
    let p: [Point3<f64>; 4] = SQUARE.map(|[x, y]| camera_from_marker * Point3::new(x, y, 0.0));
    ImagePoints {
        pixels: p.map(|p| k.project(&p)),
        depths: p.map(|p| p.z),
    }
}

fn bench(c: &mut Criterion) {
    let mm = MobileManipulator::from_urdf(&default_robot(), &LinkNames::default()).unwrap();
    let k = Intrinsics::default();
    let world_from_marker = Isometry3::from_parts(
        nalgebra::Translation3::new(0.0, 0.0, 1.1),
        nalgebra::UnitQuaternion::from_axis_angle(
            &nalgebra::Vector3::x_axis(),
            std::f64::consts::FRAC_PI_2,
        ),
    );
    let q_goal = ArmJoints::from(hvs_assets::PAPER_GOAL_JOINTS);
    let goal = mm.kinematics(
        &BasePose::new(0.0, -1.15, std::f64::consts::FRAC_PI_2),
        &q_goal,
    );
    let desired = view(&goal.world_from_camera, &world_from_marker, &k);
    let base = BasePose::new(0.25, -1.6, 1.4);
    let q = q_goal + ArmJoints::repeat(0.05);
    let mut kf =
        PoseKalmanFilter::new(&goal.world_from_gripper, &KalmanSettings::default()).unwrap();
    let limits = VelocityLimits::from_arm(mm.arm(), 1.0, 1.5).unwrap();
    let law = ServoLaw::paper_hybrid();
    let camera_from_gripper = mm.camera_from_gripper();
    let measured = mm.kinematics(&base, &q).world_from_gripper;
    let current = view(
        &mm.kinematics(&base, &q).world_from_camera,
        &world_from_marker,
        &k,
    );

    c.bench_function("hvs_control_law_full", |b| {
        b.iter(|| {
            let kin = mm.kinematics(black_box(&base), black_box(&q));
            kf.correct(black_box(&measured));
            let estimate = kf.pose();
            let out = law.gripper_twist(&ServoInputs {
                world_from_gripper: &estimate,
                world_from_goal: &goal.world_from_gripper,
                world_from_camera: &kin.world_from_camera,
                camera_from_gripper: &camera_from_gripper,
                current: black_box(&current),
                desired: &desired,
                intrinsics: &k,
            });
            let (cmd, sigma) = joint_command(
                &kin.global_jacobian,
                &out.gripper_twist,
                PseudoInverseMethod::default(),
            );
            let (cmd, _) = saturate(&cmd, &limits).unwrap();
            kf.predict(&(kin.global_jacobian * cmd), 0.1);
            black_box((cmd, sigma))
        });
    });
    c.bench_function("kinematics_fk_and_global_jacobian", |b| {
        b.iter(|| black_box(mm.kinematics(black_box(&base), black_box(&q))));
    });
    let kin = mm.kinematics(&base, &q);
    c.bench_function("pseudo_inverse_6x8_svd", |b| {
        b.iter(|| {
            black_box(hvs_control::pinv::pseudo_inverse(
                black_box(&kin.global_jacobian),
                PseudoInverseMethod::default(),
            ))
        });
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
