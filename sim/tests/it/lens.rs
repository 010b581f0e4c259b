use hvs_control::robot::Camera;
use hvs_control::vision::{DetectorConfig, MarkerModel, PoseSettings, detect, solve_planar_pose};
use hvs_sim::{Scenario, SimCamera, SimWorld};

/// The ZED-like lens of the distortion tests (plumb-bob k1, k2, p1, p2, k3).
pub const ZED_LIKE: [f64; 5] = [-0.17, 0.025, 3e-4, -2e-4, 0.0];

/// The pose error (m, rad) of the marker seen from a scenario's start and grasp views, through
/// the camera, detector, undistortion and planar pose.
fn pose_errors(distortion: [f64; 5]) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    for grasp_view in [false, true] {
        let mut s = Scenario::default();
        s.noise.image_std = 0.0;
        s.camera.distortion = distortion;
        if grasp_view {
            s.robot.base = s.goal.base;
            s.robot.joints = s.goal.joints;
        }
        s.validate().unwrap();
        let world = SimWorld::new(&s).unwrap();
        let mut camera = SimCamera::new(&world).unwrap();
        camera.capture(&world).unwrap();
        let frame = camera.latest_frame().unwrap().unwrap();
        let marker = MarkerModel::default();
        let found = detect(&frame.image, &marker, &DetectorConfig::default()).unwrap();
        let k = camera.intrinsics();
        let points = match camera.distortion() {
            Some(d) => found.points.map(|p| d.undistort_pixel(&k, &p).unwrap()),
            None => found.points,
        };
        let pose = solve_planar_pose(&marker.centres, &points, &k, None, &PoseSettings::default())
            .unwrap();
        let truth = world.true_world_from_camera().unwrap().inverse() * s.world_from_marker();
        out.push((
            (pose.camera_from_marker.translation.vector - truth.translation.vector).norm(),
            pose.camera_from_marker.rotation.angle_to(&truth.rotation),
        ));
    }
    out
}

/// A distorted view gives the pose of the undistorted one: the lens is rendered (a pinhole
/// canvas remapped through the plumb-bob model) and the loop's undistortion of the detected
/// points takes it out again.
#[test]
fn a_distorted_view_gives_the_pose_of_the_undistorted_one() {
    let plain = pose_errors([0.0; 5]);
    let distorted = pose_errors(ZED_LIKE);
    for (i, (p, d)) in plain.iter().zip(&distorted).enumerate() {
        let view = ["start (2.2 m)", "grasp (0.5 m)"][i];
        eprintln!(
            "{view}: pinhole {:.2} mm / {:.3}°, ZED-like lens {:.2} mm / {:.3}°",
            p.0 * 1e3,
            p.1.to_degrees(),
            d.0 * 1e3,
            d.1.to_degrees()
        );
        // The lens costs less than 1 mm and 0.05° of pose.
        assert!(d.0 < 1e-3, "{view}: {} m", d.0);
        assert!(d.1 < 0.05f64.to_radians(), "{view}: {} rad", d.1);
    }
}
