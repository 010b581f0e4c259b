//! The simulated eye-in-hand camera: renders the world when a frame is due and hands the newest
//! frame to whoever asks, as a real camera driver does.

use hvs_control::camera::Intrinsics;
use hvs_control::robot::{Camera, Frame};

use crate::noise::ImageNoise;
use crate::render::{Readback, RenderError, Renderer, SceneGeometry, Vertex};
use crate::world::SimWorld;

/// hvs-control's [`Camera`] for the simulator.
pub struct SimCamera {
    renderer: Renderer,
    geometry: SceneGeometry,
    scratch: Vec<Vertex>,
    intrinsics: Intrinsics,
    pending: Option<Frame>,
    sequence: u64,
    keep_colour: bool,
    last_rgb: Option<image::RgbImage>,
    noise: Option<ImageNoise>,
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
        let intrinsics = world.scenario().intrinsics();
        Ok(Self {
            renderer: world.scenario().renderer()?,
            geometry: SceneGeometry::new(world),
            scratch: Vec::new(),
            intrinsics,
            pending: None,
            sequence: 0,
            keep_colour: false,
            last_rgb: None,
            noise: {
                let n = &world.scenario().noise;
                (n.image_std > 0.0).then(|| ImageNoise::new(n.image_std, n.seed))
            },
        })
    }

    /// Also keep each frame in colour, for [`SimCamera::last_rgb`] (default: off, the loop reads
    /// grey frames only, and reading back colour costs time).
    pub fn keep_colour(&mut self, keep: bool) {
        self.keep_colour = keep;
        if !keep {
            self.last_rgb = None;
        }
    }

    /// Exposes a frame of `world` now, with the scenario's sensor noise on the grey levels; the
    /// next [`Camera::latest_frame`] returns it.
    pub fn capture(&mut self, world: &SimWorld) -> Result<(), RenderError> {
        let readback = if self.keep_colour {
            Readback::GreyAndColour
        } else {
            Readback::Grey
        };
        let camera = world.camera_for_render()?;
        let mut frame = world.render_view_frame(
            &self.geometry,
            &mut self.renderer,
            &camera,
            &self.intrinsics,
            &mut self.scratch,
            readback,
        )?;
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
        self.pending = Some(Frame {
            stamp_secs: world.time_secs(),
            sequence: self.sequence,
            image: frame.grey,
        });
        self.last_rgb = frame.colour;
        Ok(())
    }

    /// The colour image of the last capture, when [`SimCamera::keep_colour`] is on (for saving
    /// frame sequences).
    pub fn last_rgb(&self) -> Option<&image::RgbImage> {
        self.last_rgb.as_ref()
    }

    /// The renderer's adapter.
    pub fn adapter(&self) -> &str {
        self.renderer.adapter()
    }
}

impl Camera for SimCamera {
    fn intrinsics(&self) -> Intrinsics {
        self.intrinsics
    }

    fn latest_frame(&mut self) -> hvs_control::Result<Option<Frame>> {
        Ok(self.pending.take())
    }
}
