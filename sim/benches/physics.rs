//! Wall time of the whole scene's physics (base, wheels, arm, gripper, ground, marker board,
//! table, bottle): one simulated second from the paper's start, the base driving and the arm
//! turning, at the default 1 kHz (one substep) and at the coarsest setting whose accuracy tests
//! pass (500 Hz, two substeps). The world is built outside the timed part.
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use hvs_control::kinematics::Command;
use hvs_control::robot::Robot;
use hvs_sim::{Scenario, SimWorld};

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("physics");
    group.sample_size(20);
    for (rate_hz, substeps) in [(1000.0, 1), (500.0, 2)] {
        let mut scenario = Scenario::default();
        scenario.physics.rate_hz = rate_hz;
        scenario.physics.substeps = substeps;
        let setup = || {
            let mut world = SimWorld::new(&scenario).unwrap();
            let mut cmd = Command::zeros();
            cmd[0] = 0.1;
            cmd[4] = -0.2;
            cmd[6] = 0.2;
            cmd[7] = 0.4;
            world.command(&cmd).unwrap();
            world
        };
        group.bench_function(
            format!("one_simulated_second_{rate_hz}hz_{substeps}_substep"),
            |b| b.iter_batched(setup, |mut w| w.step_for(1.0), BatchSize::PerIteration),
        );
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
