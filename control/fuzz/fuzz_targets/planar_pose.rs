//! The planar pose solver must never panic and never return a non-finite pose.
//! Run: cd control/fuzz && cargo fuzz run planar_pose
#![no_main]

use hvs_control::camera::Intrinsics;
use hvs_control::vision::{solve_planar_pose, MarkerModel, PoseSettings};
use libfuzzer_sys::fuzz_target;
use nalgebra::Vector2;

fuzz_target!(|data: &[u8]| {
    let mut v = data.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])));
    let mut px = [Vector2::zeros(); 4];
    for p in &mut px {
        let (Some(x), Some(y)) = (v.next(), v.next()) else { return };
        *p = Vector2::new(x, y);
    }
    let marker = MarkerModel::default();
    let k = Intrinsics::default();
    if let Ok(pose) = solve_planar_pose(&marker.centres, &px, &k, None, &PoseSettings::default()) {
        assert!(pose.camera_from_marker.translation.vector.iter().all(|x| x.is_finite()));
        assert!(pose.reprojection_rms_px.is_finite());
    }
});
