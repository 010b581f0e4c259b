//! The simulated robot as hvs-runtime drives it: one [`Simulation`] (the world and its camera)
//! behind shared handles, each device one of hvs-control's traits, the simulation itself the
//! rig's [`Plant`]. The same simulation is the world of an episode ([`episode`]) and the twin
//! of a real robot ([`Simulation::twin`]), whose arm (and base) mirror the measured ones.

use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::Instant;

use hvs_control::kinematics::{ARM_DOF, ArmJoints, Robot};
use hvs_control::robot::{Arm, Camera, Gripper, MobileBase};
use hvs_runtime::{Measured, MirrorStats, Plant, TruthSource};

use crate::camera::SimCamera;
use crate::error::Result;
use crate::render::Renderer;
use crate::scenario::Scenario;
use crate::world::SimWorld;

pub use episode::{EpisodeSetup, TaskSettings, episode, robot_model, run_episode};

mod devices;
mod episode;
mod plant;

use devices::{SimCameraDevice, SimDevice};
use plant::SimPlant;

/// The gain pulling a twin's arm onto the measured joints (1/s).
const MIRROR_GAIN: f64 = 20.0;
/// The gain pulling a twin's base onto the odometry's pose (1/s).
const BASE_MIRROR_GAIN: f64 = 5.0;

/// What a simulation mirrors of a real robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Mirror {
    /// Its arm follows the measured joints.
    pub arm: bool,
    /// Its base follows the odometry.
    pub base: bool,
}

/// A simulated world and (when one is simulated) its eye-in-hand camera.
pub struct Simulation {
    pub(super) world: SimWorld,
    pub(super) camera: Option<SimCamera>,
    pub(super) mirror: Mirror,
    pub(super) physics_secs: f64,
    pub(super) render_secs: f64,
    pub(super) stats: MirrorStats,
    /// Whether its scene is the truth of the grasp (not with a real gripper beside a twin).
    pub(super) judges_grasp: bool,
}

impl std::fmt::Debug for Simulation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Simulation")
            .field("t", &self.world.time_secs())
            .field("camera", &self.camera.is_some())
            .field("mirror", &self.mirror)
            .finish_non_exhaustive()
    }
}

impl Simulation {
    /// The world of `scenario` with its camera (drawing with `renderer` when it has the right
    /// size): an episode's.
    pub fn new(scenario: &Scenario, renderer: Option<Renderer>) -> Result<Self> {
        let world = SimWorld::new(scenario)?;
        let camera = SimCamera::with_renderer(&world, renderer)?;
        Ok(Self::of(world, Some(camera), Mirror::default()))
    }

    /// A real robot's twin: the world of `scenario` (its start joints the robot's) with the
    /// robot of `robot` (a description with the embedded one's link and joint names), its arm
    /// and, when `mirror.base`, its base following the measured ones; with a camera when
    /// `camera` (a rendered camera needs a graphics adapter).
    pub fn twin(scenario: &Scenario, robot: &Robot, mirror: Mirror, camera: bool) -> Result<Self> {
        let world = SimWorld::with_robot(scenario, robot)?;
        let camera = if camera {
            Some(SimCamera::new(&world)?)
        } else {
            None
        };
        Ok(Self::of(world, camera, mirror))
    }

    fn of(world: SimWorld, camera: Option<SimCamera>, mirror: Mirror) -> Self {
        Self {
            world,
            camera,
            mirror,
            physics_secs: 0.0,
            render_secs: 0.0,
            stats: MirrorStats::default(),
            judges_grasp: true,
        }
    }

    /// Whether its scene (the bottle lifted in the fingers) judges the grasp (default: yes;
    /// not for a twin beside a real gripper, whose own verdict then counts).
    pub fn set_judges_grasp(&mut self, judges: bool) {
        self.judges_grasp = judges;
    }

    /// The world.
    pub fn world(&self) -> &SimWorld {
        &self.world
    }

