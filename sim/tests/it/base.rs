use hvs_control::kinematics::BasePose;
use hvs_control::robot::{MobileBase, Robot};
use hvs_sim::{Scenario, SimWorld};

/// Following a (v, ω) profile (straight, arc, spin in place, stop), the base stays on the ideal
/// unicycle driven by the same (rate-limited) command, and does not slide sideways: at the
/// default 1 kHz and at the coarsest rate the accuracy tests allow.
#[test]
fn base_follows_an_ideal_unicycle() {
    for (rate_hz, substeps) in crate::PHYSICS {
        follows_an_ideal_unicycle(rate_hz, substeps);
    }
}

fn follows_an_ideal_unicycle(rate_hz: f64, substeps: usize) {
    let mut scenario = Scenario::default();
    scenario.physics.rate_hz = rate_hz;
    scenario.physics.substeps = substeps;
    let mut world = SimWorld::new(&scenario).unwrap();
    world.step_for(0.5); // settle on the wheels
    let start = world.true_base_pose();
    let mut ideal = start;
    let (a_lin, a_ang) = (
        world.scenario().physics.base_acceleration,
        world.scenario().physics.base_angular_acceleration,
    );
    let (mut v, mut w) = (0.0f64, 0.0f64);
    let dt = world.step_secs();
    let profile = [
        (0.4, 0.0, 3.0),
        (0.3, 0.4, 3.0),
        (0.0, 0.8, 2.0),
        (0.0, 0.0, 2.0),
    ];
    let (mut worst_pos, mut worst_yaw, mut worst_lateral) = (0.0f64, 0.0f64, 0.0f64);
    for (v_cmd, w_cmd, secs) in profile {
        world.command_base_velocity(v_cmd, w_cmd).unwrap();
        for _ in 0..(secs / dt) as usize {
            // The same rate limiter as the simulator's wheel commands.
            v += (v_cmd - v).clamp(-a_lin * dt, a_lin * dt);
            w += (w_cmd - w).clamp(-a_ang * dt, a_ang * dt);
            ideal = ideal.integrate(v, w, dt);
            world.step();
            let p = world.true_base_pose();
            worst_pos = worst_pos.max(((p.x - ideal.x).powi(2) + (p.y - ideal.y).powi(2)).sqrt());
            worst_yaw = worst_yaw.max(wrap(p.alpha - ideal.alpha).abs());
            worst_lateral = worst_lateral.max(world.true_base_velocity().1.abs());
        }
    }
    let odo = world.odometry().unwrap().pose;
    let truth = world.true_base_pose();
    eprintln!(
        "{rate_hz} Hz: base vs ideal unicycle over 10 s: {:.2} mm, {:.3} deg; lateral speed <= {:.2} mm/s; odometry off by {:.2} mm",
        worst_pos * 1e3,
        worst_yaw.to_degrees(),
        worst_lateral * 1e3,
        ((odo.x - truth.x).powi(2) + (odo.y - truth.y).powi(2)).sqrt() * 1e3
    );
    assert!(
        worst_pos < 0.01 && worst_yaw < 1f64.to_radians(),
        "{rate_hz} Hz: {worst_pos} m, {worst_yaw} rad"
    );
    assert!(
        worst_lateral < 0.01,
        "{rate_hz} Hz: lateral speed {worst_lateral} m/s"
    );
    let _ = BasePose::default();
    world.stop().unwrap();
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}
