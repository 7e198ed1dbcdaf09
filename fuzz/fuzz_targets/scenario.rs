//! Scenario and sweep files of any content: parsing never panics, and a scenario that parses
//! sets up a run (ideal features, no renderer) and steps it without panicking.
#![no_main]

use libfuzzer_sys::fuzz_target;
use stereo_servo::sim::run::Simulator;
use stereo_servo::scenario::{Scenario, SourceKind};
use stereo_servo::jobs::sweep::Sweep;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    // The first line, when it holds '=', is a --set override; the rest is the document.
    let (overrides, doc) = match text.split_once('\n') {
        Some((first, rest)) if first.contains('=') && !first.trim_start().starts_with('[') => {
            (vec![first.to_string()], rest)
        }
        _ => (vec![], text),
    };
    if let Ok(mut scenario) = Scenario::parse(doc, "fuzz", &overrides) {
        scenario.vision.source = SourceKind::Ideal;
        if let Ok(mut sim) = Simulator::new(scenario, None, false) {
            for _ in 0..20 {
                match sim.step(None) {
                    Ok(Some(_)) => {}
                    _ => break,
                }
            }
        }
    }
    if let Ok(sweep) = Sweep::parse(doc, "fuzz", None) {
        for id in 0..sweep.total_trials().min(3) {
            let _ = sweep.trial(id);
        }
    }
});
