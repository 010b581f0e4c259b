//! The simulated eye-in-hand camera: renders the world when a frame is due and hands the newest
//! frame to whoever asks, as a real camera driver does.

use hvs_control::camera::Intrinsics;
use hvs_control::robot::{Camera, Frame};

use crate::noise::ImageNoise;
use hvs_control::distortion::Distortion;

use crate::render::{
    FrameInputs, Lens, MARKER_LEVELS, Readback, RenderError, Renderer, SceneGeometry, Vertex,
};
use crate::world::SimWorld;

/// What one frame is drawn from ([`SimCamera::snapshot`]).
#[derive(Debug, Clone)]
pub struct FrameSnapshot {
    vertices: Vec<Vertex>,
    board: std::ops::Range<u32>,
    world_from_camera: nalgebra::Isometry3<f64>,
    corners: Option<[[f64; 2]; 16]>,
    stamp_secs: f64,
}

/// hvs-control's [`Camera`] for the simulator. It renders with the scenario's true intrinsics
/// and reports the controller's (`[controller]`, a calibration error when they differ); frames
/// reach the loop `[camera] latency_periods` after their exposure.
pub struct SimCamera {
    renderer: Renderer,
    geometry: SceneGeometry,
    scratch: Vec<Vertex>,
    /// What the renderer draws with (the pinhole canvas of a distorting lens), and what the loop
    /// is told.
    true_intrinsics: Intrinsics,
    intrinsics: Intrinsics,
    /// The lens, when the scenario's camera distorts.
    lens: Option<Lens>,
    distortion: Option<Distortion>,
    /// Frames exposed but not yet delivered, oldest first, with their delivery times.
    in_flight: std::collections::VecDeque<(f64, Frame)>,
    latency_secs: f64,
    /// The newest delivered frame, until the loop takes it.
    pending: Option<Frame>,
    /// The exposure time of the newest delivered frame.
    delivered_stamp: Option<f64>,
    /// The index of the next frame due (frame k at k / rate_hz).
    next_frame: u64,
    /// Decides which frames are lost on the way (`[camera] drop_probability`).
    drops: crate::noise::Noise,
    sequence: u64,
    /// Brightness and contrast as a table of the 256 grey levels (`None`: identity).
    levels: Option<[u8; 256]>,
    keep_colour: bool,
    noise: Option<ImageNoise>,
}

/// The grey level each level becomes with `brightness` added and `contrast` about mid-grey,
/// rounded and clamped; `None` when that changes nothing.
fn levels(brightness: f64, contrast: f64) -> Option<[u8; 256]> {
    let table: [u8; 256] = std::array::from_fn(|p| {
        (128.0 + contrast * (p as f64 - 128.0) + brightness)
            .round()
            .clamp(0.0, 255.0) as u8
    });
    (table.iter().enumerate().any(|(p, &q)| usize::from(q) != p)).then_some(table)
}

impl std::fmt::Debug for SimCamera {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimCamera")
            .field("renderer", &self.renderer)
            .field("sequence", &self.sequence)
            .finish()
    }
}

impl SimCamera {
    /// A camera for `world` with its scenario's intrinsics (an image larger than the adapter can
    /// draw is an error naming the scenario's `[camera] size`).
    pub fn new(world: &SimWorld) -> crate::Result<Self> {
        Self::with_renderer(world, None)
    }

