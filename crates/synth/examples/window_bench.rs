//! Online training frames rendered full (640×480) against the target's window
//! (`render_training_sample_window`), alternated in one process, on the synth-lmo generator
//! settings (the 8 LM-O meshes, visible fraction 0.3–0.9; procedural objects when
//! `../shared/data` is absent). Prints ms per frame of each, their ratio per round, and the mean
//! window size.
//!
//! ```text
//! RAYON_NUM_THREADS=1 cargo run --release -p bipose-synth --example window_bench -- [FRAMES] [ROUNDS]
//! ```

use std::time::Instant;

use bipose_synth::config::{ModelSource, SynthConfig};
use bipose_synth::models::load_models;
use bipose_synth::{render_training_sample, render_training_sample_window};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let frames: u64 = args.next().map_or(Ok(40), |a| a.parse())?;
    let rounds: u64 = args.next().map_or(Ok(3), |a| a.parse())?;
    let lmo = bipose_testkit::shared_data_root().join("lmo/models");
    let cfg = SynthConfig {
        models: if lmo.exists() {
            ModelSource::Dir(lmo)
        } else {
            ModelSource::Procedural
        },
        visib_range: Some((0.3, 0.9)),
        seed: 1002,
        ..SynthConfig::default()
    };
    let models = load_models(&cfg)?;
    println!(
        "{} objects, {frames} frames per variant per round, load {}",
        models.len(),
        std::fs::read_to_string("/proc/loadavg")
            .unwrap_or_default()
            .trim()
    );
    let time = |window: bool, round: u64| -> Result<(f64, f64), Box<dyn std::error::Error>> {
        let (mut px, start) = (0.0, Instant::now());
        for i in 0..frames {
            let t = (i as usize) % models.len();
            let index = round * frames + i;
            let f = if window {
                render_training_sample_window(&cfg, &models, t, index)?
            } else {
                render_training_sample(&cfg, &models, t, index)?
            };
            px += f64::from(f.camera.width * f.camera.height);
        }
        Ok((
            start.elapsed().as_secs_f64() * 1e3 / frames as f64,
            px / frames as f64,
        ))
    };
    for round in 0..rounds {
        let (full_ms, full_px) = time(false, round)?;
        let (win_ms, win_px) = time(true, round)?;
        println!(
            "round {round}: full {full_ms:.1} ms/frame ({full_px:.0} px), window {win_ms:.1} ms/frame \
             ({win_px:.0} px, {:.1} % of the frame), window/full {:.3}",
            100.0 * win_px / full_px,
            win_ms / full_ms
        );
    }
    Ok(())
}
