//! `hvs emulate ur`: a UR controller emulator on loopback (RTDE on 30004, the secondary
//! interface on 30002), its arm the built-in kinematic one or, with `--sim`, the simulator's
//! UR5 (Rapier physics at the scenario's rate, the scenario's start joints).

use std::io::Write;
use std::time::{Duration, Instant};

use anyhow::Context;
use hvs_control::kinematics::ArmJoints;
use hvs_control::robot::Arm;
use hvs_hardware::emulator::{ArmReading, EmulatedArm, EmulatorConfig, UrEmulator};
use hvs_sim::{Scenario, SimWorld};

use crate::cli::EmulateUrArgs;

/// The simulator's arm behind the emulated controller: each controller cycle steps the physics
/// (base still, the scene as the scenario's); `speedj` speeds are reached under the commanded
/// acceleration of the leading axis, as the controller's trajectory generator does.
pub struct SimArm {
    world: SimWorld,
    target: [f64; 6],
    acceleration: f64,
    commanded: [f64; 6],
    /// Physics time not stepped yet (controller cycles need not be whole physics steps).
    owed_secs: f64,
}

impl std::fmt::Debug for SimArm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimArm")
            .field("t", &self.world.time_secs())
            .finish_non_exhaustive()
    }
}

impl SimArm {
    /// The arm of a world built from `scenario`.
    pub fn new(scenario: &Scenario) -> anyhow::Result<Self> {
        Ok(Self {
            world: SimWorld::new(scenario)?,
            target: [0.0; 6],
            acceleration: 1.0,
            commanded: [0.0; 6],
            owed_secs: 0.0,
        })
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
        let _ = self
            .world
            .command_joint_velocities(&ArmJoints::from(self.commanded));
        self.owed_secs += dt_secs;
        let dt = self.world.step_secs();
        while self.owed_secs >= dt - 1e-12 {
            self.world.step();
            self.owed_secs -= dt;
        }
    }

    fn read(&self) -> ArmReading {
        let q = self.world.true_joint_positions();
        let qd = self
            .world
            .joint_state()
            .map_or([0.0; 6], |s| s.velocities.into());
        ArmReading {
            time_secs: self.world.time_secs(),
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

/// Runs `hvs emulate ur` until killed (or for `--seconds`).
pub fn run(args: &EmulateUrArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let mut config = match args.series.as_str() {
        "cb3" => EmulatorConfig::cb3(),
        "e-series" => EmulatorConfig::e_series(),
        other => anyhow::bail!("--series `{other}`: expected cb3 or e-series"),
    };
    config.rtde_port = args.rtde_port;
    config.secondary_port = args.secondary_port;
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
        args.series,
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
    let started = Instant::now();
    loop {
        std::thread::sleep(Duration::from_millis(50));
        if args
            .seconds
            .is_some_and(|s| started.elapsed().as_secs_f64() >= s)
        {
            break;
        }
    }
    emulator.shutdown();
    Ok(())
}