    /// A camera for `world` drawing with `renderer` when it has the scenario's image size (a
    /// batch worker keeps one renderer for all its episodes), else with a new one.
    pub fn with_renderer(world: &SimWorld, renderer: Option<Renderer>) -> crate::Result<Self> {
        let scenario = world.scenario();
        let distortion = scenario.distortion();
        let lens = match &distortion {
            Some(d) => Some(Lens::new(&scenario.intrinsics(), d).ok_or_else(|| {
                scenario.setting_error(
                    "camera",
                    "distortion",
                    "the lens model does not invert over the image",
                )
            })?),
            None => None,
        };
        let canvas = lens.as_ref().map_or(scenario.intrinsics(), |l| l.canvas);
        let renderer = match renderer {
            Some(r) if r.size() == (canvas.width, canvas.height) => r,
            _ => scenario.renderer_of_size(canvas.width, canvas.height)?,
        };
        Ok(Self {
            renderer,
            geometry: SceneGeometry::new(world),
            scratch: Vec::new(),
            true_intrinsics: canvas,
            intrinsics: scenario.controller_intrinsics(),
            lens,
            distortion,
            in_flight: std::collections::VecDeque::new(),
            latency_secs: f64::from(scenario.camera.latency_periods) * scenario.servo.period,
            pending: None,
            delivered_stamp: None,
            next_frame: 0,
            drops: crate::noise::Noise::new(scenario.noise.seed ^ 0x0d50_f2a3_e7c1_9b64),
            sequence: 0,
            levels: levels(scenario.camera.brightness, scenario.camera.contrast),
            keep_colour: false,
            noise: {
                let n = &world.scenario().noise;
                (n.image_std > 0.0).then(|| ImageNoise::new(n.image_std, n.seed))
            },
        })
    }

    /// Also keep each frame in colour, in [`Frame::colour`] (default: off, the loop reads grey
    /// frames only, and reading back colour costs time).
    pub fn keep_colour(&mut self, keep: bool) {
        self.keep_colour = keep;
    }

    /// Exposes a frame of `world` now, with the scenario's brightness, contrast and sensor noise
    /// on the grey levels; it is delivered after the latency ([`SimCamera::deliver`]), and the
    /// next [`Camera::latest_frame`] after that returns it.
    pub fn capture(&mut self, world: &SimWorld) -> Result<(), RenderError> {
        let snapshot = self.snapshot(world)?;
        self.capture_snapshot(snapshot)
    }

    /// What a frame of `world` now is drawn from: the scene's triangles where the bodies are,
    /// the camera's pose, the marker's corners (cheap), so that the drawing
    /// ([`SimCamera::capture_snapshot`]) can be done without the world: an emulator draws
    /// outside its world's lock, so that its controller is not held up by the renderer.
    pub fn snapshot(&mut self, world: &SimWorld) -> Result<FrameSnapshot, RenderError> {
        let world_from_camera = world.camera_for_render()?;
        let mut vertices = std::mem::take(&mut self.scratch);
        let board = self.geometry.vertices(world, &mut vertices);
        let corners = self.geometry.marker_corners(
            &world.scenario().true_world_from_marker(),
            &world_from_camera,
            &self.true_intrinsics,
        );
        Ok(FrameSnapshot {
            vertices,
            board,
            world_from_camera,
            corners,
            stamp_secs: world.time_secs(),
        })
    }

    /// Draws a frame from `snapshot` and exposes it at the snapshot's time, as
    /// [`SimCamera::capture`] does.
    pub fn capture_snapshot(&mut self, snapshot: FrameSnapshot) -> Result<(), RenderError> {
        let readback = if self.keep_colour {
            Readback::GreyAndColour
        } else {
            Readback::Grey
        };
        let inputs = FrameInputs {
            vertices: &snapshot.vertices,
            board: snapshot.board.clone(),
            world_from_camera: snapshot.world_from_camera,
            intrinsics: self.true_intrinsics,
            marker_corners_px: snapshot.corners,
            marker_levels: MARKER_LEVELS,
        };
        let rendered = self.renderer.render_frame(&inputs, readback);
        self.scratch = snapshot.vertices;
        let mut frame = rendered?;
        if let Some(lens) = &self.lens {
            frame.grey = lens.remap_grey(&frame.grey);
            frame.colour = frame.colour.map(|c| lens.remap_rgb(&c));
        }
        if let Some(levels) = &self.levels {
            let adjust = |p: &mut u8| *p = levels[usize::from(*p)];
            frame.grey.iter_mut().for_each(adjust);
            if let Some(rgb) = frame.colour.as_mut() {
                rgb.iter_mut().for_each(adjust);
            }
        }
        if let Some(noise) = &mut self.noise {
            match frame.colour.as_mut() {
                // The same noise on the three channels of the saved frame, so that its grey is
                // what the loop saw.
                Some(rgb) => {
                    let clean = frame.grey.clone();
                    noise.apply(&mut frame.grey);
                    for ((px, &noisy), &clean) in
                        rgb.pixels_mut().zip(frame.grey.iter()).zip(clean.iter())
                    {
                        let n = i16::from(noisy) - i16::from(clean);
                        for c in &mut px.0 {
                            *c = (i16::from(*c) + n).clamp(0, 255) as u8;
                        }
                    }
                }
                None => noise.apply(&mut frame.grey),
            }
        }
        self.sequence += 1;
        let now = snapshot.stamp_secs;
        self.in_flight.push_back((
            now + self.latency_secs,
            Frame {
                stamp_secs: now,
                sequence: self.sequence,
                image: frame.grey,
                colour: frame.colour,
            },
        ));
        self.deliver(now);
        Ok(())
    }

