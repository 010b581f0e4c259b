//! The simulated eye-in-hand camera: renders the world when a frame is due and hands the newest
//! frame to whoever asks, as a real camera driver does.

use hvs_control::camera::Intrinsics;
use hvs_control::robot::{Camera, Frame};

use crate::noise::ImageNoise;
use crate::render::{RenderError, Renderer, SceneGeometry, Vertex};
use crate::world::SimWorld;

/// hvs-control's [`Camera`] for the simulator.
pub struct SimCamera {
    renderer: Renderer,
    geometry: SceneGeometry,
    scratch: Vec<Vertex>,
    intrinsics: Intrinsics,
    pending: Option<Frame>,
    sequence: u64,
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
    /// A camera for `world` with its scenario's intrinsics.
    pub fn new(world: &SimWorld) -> Result<Self, RenderError> {
        let intrinsics = world.scenario().intrinsics();
        Ok(Self {
            renderer: Renderer::new(intrinsics.width, intrinsics.height)?,
            geometry: SceneGeometry::new(world),
            scratch: Vec::new(),
            intrinsics,
            pending: None,
            sequence: 0,
            last_rgb: None,
            noise: {
                let n = &world.scenario().noise;
                (n.image_std > 0.0).then(|| ImageNoise::new(n.image_std, n.seed))
            },
        })
    }

    /// Exposes a frame of `world` now, with the scenario's sensor noise; the next
    /// [`Camera::latest_frame`] returns it.
    pub fn capture(&mut self, world: &SimWorld) -> Result<(), RenderError> {
        let mut rgb = world.render_camera(&self.geometry, &mut self.renderer, &mut self.scratch)?;
        if let Some(noise) = &mut self.noise {
            noise.apply(&mut rgb);
        }
        let image = image::imageops::grayscale(&rgb);
        self.sequence += 1;
        self.pending = Some(Frame {
            stamp_secs: world.time_secs(),
            sequence: self.sequence,
            image,
        });
        self.last_rgb = Some(rgb);
        Ok(())
    }

    /// The colour image of the last capture (for saving frame sequences).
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