    /// The camera, when one is simulated.
    pub fn camera(&self) -> Option<&SimCamera> {
        self.camera.as_ref()
    }

    /// Shares it: the handle makes the devices and the plant.
    pub fn shared(self) -> SimHandle {
        SimHandle(Arc::new(Mutex::new(self)))
    }

    pub(super) fn expose_due_frames(&mut self) -> Result<()> {
        if let Some(camera) = &mut self.camera {
            let clock = Instant::now();
            camera.expose_due_frames(&self.world)?;
            self.render_secs += clock.elapsed().as_secs_f64();
        }
        Ok(())
    }

    /// Steers the twin's arm (and base) onto what was measured: their speeds plus a pull on
    /// the position error.
    pub(super) fn mirror(&mut self, m: &Measured) {
        if self.mirror.arm {
            let local = self.world.true_joint_positions();
            let q = &m.joints.positions;
            let rate =
                ArmJoints::from_fn(|j, _| m.joints.velocities[j] + MIRROR_GAIN * (q[j] - local[j]));
            let _ = self.world.command_joint_velocities(&rate);
            let error = (0..ARM_DOF)
                .map(|j| (local[j] - q[j]).abs())
                .fold(0.0, f64::max);
            let s = &mut self.stats;
            // A running sum of squares, turned into the RMS by `mirror_stats`.
            s.samples += 1;
            s.arm_error_rms += error * error;
            s.arm_error_max = s.arm_error_max.max(error);
        }
        if self.mirror.base {
            let local = self.world.true_base_pose();
            let target = m.odometry.pose;
            let (dx, dy) = (target.x - local.x, target.y - local.y);
            let (s, c) = local.alpha.sin_cos();
            let heading = (target.alpha - local.alpha + std::f64::consts::PI)
                .rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            let v = m.odometry.v + BASE_MIRROR_GAIN * (c * dx + s * dy);
            let omega = m.odometry.omega + BASE_MIRROR_GAIN * heading;
            let _ = self.world.command_base_velocity(v, omega);
            self.stats.base_error_max_m = self.stats.base_error_max_m.max(dx.hypot(dy));
        }
    }
}

/// A [`Simulation`] shared by its devices and its plant (one thread drives them in turn; the
/// lock is never contended).
#[derive(Debug, Clone)]
pub struct SimHandle(Arc<Mutex<Simulation>>);

impl SimHandle {
    /// The simulation (a panic while it was held leaves it usable).
    pub fn lock(&self) -> MutexGuard<'_, Simulation> {
        self.0.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// The simulated arm.
    pub fn arm(&self) -> Box<dyn Arm + Send> {
        Box::new(SimDevice(self.clone()))
    }

    /// The simulated base.
    pub fn base(&self) -> Box<dyn MobileBase + Send> {
        Box::new(SimDevice(self.clone()))
    }

    /// The simulated gripper.
    pub fn gripper(&self) -> Box<dyn Gripper + Send> {
        Box::new(SimDevice(self.clone()))
    }

    /// The simulated camera (`None` when the simulation has none).
    pub fn camera(&self) -> Option<Box<dyn Camera + Send>> {
        let (intrinsics, distortion) = {
            let sim = self.lock();
            let camera = sim.camera.as_ref()?;
            (camera.intrinsics(), camera.distortion())
        };
        Some(Box::new(SimCameraDevice {
            sim: self.clone(),
            intrinsics,
            distortion,
        }))
    }

    /// The simulation as the rig's plant.
    pub fn plant(&self, source: TruthSource) -> Box<dyn Plant> {
        Box::new(SimPlant {
            sim: self.clone(),
            source,
        })
    }

    /// The camera's renderer, for the next episode (a batch worker keeps one).
    pub fn take_renderer(&self) -> Option<Renderer> {
        self.lock().camera.take().map(SimCamera::into_renderer)
    }
}
