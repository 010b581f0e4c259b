//! One whole paper episode (HVS, the default scenario) on hvs-runtime's loop: physics at 1 kHz, 1280x720 frames at
//! 10 Hz, detection, pose, filter, law, the grasp and lift. The stage split is printed once.
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{Criterion, criterion_group, criterion_main};
use hvs_control::law::Law;
use hvs_runtime::EpisodeOptions;
use hvs_sim::Scenario;

fn episode(c: &mut Criterion) {
    let scenario = Scenario::default();
    let run = || hvs_sim::run_episode(&scenario, EpisodeOptions::new(Law::Hvs)).unwrap();
    let r = run();
    let t = r.timing;
    eprintln!(
        "episode: {:.1} s simulated, wall {:.2} s: physics {:.2}, render {:.2}, detect {:.2}, pose {:.3}, control {:.3}",
        r.samples.last().unwrap().t,
        r.wall_secs,
        t.physics,
        t.render,
        t.detect,
        t.pose,
        t.control
    );
    let mut group = c.benchmark_group("episode");
    group.sample_size(10);
    group.bench_function("hvs_paper_episode_full", |b| b.iter(run));
    group.finish();
}

criterion_group!(benches, episode);
criterion_main!(benches);
