//! The simulator's fingers behind the emulated Robotiq URCap socket: a position asked for is
//! held by the fingers' motors, and the bottle stops them where it is.

use std::time::{Duration, Instant};

use hvs_control::robot::Gripper;
use hvs_hardware::robotiq::{EmulatedFingers, FingerReading};

use super::SharedWorld;

/// The fingers' stroke (m): the embedded gripper's, a 2F-85's.
const STROKE_M: f64 = 0.085;
/// Slower than this (m/s, each finger) the fingers count as stopped.
const STOPPED_MPS: f64 = 1e-3;
/// Fingers squeezing an object jitter in the contact solver: they count as moving only while
/// their position changes by this much (0-255 counts, 2: 0.7 mm) ...
const MOVE_COUNTS: u8 = 2;
/// ... within this long.
const MOVE_WINDOW: Duration = Duration::from_millis(80);

/// The fingers of a shared simulated world (the speed and force asked for are the world's own:
/// its fingers' motors).
#[derive(Debug, Clone)]
pub struct SimFingers {
    world: SharedWorld,
    /// The position when it last moved by [`MOVE_COUNTS`], and when.
    last_move: Option<(u8, Instant)>,
}

impl SimFingers {
    /// The fingers of `world`.
    pub fn new(world: SharedWorld) -> Self {
        Self {
            world,
            last_move: None,
        }
    }
}

impl EmulatedFingers for SimFingers {
    fn go_to(&mut self, position: u8, _speed: u8, _force: u8) {
        let opening = STROKE_M * (1.0 - f64::from(position) / 255.0);
        self.world.lock().world.command_gripper_opening(opening);
    }

    fn stop(&mut self) {
        let world = &mut self.world.lock().world;
        if let Ok(state) = world.gripper_state() {
            world.command_gripper_opening(state.opening_m);
        }
    }

    fn read(&mut self) -> FingerReading {
        let (opening, fast) = {
            let sim = self.world.lock();
            let opening = sim.world.gripper_state().map_or(STROKE_M, |s| s.opening_m);
            let fast = sim
                .world
                .finger_speeds()
                .iter()
                .any(|v| v.abs() > STOPPED_MPS);
            (opening, fast)
        };
        let position = (255.0 * (1.0 - opening / STROKE_M))
            .round()
            .clamp(0.0, 255.0) as u8;
        let now = Instant::now();
        match self.last_move {
            Some((at, _)) if at.abs_diff(position) < MOVE_COUNTS => {}
            _ => self.last_move = Some((position, now)),
        }
        let recently = self
            .last_move
            .is_some_and(|(_, since)| now - since < MOVE_WINDOW);
        FingerReading {
            position,
            moving: fast && recently,
        }
    }
}