    /// Delivers the frames whose latency has passed by `now` (the newest replaces any the loop
    /// has not taken).
    pub fn deliver(&mut self, now: f64) {
        while self
            .in_flight
            .front()
            .is_some_and(|(at, _)| *at <= now + 1e-9)
        {
            self.pending = self.in_flight.pop_front().map(|(_, f)| f);
            self.delivered_stamp = self.pending.as_ref().map(|f| f.stamp_secs);
        }
    }

    /// The exposure time (s) of the newest frame delivered so far, taken by the loop or not.
    pub fn newest_delivered_stamp(&self) -> Option<f64> {
        self.delivered_stamp
    }

    /// Exposes the frames due by the world's time now (frame k at k / `[camera] rate_hz`, to the
    /// nearest physics step), unless dropped (`drop_probability`) or after the camera failed
    /// (`fails_at_s`); returns how many were exposed.
    pub fn expose_due_frames(&mut self, world: &SimWorld) -> Result<usize, RenderError> {
        let due = self.due_snapshots(world)?;
        let exposed = due.len();
        for snapshot in due {
            self.capture_snapshot(snapshot)?;
        }
        Ok(exposed)
    }

    /// The snapshots of the frames due by the world's time now, as
    /// [`SimCamera::expose_due_frames`] would expose them; draw each with
    /// [`SimCamera::capture_snapshot`].
    pub fn due_snapshots(&mut self, world: &SimWorld) -> Result<Vec<FrameSnapshot>, RenderError> {
        let camera = &world.scenario().camera;
        let (rate, drop_p, fails_at) = (camera.rate_hz, camera.drop_probability, camera.fails_at_s);
        let t = world.time_secs();
        let half_step = 0.5 * world.step_secs();
        let mut due = Vec::new();
        while self.next_frame as f64 / rate <= t + half_step {
            self.next_frame += 1;
            let dropped = drop_p > 0.0 && self.drops.uniform() < drop_p;
            if dropped || fails_at.is_some_and(|f| t >= f) {
                continue;
            }
            due.push(self.snapshot(world)?);
        }
        Ok(due)
    }

    /// The renderer's adapter.
    pub fn adapter(&self) -> &str {
        self.renderer.adapter()
    }

    /// The renderer, for the next camera.
    pub fn into_renderer(self) -> Renderer {
        self.renderer
    }
}

impl Camera for SimCamera {
    fn intrinsics(&self) -> Intrinsics {
        self.intrinsics
    }

    fn distortion(&self) -> Option<Distortion> {
        self.distortion
    }

    fn latest_frame(&mut self) -> hvs_control::Result<Option<Frame>> {
        Ok(self.pending.take())
    }
}

#[cfg(test)]
mod tests {
    use super::levels;

    #[test]
    fn brightness_and_contrast_levels_are_rounded_clamped_and_none_when_identity() {
        assert!(levels(0.0, 1.0).is_none());
        let brighter = levels(10.4, 1.0).expect("a change");
        assert_eq!((brighter[0], brighter[100], brighter[250]), (10, 110, 255));
        let flatter = levels(0.0, 0.5).expect("a change");
        assert_eq!((flatter[0], flatter[128], flatter[255]), (64, 128, 192));
        let darker = levels(-20.0, 1.2).expect("a change");
        assert_eq!((darker[0], darker[10], darker[200]), (0, 0, 194));
    }
}
