//! The preset files in `configs/` are the presets of the code, and parse with unknown keys rejected.
#![allow(clippy::unwrap_used)]

use bipose_model::ModelConfig;
use std::path::Path;

#[test]
fn preset_files_match_the_code() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
    for name in ["paper", "cpu", "small", "tiny"] {
        let file = dir.join(format!("model-{name}.json"));
        let parsed = ModelConfig::load(&file).unwrap();
        assert_eq!(
            parsed,
            ModelConfig::preset(name).unwrap(),
            "{} differs from ModelConfig::{name}()",
            file.display()
        );
    }
    assert!(ModelConfig::preset("huge").is_err());
}
