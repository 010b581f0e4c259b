//! `hvs emulate ur`: a UR controller emulator on loopback (RTDE on 30004, the secondary
//! interface on 30002), its arm the built-in kinematic one or, with `--sim`, the simulator's
//! UR5 (Rapier physics at the scenario's rate, the scenario's start joints).
//!
//! `hvs emulate base`: a ROS 2 differential base over DDS (`cmd_vel` in, `odom` out, domain 0
//! by default), the built-in kinematic unicycle or, with `--sim`, the simulator's base (Rapier
//! physics, wheel odometry from the scenario's start pose).

use std::io::Write;
use std::time::{Duration, Instant};

use anyhow::Context;
use hvs_control::kinematics::{ArmJoints, BasePose};
use hvs_control::robot::{Arm, MobileBase};
use hvs_hardware::emulator::{
    ArmReading, BaseReading, EmulatedArm, EmulatedBase, EmulatorConfig, UnicycleBase, UrEmulator,
};
use hvs_hardware::ros2::{BaseEmulator, BaseEmulatorConfig, NodeConfig, RosNode};
use hvs_sim::{Scenario, SimWorld};

use crate::cli::{EmulateBaseArgs, EmulateUrArgs};

/// A simulated world stepped by an emulator's clock: controller cycles and base steps need not
/// be whole physics steps, so the time not stepped yet is carried over.
struct ClockedWorld {
    world: SimWorld,
    /// Physics time not stepped yet.
    owed_secs: f64,
}

impl std::fmt::Debug for ClockedWorld {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClockedWorld")
            .field("t", &self.world.time_secs())
            .finish_non_exhaustive()
    }
}

impl ClockedWorld {
    fn new(scenario: &Scenario) -> anyhow::Result<Self> {
        Ok(Self {
            world: SimWorld::new(scenario)?,
            owed_secs: 0.0,
        })
    }

    /// Steps the physics through `dt_secs` more of the emulator's time.
    fn advance(&mut self, dt_secs: f64) {
        self.owed_secs += dt_secs;
        let dt = self.world.step_secs();
        while self.owed_secs >= dt - 1e-12 {
            self.world.step();
            self.owed_secs -= dt;
        }
    }
}

/// The simulator's arm behind the emulated controller: each controller cycle steps the physics
/// (base still, the scene as the scenario's); `speedj` speeds are reached under the commanded
/// acceleration of the leading axis, as the controller's trajectory generator does.
#[derive(Debug)]
pub struct SimArm {
    sim: ClockedWorld,
    target: [f64; 6],
    acceleration: f64,
    commanded: [f64; 6],
}

impl SimArm {
    /// The arm of a world built from `scenario`.
    pub fn new(scenario: &Scenario) -> anyhow::Result<Self> {
        Ok(Self {
            sim: ClockedWorld::new(scenario)?,
            target: [0.0; 6],
            acceleration: 1.0,
            commanded: [0.0; 6],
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
            .sim
            .world
            .command_joint_velocities(&ArmJoints::from(self.commanded));
        self.sim.advance(dt_secs);
    }

    fn read(&self) -> ArmReading {
        let world = &self.sim.world;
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
    serve_for(args.seconds);
    emulator.shutdown();
    Ok(())
}

/// The simulator's base behind the ROS 2 base emulator: each step commands the wheels and steps
/// the physics (the arm held at the scenario's joints); the reading is the world's wheel
/// odometry (its pose starts at the scenario's base pose), stamped with the world's clock.
#[derive(Debug)]
pub struct SimBase {
    sim: ClockedWorld,
}

impl SimBase {
    /// The base of a world built from `scenario`.
    pub fn new(scenario: &Scenario) -> anyhow::Result<Self> {
        Ok(Self {
            sim: ClockedWorld::new(scenario)?,
        })
    }

    /// Ground truth: the base's pose in the world.
    pub fn true_pose(&self) -> BasePose {
        self.sim.world.true_base_pose()
    }
}

impl EmulatedBase for SimBase {
    fn command(&mut self, v: f64, omega: f64) {
        // Non-finite commands are refused by the world: the base then stops.
        let world = &mut self.sim.world;
        if world.command_base_velocity(v, omega).is_err() {
            let _ = world.command_base_velocity(0.0, 0.0);
        }
    }

    fn advance(&mut self, dt_secs: f64) {
        if dt_secs.is_finite() && dt_secs > 0.0 {
            self.sim.advance(dt_secs);
        }
    }

    fn read(&self) -> BaseReading {
        let world = &self.sim.world;
        let odometry = world
            .odometry()
            .unwrap_or(hvs_control::robot::BaseOdometry {
                stamp_secs: world.time_secs(),
                pose: world.true_base_pose(),
                v: 0.0,
                omega: 0.0,
            });
        BaseReading {
            stamp_secs: odometry.stamp_secs,
            pose: odometry.pose,
            v: odometry.v,
            omega: odometry.omega,
        }
    }
}

/// Runs `hvs emulate base` until killed (or for `--seconds`).
pub fn run_base(args: &EmulateBaseArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let mut node_config = if args.loopback {
        NodeConfig::loopback()
    } else {
        NodeConfig::default()
    };
    node_config = node_config
        .with_domain(args.domain)
        .with_name("hvs_base_emulator");
    let config = BaseEmulatorConfig {
        cmd_vel_topic: args.cmd_vel.clone(),
        odom_topic: args.odom.clone(),
        odom_rate_hz: args.odom_rate_hz,
        ..BaseEmulatorConfig::default()
    };
    config.validate().context("hvs emulate base")?;
    let (base, what): (Box<dyn EmulatedBase>, String) = match &args.sim {
        None => (
            Box::new(
                UnicycleBase::new(BasePose::default())
                    .with_start_time(hvs_hardware::ros2::msg::unix_time_secs()),
            ),
            "kinematic unicycle at the origin".into(),
        ),
        Some(path) => {
            let scenario = crate::snapshot::load_scenario(path.as_deref())?;
            let start = scenario.base();
            (
                Box::new(SimBase::new(&scenario)?),
                format!(
                    "the simulator's base from ({:.3} m, {:.3} m, {:.3} rad)",
                    start.x, start.y, start.alpha
                ),
            )
        }
    };
    let node = RosNode::new(&node_config).context("hvs emulate base: cannot join the domain")?;
    let emulator = BaseEmulator::start_with_base(&node, &config, base)
        .context("hvs emulate base: cannot start")?;
    writeln!(
        out,
        "hvs emulate base: ROS domain {}{}, Twists on {}, odometry on {} at {} Hz, base: {what}",
        args.domain,
        if args.loopback { " on 127.0.0.1" } else { "" },
        args.cmd_vel,
        args.odom,
        args.odom_rate_hz
    )?;
    out.flush()?;
    serve_for(args.seconds);
    writeln!(
        out,
        "hvs emulate base: {} Twists received, {} odometry messages sent",
        emulator.twists().len(),
        emulator.odometry_sent()
    )?;
    emulator.shutdown();
    Ok(())
}

/// Returns after `seconds`, or never (the emulator serves until the process is stopped).
fn serve_for(seconds: Option<f64>) {
    let started = Instant::now();
    while seconds.is_none_or(|s| started.elapsed().as_secs_f64() < s) {
        std::thread::sleep(Duration::from_millis(50));
    }
}
