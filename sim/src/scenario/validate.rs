//! Checking a scenario's settings: every value in its range, and the rates consistent with each
//! other; errors name the file, the line and the key.

use hvs_control::camera::Intrinsics;

use super::Scenario;
use crate::error::Result;

/// Largest image side accepted (px); the renderer's adapter may allow less, which is checked when
/// the camera is made.
pub const MAX_IMAGE_SIDE_PX: u32 = 16384;
/// Physics rates accepted (Hz).
pub const MIN_PHYSICS_HZ: f64 = 10.0;
/// Physics rates accepted (Hz).
pub const MAX_PHYSICS_HZ: f64 = 20_000.0;
/// Highest camera rate accepted (Hz).
pub const MAX_CAMERA_HZ: f64 = 1000.0;

impl Scenario {
    /// Checks every setting (called by [`Scenario::from_toml`]; call it on a scenario changed in
    /// code).
    pub fn validate(&self) -> Result<()> {
        let fail = |table: &str, key: &str, why: String| Err(self.setting_error(table, key, why));
        let positive = |x: f64| x.is_finite() && x > 0.0;
        let finite = |xs: &[f64]| xs.iter().all(|x| x.is_finite());
        if !finite(&self.robot.base) {
            return fail("robot", "base", "must be finite".into());
        }
        if !finite(&self.robot.joints) {
            return fail("robot", "joints", "must be finite".into());
        }
        if !finite(&self.goal.base) {
            return fail("goal", "base", "must be finite".into());
        }
        if !finite(&self.goal.joints) {
            return fail("goal", "joints", "must be finite".into());
        }
        let [fx, fy, cx, cy] = self.camera.intrinsics;
        if Intrinsics::new(fx, fy, cx, cy, self.camera.size[0], self.camera.size[1]).is_err() {
            return fail(
                "camera",
                "intrinsics",
                format!(
                    "need fx, fy > 0 and finite cx, cy, got {:?}",
                    self.camera.intrinsics
                ),
            );
        }
        if self.camera.size.contains(&0) {
            return fail(
                "camera",
                "size",
                format!("must be positive, got {:?}", self.camera.size),
            );
        }
        let [w, h] = self.camera.size;
        if w.max(h) > MAX_IMAGE_SIDE_PX {
            return fail(
                "camera",
                "size",
                format!("at most {MAX_IMAGE_SIDE_PX} px a side, got {w}x{h}"),
            );
        }
        let physics_hz = self.physics.rate_hz;
        if !(positive(physics_hz) && (MIN_PHYSICS_HZ..=MAX_PHYSICS_HZ).contains(&physics_hz)) {
            return fail(
                "physics",
                "rate_hz",
                format!("must be {MIN_PHYSICS_HZ} to {MAX_PHYSICS_HZ} Hz, got {physics_hz}"),
            );
        }
        let period = self.servo.period;
        if !(positive(period) && (0.001..=1.0).contains(&period)) {
            return fail(
                "servo",
                "period",
                format!("must be 0.001 to 1 s, got {period}"),
            );
        }
        // Whole physics steps per control period: the loop runs on the physics clock.
        let steps = physics_hz * period;
        if (steps - steps.round()).abs() > 1e-6 * steps.max(1.0) || steps.round() < 1.0 {
            let (lo, hi) = (
                (steps.floor() / period).max(1.0 / period),
                steps.ceil() / period,
            );
            return fail(
                "physics",
                "rate_hz",
                format!(
                    "must be a whole multiple of the control rate {} Hz (`[servo] period` = {period} s): {physics_hz} Hz gives {steps:.3} steps per period; {lo} or {hi} Hz would do",
                    1.0 / period
                ),
            );
        }
        let camera_hz = self.camera.rate_hz;
        if !(positive(camera_hz) && camera_hz <= physics_hz.min(MAX_CAMERA_HZ)) {
            return fail(
                "camera",
                "rate_hz",
                format!(
                    "must be > 0 and at most the physics rate ({physics_hz} Hz) and {MAX_CAMERA_HZ} Hz, got {camera_hz}"
                ),
            );
        }
        let p = self.camera.drop_probability;
        if !(0.0..=1.0).contains(&p) {
            return fail(
                "camera",
                "drop_probability",
                format!("must be 0 to 1, got {p}"),
            );
        }
        if self.camera.latency_periods > 20 {
            return fail(
                "camera",
                "latency_periods",
                format!("must be at most 20, got {}", self.camera.latency_periods),
            );
        }
        if !(self.camera.brightness.is_finite() && self.camera.brightness.abs() <= 255.0) {
            return fail(
                "camera",
                "brightness",
                format!(
                    "must be -255 to 255 grey levels, got {}",
                    self.camera.brightness
                ),
            );
        }
        if !(self.camera.contrast.is_finite() && (0.0..=10.0).contains(&self.camera.contrast)) {
            return fail(
                "camera",
                "contrast",
                format!("must be 0 to 10, got {}", self.camera.contrast),
            );
        }
        let c = &self.controller;
        if !c
            .focal_scale
            .iter()
            .all(|&x| positive(x) && (0.5..=2.0).contains(&x))
        {
            return fail(
                "controller",
                "focal_scale",
                format!("must be 0.5 to 2, got {:?}", c.focal_scale),
            );
        }
        if !finite(&c.principal_offset_px) {
            return fail("controller", "principal_offset_px", "must be finite".into());
        }
        if !finite(&c.hand_eye_error) || c.hand_eye_error[3..].iter().any(|x| x.abs() > 0.5) {
            return fail(
                "controller",
                "hand_eye_error",
                format!(
                    "must be finite, rotations within 0.5 rad, got {:?}",
                    c.hand_eye_error
                ),
            );
        }
        if !finite(&self.marker.placement_error) {
            return fail("marker", "placement_error", "must be finite".into());
        }
        match hvs_control::distortion::Distortion::from_coefficients(&self.camera.distortion) {
            Err(e) => return fail("camera", "distortion", e.to_string()),
            Ok(d) if !d.is_zero() => {
                // The lens must be invertible over the whole image: check its border.
                let k = self.intrinsics();
                let (w, h) = (f64::from(k.width - 1), f64::from(k.height - 1));
                let border = (0..=100).flat_map(|i| {
                    let f = f64::from(i) / 100.0;
                    [(f * w, 0.0), (f * w, h), (0.0, f * h), (w, f * h)]
                });
                for (u, v) in border {
                    if d.undistort_pixel(&k, &nalgebra::Vector2::new(u, v))
                        .is_none()
                    {
                        return fail(
                            "camera",
                            "distortion",
                            format!(
                                "the lens model does not invert at pixel ({u:.0}, {v:.0}): too strong for this image"
                            ),
                        );
                    }
                }
            }
            Ok(_) => {}
        }
        if let Err((parameter, why)) = self.randomize.check() {
            return fail("randomize", parameter, why);
        }
        if let Some(t) = self.camera.fails_at_s
            && !(t.is_finite() && t >= 0.0)
        {
            return fail("camera", "fails_at_s", format!("must be >= 0 s, got {t}"));
        }
        if !(self.physics.gravity.is_finite() && self.physics.gravity >= 0.0) {
            return fail(
                "physics",
                "gravity",
                format!("must be >= 0, got {}", self.physics.gravity),
            );
        }
        for (key, n) in [
            ("substeps", self.physics.substeps),
            ("pgs_iterations", self.physics.pgs_iterations),
        ] {
            if !(1..=64).contains(&n) {
                return fail("physics", key, format!("must be 1 to 64, got {n}"));
            }
        }
        if !positive(self.physics.contact_frequency_hz) {
            return fail(
                "physics",
                "contact_frequency_hz",
                format!("must be > 0, got {}", self.physics.contact_frequency_hz),
            );
        }
        for (key, v) in [
            ("base_acceleration", self.physics.base_acceleration),
            (
                "base_angular_acceleration",
                self.physics.base_angular_acceleration,
            ),
        ] {
            if !positive(v) {
                return fail("physics", key, format!("must be > 0, got {v}"));
            }
        }
        for (key, v) in [
            ("encoder_std_rad", self.noise.encoder_std_rad),
            ("wheel_speed_std", self.noise.wheel_speed_std),
            ("image_std", self.noise.image_std),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return fail("noise", key, format!("must be >= 0, got {v}"));
            }
        }
        if self.noise.image_std > 40.0 {
            return fail(
                "noise",
                "image_std",
                format!(
                    "must be at most 40 grey levels, got {}",
                    self.noise.image_std
                ),
            );
        }
        if !finite(&self.marker.centre) || self.marker.centre[2] <= 0.0 {
            return fail(
                "marker",
                "centre",
                "must be finite, above the ground".into(),
            );
        }
        if !self.marker.yaw.is_finite() {
            return fail("marker", "yaw", "must be finite".into());
        }
        if !finite(&self.table.centre) {
            return fail("table", "centre", "must be finite".into());
        }
        if !self.table.size.iter().all(|&x| positive(x)) {
            return fail(
                "table",
                "size",
                format!("sizes must be > 0, got {:?}", self.table.size),
            );
        }
        if !finite(&self.bottle.position) {
            return fail("bottle", "position", "must be finite".into());
        }
        for (key, v) in [
            ("radius", self.bottle.radius),
            ("height", self.bottle.height),
            ("mass", self.bottle.mass),
        ] {
            if !positive(v) {
                return fail("bottle", key, format!("must be > 0, got {v}"));
            }
        }
        let servo = &self.servo;
        for (key, v) in [
            ("period", servo.period),
            ("hvs_gains", servo.hvs_gains[0]),
            ("hvs_gains", servo.hvs_gains[1]),
            ("ibvs_gain", servo.ibvs_gain),
            ("pbvs_gain", servo.pbvs_gain),
            ("max_base_speed", servo.max_base_speed),
            ("max_base_turn_rate", servo.max_base_turn_rate),
            ("timeout", servo.timeout),
        ] {
            if !positive(v) {
                return fail("servo", key, format!("must be > 0, got {v}"));
            }
        }
        if servo.timeout > 3600.0 {
            return fail(
                "servo",
                "timeout",
                format!("must be at most 3600 s, got {}", servo.timeout),
            );
        }
        if !(servo.coast.is_finite() && (0.0..=5.0).contains(&servo.coast)) {
            return fail(
                "servo",
                "coast",
                format!("must be 0 to 5 s, got {}", servo.coast),
            );
        }
        if !(servo.standoff.is_finite() && servo.standoff >= 0.0) {
            return fail(
                "servo",
                "standoff",
                format!("must be >= 0, got {}", servo.standoff),
            );
        }
        Ok(())
    }
}
