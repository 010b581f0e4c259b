//! `hvs emulate base`: a ROS 2 differential base over DDS, kinematic or the simulator's.

use std::io::Write;

use anyhow::Context;
use hvs_control::kinematics::BasePose;
use hvs_control::robot::MobileBase;
use hvs_hardware::emulator::{BaseReading, EmulatedBase, UnicycleBase};
use hvs_hardware::ros2::{BaseEmulator, BaseEmulatorConfig, NodeConfig, RosNode};
use hvs_sim::Scenario;

use super::{SharedWorld, serve_for};
use crate::cli::{EmulateBaseArgs, Ros2BaseArgs};

/// The simulator's base behind the ROS 2 base emulator: each step commands the wheels and steps
/// the physics (the arm held at the scenario's joints); the reading is the world's wheel
/// odometry (its pose starts at the scenario's base pose), stamped with the world's clock.
#[derive(Debug)]
pub struct SimBase {
    sim: SharedWorld,
    /// Whether `advance` steps the world (it owns the clock).
    owns_clock: bool,
}

impl SimBase {
    /// The base of a world built from `scenario`, which it steps.
    pub fn new(scenario: &Scenario) -> anyhow::Result<Self> {
        Ok(Self {
            sim: SharedWorld::new(scenario)?,
            owns_clock: true,
        })
    }

    /// The base of `world`, stepped by another emulator (the arm's, which owns the clock):
    /// `advance` only lets time pass.
    pub fn of(world: SharedWorld) -> Self {
        Self {
            sim: world,
            owns_clock: false,
        }
    }

    /// Ground truth: the base's pose in the world.
    pub fn true_pose(&self) -> BasePose {
        self.sim.lock().world.true_base_pose()
    }
}

impl EmulatedBase for SimBase {
    fn command(&mut self, v: f64, omega: f64) {
        // Non-finite commands are refused by the world: the base then stops.
        let world = &mut self.sim.lock().world;
        if world.command_base_velocity(v, omega).is_err() {
            let _ = world.command_base_velocity(0.0, 0.0);
        }
    }

    fn advance(&mut self, dt_secs: f64) {
        if self.owns_clock && dt_secs.is_finite() && dt_secs > 0.0 {
            self.sim.lock().advance(dt_secs);
        }
    }

    fn read(&self) -> BaseReading {
        let sim = self.sim.lock();
        let world = &sim.world;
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

impl Ros2BaseArgs {
    /// The node: the domain, on loopback or every interface.
    pub fn node_config(&self) -> NodeConfig {
        if self.loopback {
            NodeConfig::loopback()
        } else {
            NodeConfig::default()
        }
        .with_domain(self.domain)
    }

    /// The base emulator's topics and rate, checked.
    pub fn base_config(&self) -> anyhow::Result<BaseEmulatorConfig> {
        let config = BaseEmulatorConfig {
            cmd_vel_topic: self.cmd_vel.clone(),
            odom_topic: self.odom.clone(),
            odom_rate_hz: self.odom_rate_hz,
            ..BaseEmulatorConfig::default()
        };
        config.validate()?;
        Ok(config)
    }

    /// How it is served, for people.
    pub fn describe(&self) -> String {
        format!(
            "ROS domain {}{}, Twists on {}, odometry on {} at {} Hz",
            self.domain,
            if self.loopback { " on 127.0.0.1" } else { "" },
            self.cmd_vel,
            self.odom,
            self.odom_rate_hz
        )
    }
}

/// Runs `hvs emulate base` until killed (or for `--seconds`).
pub fn run_base(args: &EmulateBaseArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let node_config = args.base.node_config().with_name("hvs_base_emulator");
    let config = args.base.base_config().context("hvs emulate base")?;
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
        "hvs emulate base: {}, base: {what}",
        args.base.describe()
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
