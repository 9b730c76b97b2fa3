//! Reading speed (issue 23, item 7): random frame access and sequential decode of a
//! 1-megapixel (1024 × 1024) 12-bit packed recording, as Phantom `.cine` (P12L) and Photron
//! `.mraw`, written by the tests' writers to a temporary file of 48 frames (72 MiB each) and
//! read through `std::fs::File` (so from the page cache once warm: this measures seeking,
//! reading and unpacking, not the disk).
//!
//! Targets: ≤ 5 ms per random frame, ≥ 500 frames/s sequentially.
//!
//! Run with `cargo bench -p nodus-footage --bench read`.

#[path = "../tests/support/mod.rs"]
mod support;

use std::fs::File;
use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nodus_footage::FrameSource;
use nodus_footage::cine::Cine;
use nodus_footage::photron::Mraw;
use support::{CihStyle, CineLayout, CineSpec, MrawSpec, pattern};

const SIDE: u32 = 1024;
const FRAMES: u64 = 48;

fn recordings(dir: &Path) -> (Cine<File>, Mraw<File>) {
    let distinct: Vec<Vec<u16>> = (0..4).map(|i| pattern(SIDE, SIDE, i, 4095)).collect();
    let frames: Vec<Vec<u16>> = (0..FRAMES as usize)
        .map(|i| distinct[i % 4].clone())
        .collect();
    let cine_path = dir.join("bench.cine");
    std::fs::write(
        &cine_path,
        CineSpec::new(SIDE, SIDE, CineLayout::Packed12).file(&frames),
    )
    .expect("write the .cine");
    let header = MrawSpec::new(SIDE, SIDE, 12, CihStyle::Xml).write(dir, "bench", &frames);
    let cine = Cine::new(File::open(cine_path).expect("open")).expect("a .cine");
    let mraw = Mraw::open(&header).expect("a .mraw");
    (cine, mraw)
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("a temporary directory");
    let (mut cine, mut mraw) = recordings(dir.path());
    let sources: [(&str, &mut dyn FrameSource); 2] = [("cine", &mut cine), ("mraw", &mut mraw)];
    for (name, src) in sources {
        let mut g = c.benchmark_group(format!("footage_{name}_1mp_12bit"));
        g.warm_up_time(Duration::from_secs(1))
            .measurement_time(Duration::from_secs(3))
            .sample_size(30)
            .throughput(Throughput::Elements(1));
        // A fixed pseudo-random walk over the frames (an LCG), so every run asks the same.
        let mut state = 12345u64;
        g.bench_function("random_frame", |b| {
            b.iter(|| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let i = (state >> 33) % FRAMES;
                black_box(src.read_frame(i).expect("a frame"))
            })
        });
        let mut next = 0u64;
        g.bench_function("sequential_frame", |b| {
            b.iter(|| {
                let f = src.read_frame(next).expect("a frame");
                next = (next + 1) % FRAMES;
                black_box(f)
            })
        });
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
