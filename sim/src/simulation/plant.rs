//! The simulation as a rig's plant: the physics stepped, the frames exposed, a twin's mirroring,
//! the truth.

use std::any::Any;
use std::time::Instant;

use hvs_runtime::{Measured, MirrorStats, Plant, SceneTruth, Truth, TruthSource};
use nalgebra::Vector3;

use super::{Mirror, SimHandle};

/// The simulation as a rig's plant.
pub(super) struct SimPlant {
    pub(super) sim: SimHandle,
    pub(super) source: TruthSource,
}

impl Plant for SimPlant {
    fn begin_period(&mut self, t_secs: f64) -> hvs_control::Result<()> {
        let mut sim = self.sim.lock();
        sim.expose_due_frames().map_err(|e| render_fault(&e))?;
        if let Some(c) = &mut sim.camera {
            c.deliver(t_secs);
        }
        Ok(())
    }

    fn advance(
        &mut self,
        dt_secs: f64,
        measured: Option<&Measured>,
        period_end: bool,
    ) -> hvs_control::Result<()> {
        let mut sim = self.sim.lock();
        if let Some(m) = measured {
            sim.mirror(m);
        }
        let steps = ((dt_secs / sim.world.step_secs()).round() as usize).max(1);
        for i in 0..steps {
            let clock = Instant::now();
            sim.world.step();
            sim.physics_secs += clock.elapsed().as_secs_f64();
            // Frames due at the next period's start are exposed then.
            if !(period_end && i + 1 == steps) {
                sim.expose_due_frames().map_err(|e| render_fault(&e))?;
            }
        }
        Ok(())
    }

    fn step_secs(&self) -> f64 {
        self.sim.lock().world.step_secs()
    }

    fn truth(&self) -> Truth {
        let sim = self.sim.lock();
        let w = &sim.world;
        Truth {
            base: w.true_base_pose(),
            base_speed: w.true_base_velocity().0,
            world_from_gripper: w.true_world_from_gripper(),
            joints: w.true_joint_positions(),
        }
    }

    fn scene_truth(&self) -> Option<SceneTruth> {
        let sim = self.sim.lock();
        if !sim.judges_grasp {
            return None;
        }
        let w = &sim.world;
        let bottle = w.bottle_pose();
        let up = bottle.rotation * Vector3::y();
        Some(SceneTruth {
            object_clearance_m: w.bottle_clearance(),
            object_to_gripper_m: w
                .true_world_from_gripper()
                .map(|g| (g.translation.vector - bottle.translation.vector).norm()),
            object_tilt_rad: up.z.clamp(-1.0, 1.0).acos(),
        })
    }

    fn source(&self) -> TruthSource {
        self.source
    }

    fn timing(&self) -> (f64, f64) {
        let sim = self.sim.lock();
        (sim.physics_secs, sim.render_secs)
    }

    fn mirror_stats(&self) -> Option<MirrorStats> {
        let sim = self.sim.lock();
        if sim.mirror == Mirror::default() {
            return None;
        }
        let mut s = sim.stats;
        s.arm_error_rms = (s.arm_error_rms / s.samples.max(1) as f64).sqrt();
        Some(s)
    }

    fn with_scene(&self, f: &mut dyn FnMut(&dyn Any)) {
        let sim = self.sim.lock();
        f(&sim.world);
    }
}

fn render_fault(e: &crate::Error) -> hvs_control::Error {
    hvs_control::DeviceFault::new(
        hvs_control::DeviceKind::Camera,
        hvs_control::FaultKind::Other,
        "simulated camera",
        e.to_string(),
    )
    .into()
}
