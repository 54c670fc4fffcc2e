//! The synthetic BOP-format generator and the mask tool.
//!
//! A CPU z-buffer rasteriser ([`raster`], own code: see its module doc for
//! why) renders objects at LineMOD-like viewpoints ([`viewpoint`]) on
//! textured table and wall planes ([`background`]), with optional occluders
//! placed until the target's visible fraction falls in a requested range
//! ([`frame`]), ambient + Lambert shading with a random light ([`shading`])
//! and sensor noise ([`noise`]). [`dataset::generate_dataset`] writes a
//! complete BOP dataset (`camera.json`, `models/`, `train/`, `test/`,
//! `test_targets_bop19.json`); [`masks::compute_masks`] adds masks and
//! `scene_gt_info.json` to an existing BOP dataset by the BOP depth rule.
//! The objects are either BOP meshes or eight procedural ones ([`procedural`]).
//! [`vsd::MeshDepthRenderer`] is the rasteriser as the BOP19 VSD depth renderer of
//! `bipose-metrics`.
//!
//! # Reproducibility and the training stream
//! Every frame draws its randomness from its own seed
//! `frame_seed(seed, domain, obj_id, im_id)` ([`seed`]), so the output does not
//! depend on the thread count (same seed, same bytes). The stored `train/` and
//! `test/` splits use the domains `Train` and `Test`; training on the fly
//! ([`dataset::render_training_sample`]) uses the domain `Online` with any
//! `u64` index, a stream disjoint from the stored sets of the same seed, so a
//! network trained on the fly never sees a test frame. The two named
//! benchmark sets (`scripts/synth-lm.sh`: no occluders; `scripts/synth-lmo.sh`:
//! `visib_fract` in 0.3–0.9) are the LM-O meshes with 200 test frames per
//! object and fixed seeds; their training data is rendered on the fly with
//! the same configuration and seed.
//!
//! ```
//! use bipose_synth::{config::SynthConfig, models::procedural_models, render_training_sample};
//! let mut cfg = SynthConfig::default();
//! cfg.camera.width = 160;
//! cfg.camera.height = 120;
//! cfg.camera.cx = 80.0;
//! cfg.camera.cy = 60.0;
//! cfg.camera.fx = 143.0;
//! cfg.camera.fy = 143.0;
//! cfg.view.min_pixels = 20;
//! let models = procedural_models(1).unwrap();
//! let frame = render_training_sample(&cfg, &models, 0, 42).unwrap();
//! assert_eq!(frame.depth_mm.len(), 160 * 120);
//! assert!(frame.targets[0].info.px_count_visib > 0);
//! ```
#![deny(missing_docs)]

pub mod background;
pub mod colour_check;
pub mod config;
pub mod dataset;
pub mod error;
pub mod frame;
pub mod io;
pub mod masks;
pub mod model_info;
pub mod models;
pub mod noise;
pub mod primitives;
pub mod procedural;
pub mod raster;
pub mod seed;
pub mod sensor_fit;
pub mod shading;
pub mod symmetry_fit;
pub mod viewpoint;
pub mod vsd;

pub use config::{ModelSource, SynthConfig};
pub use dataset::{
    generate_dataset, render_training_sample, render_training_sample_window, SynthReport,
};
pub use error::SynthError;
pub use frame::{render_frame, RenderedFrame, RenderedTarget};
pub use masks::{compute_masks, MaskReport};
pub use models::{load_models, SynthModel};
