//! `eval`'s memory is in proportion to its input, with a small constant: a dataset of 20 000
//! frames (36 MB of tables) is scored within 5 times the tables' size at the peak (the tables
//! were once held as one `String` per cell, some 35 times their size, so a table under the stated
//! limit could exhaust memory). Its own test binary: the allocator that counts is global.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static NOW: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            let now = NOW.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(now, Ordering::Relaxed);
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        NOW.fetch_sub(layout.size(), Ordering::Relaxed);
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

#[test]
fn eval_memory_stays_in_proportion_to_its_tables() {
    let data = common::data("dataset-grasp-static");
    let dir = std::env::temp_dir().join(format!("stereo-servo-eval-memory-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // The fixture's first frame, repeated as frames 0..N (the poses need not move for scoring).
    let n = 20_000;
    let frames = std::fs::read_to_string(data.join("frames.csv")).unwrap();
    let corners = std::fs::read_to_string(data.join("corners.csv")).unwrap();
    let detections = std::fs::read_to_string(data.join("detect.csv")).unwrap();
    let first_rows = |text: &str| -> (String, Vec<String>) {
        let mut lines = text.lines();
        let header = lines.next().unwrap().to_string();
        let rows = lines
            .filter(|l| l.split(',').next() == Some("0"))
            .map(|l| l.split_once(',').unwrap().1.to_string())
            .collect();
        (header, rows)
    };
    let mut sizes = 0;
    for (name, text) in [("frames.csv", &frames), ("corners.csv", &corners), ("detections.csv", &detections)] {
        let (header, rows) = first_rows(text);
        assert!(header.starts_with("frame,"), "{name}: {header}");
        let mut out = String::with_capacity(text.len() * n);
        out += &header;
        out.push('\n');
        for k in 0..n {
            for r in &rows {
                out += &format!("{k},{r}\n");
            }
        }
        sizes += out.len();
        std::fs::write(dir.join(name), out).unwrap();
    }
    let meta = std::fs::read_to_string(data.join("dataset.json")).unwrap();
    let mut meta: serde_json::Value = serde_json::from_str(&meta).unwrap();
    meta["frames"] = serde_json::json!(n);
    std::fs::write(dir.join("dataset.json"), meta.to_string()).unwrap();
    let before = NOW.load(Ordering::Relaxed);
    PEAK.store(before, Ordering::Relaxed);
    let (report, scored) = stereo_servo::jobs::eval::evaluate(&dir, &dir.join("detections.csv")).unwrap();
    let peak = PEAK.load(Ordering::Relaxed) - before;
    assert_eq!(report.frames_scored, n);
    assert_eq!(scored.len(), n * 8);
    eprintln!(
        "tables {:.1} MB, peak {:.1} MB ({:.2}× the tables)",
        sizes as f64 / 1e6,
        peak as f64 / 1e6,
        peak as f64 / sizes as f64
    );
    assert!(peak < 5 * sizes, "peak {peak} bytes for {sizes} bytes of tables");
    std::fs::remove_dir_all(&dir).unwrap();
}
