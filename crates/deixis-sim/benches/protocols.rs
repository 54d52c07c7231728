//! The README's main job: both of the paper's protocols simulated and decided
//! by all three methods, as `deixis simulate` does it.
use criterion::{criterion_group, criterion_main, Criterion};
use deixis_core::engine::SelectOptions;
use deixis_core::select::Method;
use deixis_sim::experiment::decide;
use deixis_sim::protocol::{self, CalibrationMode};

fn main_job(seed: u64) -> usize {
    let mut n = 0;
    for p in [protocol::table2(1), protocol::table3(1, seed)] {
        let run = protocol::run(&p, seed, CalibrationMode::True, |_, _| {});
        for m in Method::ALL {
            n += decide(
                &run,
                SelectOptions {
                    method: m,
                    ..SelectOptions::default()
                },
            )
            .len();
        }
    }
    n
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("simulate");
    g.sample_size(10);
    g.bench_function("tables-2-and-3/all-methods", |b| b.iter(|| main_job(1)));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
