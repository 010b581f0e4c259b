//! A scenario's task and its episode: the task as the controller believes the scene
//! ([`Scenario::task_spec`]), and the rig of a simulated episode ([`episode`]).

use hvs_control::kinematics::{LinkNames, MobileManipulator};
use hvs_control::saturation::VelocityLimits;
use hvs_runtime::{EpisodeOptions, Rig, RunSettings, SimulatedClock, TaskSpec, TruthSource};
use nalgebra::Isometry3;

use super::{SimHandle, Simulation};
use crate::error::Result;
use crate::render::Renderer;
use crate::scenario::{Scenario, pose_error};

/// What a task run by something other than [`episode`] changes (the real robot's loop).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskSettings {
    /// Every velocity limit times this, in (0, 1] (default: 1, the scenario's).
    pub speed_scale: f64,
    /// A calibrated camera mount replacing the URDF's (and `[controller] hand_eye_error`).
    pub flange_from_camera: Option<Isometry3<f64>>,
}

impl Default for TaskSettings {
    fn default() -> Self {
        Self {
            speed_scale: 1.0,
            flange_from_camera: None,
        }
    }
}

/// The embedded robot's kinematic model (what the simulated world is built from).
pub fn robot_model() -> Result<MobileManipulator> {
    Ok(MobileManipulator::from_urdf(
        &hvs_control::kinematics::default_robot(),
        &LinkNames::default(),
    )?)
}

impl Scenario {
    /// The servo-and-grasp task of this scenario for the robot of `model` (the URDF's): the
    /// controller's model (the camera mount as it believes it: `[controller] hand_eye_error`
    /// on the URDF's, or the settings' calibrated one), the target from the goal
    /// configuration, the law of `options` with the scenario's gains, the velocity limits
    /// times the settings' scale.
    pub fn task_spec(
        &self,
        model: &MobileManipulator,
        options: EpisodeOptions,
        settings: &TaskSettings,
    ) -> Result<TaskSpec> {
        let mount = settings.flange_from_camera.unwrap_or_else(|| {
            model.flange_from_camera() * pose_error(&self.controller.hand_eye_error)
        });
        let model = model.clone().with_flange_from_camera(mount);
        let s = &self.servo;
        let limits = VelocityLimits::from_arm(model.arm(), s.max_base_turn_rate, s.max_base_speed)?
            .scaled(settings.speed_scale)?;
        Ok(TaskSpec {
            marker: hvs_control::vision::MarkerModel::default(),
            world_from_marker: self.world_from_marker(),
            goal_base: self.goal_base(),
            goal_joints: self.goal_joints(),
            intrinsics: self.controller_intrinsics(),
            law: options
                .law
                .with_gains(s.ibvs_gain, s.pbvs_gain, s.hvs_gains),
            law_name: options.law,
            limits,
            period_secs: s.period,
            coast_secs: s.coast,
            standoff_m: s.standoff,
            kalman: options.kalman,
            model,
        })
    }

    /// How a simulated episode of this scenario is bounded: its period and timeout, no
    /// real-time checks.
    pub fn run_settings(&self) -> RunSettings {
        RunSettings {
            period_secs: self.servo.period,
            timeout_secs: self.servo.timeout,
            duration_secs: None,
            safety: None,
        }
    }

    /// The simulated clock of an episode: the physics rate, the control period.
    pub fn clock(&self) -> SimulatedClock {
        SimulatedClock::new(self.physics.rate_hz, self.servo.period)
    }
}

/// An episode of a scenario, ready to run: the rig (every device the simulation's), the task,
/// how it is bounded, its clock, and the simulation's handle (its world and camera, for saving
/// frames and reusing the renderer).
#[derive(Debug)]
pub struct EpisodeSetup {
    /// The rig.
    pub rig: Rig,
    /// The task.
    pub task: hvs_control::grasp::GraspTask,
    /// Its spec (the law's name, the controller's model).
    pub spec: TaskSpec,
    /// The bounds.
    pub settings: RunSettings,
    /// The clock.
    pub clock: SimulatedClock,
    /// The simulation.
    pub sim: SimHandle,
}

/// Builds the episode of `scenario` with `options`, the camera drawing with `renderer` when it
/// has the right size.
pub fn episode(
    scenario: &Scenario,
    options: EpisodeOptions,
    renderer: Option<Renderer>,
) -> Result<EpisodeSetup> {
    let sim = Simulation::new(scenario, renderer)?;
    let model = sim.world.model().clone();
    let spec = scenario.task_spec(&model, options, &TaskSettings::default())?;
    let handle = sim.shared();
    let camera = handle
        .camera()
        .ok_or_else(|| crate::Error::Model("the episode's simulation has no camera".into()))?;
    let rig = Rig {
        arm: handle.arm(),
        base: handle.base(),
        gripper: Some(handle.gripper()),
        camera,
        plant: Some(handle.plant(TruthSource::Simulator)),
        model,
        start_base: scenario.base(),
    };
    Ok(EpisodeSetup {
        rig,
        task: spec.grasp_task(),
        spec,
        settings: scenario.run_settings(),
        clock: scenario.clock(),
        sim: handle,
    })
}

/// Runs the episode of `scenario` with `options` to its end, with no recorder.
pub fn run_episode(
    scenario: &Scenario,
    options: EpisodeOptions,
) -> Result<hvs_runtime::EpisodeResult> {
    let setup = episode(scenario, options, None)?;
    let out = hvs_runtime::Runner::new(
        setup.rig,
        setup.task,
        options.law,
        Box::new(setup.clock),
        setup.settings,
    )
    .run();
    Ok(out.result)
}
