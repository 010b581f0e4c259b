//! `hvs emulate ur`: a UR controller emulator on loopback, its arm kinematic or the
//! simulator's.

use std::io::Write;

use anyhow::Context;
use hvs_control::kinematics::ArmJoints;
use hvs_control::robot::Arm;
use hvs_hardware::emulator::{ArmReading, EmulatedArm, EmulatorConfig, UrEmulator};

use super::{SharedWorld, serve_for};
use crate::cli::{EmulateUrArgs, UrControllerArgs};
use hvs_sim::Scenario;

/// The simulator's arm behind the emulated controller: each controller cycle steps the physics
/// (the arm owns the world's clock; the rest of the world as the scenario's, or as another
/// emulator commands it); `speedj` speeds are reached under the commanded acceleration of the
/// leading axis, as the controller's trajectory generator does.
#[derive(Debug)]
pub struct SimArm {
    sim: SharedWorld,
    target: [f64; 6],
    acceleration: f64,
    commanded: [f64; 6],
}

impl SimArm {
    /// The arm of a world built from `scenario`.
    pub fn new(scenario: &Scenario) -> anyhow::Result<Self> {
        Ok(Self::of(SharedWorld::new(scenario)?))
    }

    /// The arm of `world`, which it steps.
    pub fn of(world: SharedWorld) -> Self {
        Self {
            sim: world,
            target: [0.0; 6],
            acceleration: 1.0,
            commanded: [0.0; 6],
        }
    }
}

impl EmulatedArm for SimArm {
    fn advance(&mut self, dt_secs: f64) {
        // speedj's ramp: the speeds move towards the target together, the leading axis at the
        // commanded acceleration.
        let delta: [f64; 6] = std::array::from_fn(|j| self.target[j] - self.commanded[j]);
        let lead = delta.iter().fold(0.0f64, |m, d| m.max(d.abs()));
        let step = self.acceleration * dt_secs;
        let f = if lead > step { step / lead } else { 1.0 };
        for (c, d) in self.commanded.iter_mut().zip(delta) {
            *c += d * f;
        }
        let mut sim = self.sim.lock();
        let _ = sim
            .world
            .command_joint_velocities(&ArmJoints::from(self.commanded));
        sim.advance(dt_secs);
    }

    fn read(&self) -> ArmReading {
        let sim = self.sim.lock();
        let world = &sim.world;
        let q = world.true_joint_positions();
        let qd = world
            .joint_state()
            .map_or([0.0; 6], |s| s.velocities.into());
        ArmReading {
            time_secs: world.time_secs(),
            q: q.into(),
            qd,
        }
    }

    fn command_speeds(&mut self, qd: [f64; 6], acceleration: f64) {
        self.target = qd;
        self.acceleration = acceleration.max(1e-3);
    }

    fn stop(&mut self, deceleration: f64) {
        self.target = [0.0; 6];
        self.acceleration = deceleration.max(1e-3);
    }
}

impl UrControllerArgs {
    /// The controller of `--series` on the ports asked for.
    pub fn config(&self) -> anyhow::Result<EmulatorConfig> {
        let mut config = match self.series.as_str() {
            "cb3" => EmulatorConfig::cb3(),
            "e-series" => EmulatorConfig::e_series(),
            other => anyhow::bail!("--series `{other}`: expected cb3 or e-series"),
        };
        config.rtde_port = self.rtde_port;
        config.secondary_port = self.secondary_port;
        Ok(config)
    }
}

/// Runs `hvs emulate ur` until killed (or for `--seconds`).
pub fn run(args: &EmulateUrArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let mut config = args.ur.config()?;
    config.bind = args.bind;
    let emulator = match &args.sim {
        None => UrEmulator::start(&config),
        Some(path) => {
            let scenario = crate::snapshot::load_scenario(path.as_deref())?;
            config.initial_q = scenario.robot.joints;
            UrEmulator::start_with_arm(&config, Box::new(SimArm::new(&scenario)?))
        }
    }
    .context("cannot start the UR emulator")?;
    writeln!(
        out,
        "hvs emulate ur: {} controller {}, RTDE on {}, secondary interface on {}, arm: {}",
        args.ur.series,
        emulator.version(),
        emulator.rtde_addr(),
        emulator.secondary_addr(),
        if args.sim.is_some() {
            "the simulator's UR5"
        } else {
            "kinematic"
        }
    )?;
    out.flush()?;
    serve_for(args.seconds);
    emulator.shutdown();
    Ok(())
}
