//! Sweep throughput, trials per minute: a slice of the built-in `noise` sweep (grasp-moving
//! under pixel noise, four controllers; every 50th trial, 8 trials) run one trial at a time
//! and batched (a worker stepping 4 trials in lock-step, their frames in one submission),
//! on one worker and on two, in the same run. Each iteration runs the slice into a fresh
//! folder; the figure is 8 / (time per iteration) × 60.
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use stereo_servo::jobs::sweep::{self, Shard, Sweep};
use stereo_servo::render::{self, Renderer};

fn bench(c: &mut Criterion) {
    let jobs_max = 2;
    render::share_cores_with_lavapipe(jobs_max);
    let spec = Sweep::load("noise").unwrap();
    let factory = || render::open(&render::AdapterChoice::from_env()).map(Renderer::new);
    let shard = Shard { index: 0, count: 50 };
    eprintln!("{} trials per iteration", spec.shard(shard).count());
    let dir = std::env::temp_dir().join(format!("stereo-servo-bench-sweep-{}", std::process::id()));
    let mut group = c.benchmark_group("noise sweep, 8 trials");
    group.sample_size(10);
    for jobs in [1, jobs_max] {
        for batch in [1, 4] {
            group.bench_function(BenchmarkId::new(format!("{jobs} job(s)"), format!("batch {batch}")), |b| {
                b.iter(|| {
                    let _ = std::fs::remove_dir_all(&dir);
                    let options = sweep::Options { jobs, batch, shard, progress: None, stop: None };
                    sweep::execute(&spec, &dir, &options, &factory).unwrap()
                })
            });
        }
    }
    group.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(benches, bench);
criterion_main!(benches);
