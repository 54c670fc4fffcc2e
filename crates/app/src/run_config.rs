//! The run config of `bipose train` (`configs/*.json`): the network (a preset and overrides),
//! the dataset and the training schedule, parsed with `--set` overrides and validated; errors name
//! the key.

use crate::dataset::{DatasetConfig, DatasetKind};
use crate::error::{AppError, AppResult};
use crate::overrides::{merge_json, parse_config, parse_with_sets};
use bipose_model::config::ModelConfig;
use bipose_tensor::StepSchedule;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::path::Path;

/// The network part of a run config: a preset and JSON overrides of its fields.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSpec {
    /// `paper`, `cpu` or `tiny`.
    pub preset: String,
    /// Fields of [`ModelConfig`] to replace (nested objects are merged); `object_ids` is always
    /// set from the dataset.
    #[serde(default)]
    pub overrides: serde_json::Map<String, Value>,
}

/// The training schedule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainSettings {
    /// Number of epochs.
    pub epochs: usize,
    /// Samples per epoch (0 = every stored training instance once; required > 0 for a synthetic
    /// source).
    pub samples_per_epoch: usize,
    /// Validation samples scored after each epoch (0 = none; `best/` then follows `last/`).
    pub val_samples: usize,
    /// Base learning rate.
    pub lr: f32,
    /// `(first epoch, factor)` milestones of the step schedule. "Constant, then lower for the last
    /// ~15 %" is `[[0, 1.0], [⌊0.85·epochs⌋, 0.1]]`.
    pub lr_milestones: Vec<(usize, f32)>,
    /// Linear learning-rate warm-up over the first this-many optimiser steps of the run
    /// (`lr · min(1, (step + 1) / warmup_steps)` on top of the step schedule; 0 = off).
    #[serde(default)]
    pub warmup_steps: u64,
    /// Clip the global gradient norm of each step to this value (0 = off).
    #[serde(default)]
    pub grad_clip: f32,
    /// Stop the run after this many optimiser steps in a row whose loss or gradient is not
    /// finite (each such step is skipped and logged; the last good checkpoint is kept).
    #[serde(default = "default_max_bad_steps")]
    pub max_bad_steps: usize,
    /// Seed of every random choice of the run.
    pub seed: u64,
}

fn default_max_bad_steps() -> usize {
    10
}

/// A whole run config (`configs/*.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Name of the run config.
    pub name: String,
    /// The network.
    pub model: ModelSpec,
    /// The data.
    pub dataset: DatasetConfig,
    /// The schedule.
    pub train: TrainSettings,
}

impl RunConfig {
    /// Parses a run config from JSON text read from `path` (its `extends`, if any, resolved
    /// relative to `path`: [`parse_config`]) with `--set` assignments applied, and validates it.
    pub fn from_json(text: &str, path: &Path, sets: &[String]) -> AppResult<Self> {
        let v = parse_config(text, path)?;
        parse_with_sets(v, sets, |v| Self::from_value(v, path))
    }

    /// Parses and validates a run config value (`--set`s applied) read from `path`.
    pub fn from_value(v: Value, path: &Path) -> AppResult<Self> {
        if let Some(sv) = v
            .get("dataset")
            .and_then(|d| d.get("synth"))
            .filter(|s| !s.is_null())
        {
            crate::dataset::parse_synth_value(sv, path, "dataset.synth")?;
        }
        let cfg: Self = serde_json::from_value(v).map_err(|e| AppError::Json {
            path: path.to_path_buf(),
            detail: e.to_string(),
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Reads a run config file (see [`Self::from_json`]).
    pub fn load(path: &Path, sets: &[String]) -> AppResult<Self> {
        let text = std::fs::read_to_string(path).map_err(crate::run_dir::io_err(path))?;
        Self::from_json(&text, path, sets)
    }

    /// Range checks; the error names the key. Also resolves the network config once.
    pub fn validate(&self) -> AppResult<()> {
        let bad = |key: &str, detail: String| {
            Err(AppError::Config {
                key: key.into(),
                detail,
            })
        };
        let t = &self.train;
        if t.epochs == 0 || t.epochs > 100_000 {
            return bad(
                "train.epochs",
                format!("must be in 1..=100000, got {}", t.epochs),
            );
        }
        if !(t.lr.is_finite() && t.lr > 0.0 && t.lr < 1.0) {
            return bad("train.lr", format!("must be in (0, 1), got {}", t.lr));
        }
        if let Some((e, f)) = t
            .lr_milestones
            .iter()
            .find(|(_, f)| !(f.is_finite() && *f > 0.0))
        {
            return bad(
                "train.lr_milestones",
                format!("factors must be positive, got ({e}, {f})"),
            );
        }
        if !(t.grad_clip.is_finite() && t.grad_clip >= 0.0) {
            return bad(
                "train.grad_clip",
                format!("must be ≥ 0, got {}", t.grad_clip),
            );
        }
        if self.dataset.kind == DatasetKind::Synth && t.samples_per_epoch == 0 {
            return bad(
                "train.samples_per_epoch",
                "must be > 0 for a synthetic dataset (its stream is endless)".into(),
            );
        }
        self.dataset.validate()?;
        self.model_config(&[])?;
        Ok(())
    }

    /// The network config: the preset with the overrides merged, `object_ids` replaced by
    /// `obj_ids` when not empty, validated.
    pub fn model_config(&self, obj_ids: &[u32]) -> AppResult<ModelConfig> {
        let base = ModelConfig::preset(&self.model.preset).map_err(|e| AppError::Config {
            key: "model.preset".into(),
            detail: e.to_string(),
        })?;
        let mut v = serde_json::to_value(&base).map_err(|e| AppError::Config {
            key: "model".into(),
            detail: e.to_string(),
        })?;
        merge_json(&mut v, &Value::Object(self.model.overrides.clone()));
        if !obj_ids.is_empty() {
            v["object_ids"] = serde_json::json!(obj_ids);
        }
        ModelConfig::from_json(&v.to_string(), Path::new("model.overrides")).map_err(|e| {
            AppError::Config {
                key: "model.overrides".into(),
                detail: e.to_string(),
            }
        })
    }

    /// The learning rate of optimiser step `global_step` (0-based) in `epoch`: the step schedule
    /// times the linear warm-up factor.
    pub fn lr_at_step(&self, epoch: usize, global_step: u64) -> f32 {
        let base = self.schedule().lr_at(epoch);
        let w = self.train.warmup_steps;
        if w == 0 || global_step >= w {
            base
        } else {
            base * (global_step + 1) as f32 / w as f32
        }
    }

    /// The step schedule.
    pub fn schedule(&self) -> StepSchedule {
        StepSchedule {
            base_lr: self.train.lr,
            milestones: self.train.lr_milestones.clone(),
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn merge_replaces_a_tagged_object_whose_kind_changes() {
        let mut base =
            serde_json::json!({"t": {"kind": "fixed", "tau": 1.0}, "k": {"a": 1, "b": 2}});
        merge_json(
            &mut base,
            &serde_json::json!({"t": {"kind": "learnable", "init": 0.5}, "k": {"b": 3}}),
        );
        assert_eq!(
            base["t"],
            serde_json::json!({"kind": "learnable", "init": 0.5})
        );
        assert_eq!(base["k"], serde_json::json!({"a": 1, "b": 3}));
        // Same kind: merged field by field.
        merge_json(
            &mut base,
            &serde_json::json!({"t": {"kind": "learnable", "init": 2.0}}),
        );
        assert_eq!(
            base["t"],
            serde_json::json!({"kind": "learnable", "init": 2.0})
        );
    }

    #[test]
    fn learnable_temperature_from_the_command_line() {
        let c = RunConfig::from_json(
            &demo_json(),
            Path::new("t.json"),
            &[r#"model.attention.map.temperature={"kind":"learnable","init":1.0}"#.to_string()],
        )
        .unwrap();
        let m = c.model_config(&[1, 2]).unwrap();
        assert!(matches!(
            m.attention.map.temperature,
            bipose_attention::Temperature::Learnable { .. }
        ));
    }

    fn demo_json() -> String {
        serde_json::json!({
            "name": "t",
            "model": {"preset": "tiny"},
            "dataset": {"name": "x", "kind": "synth", "synth": {}},
            "train": {"epochs": 2, "samples_per_epoch": 8, "val_samples": 4, "lr": 1e-3, "lr_milestones": [[0, 1.0], [1, 0.3]], "seed": 1}
        })
        .to_string()
    }

    #[test]
    fn shipped_run_configs_validate() {
        // Files of the repository: required, never skipped.
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        for name in [
            "demo",
            "synth-lm",
            "synth-lm-paper",
            "synth-lmo",
            "synth-lmo-paper",
            "linemod",
            "occ-linemod",
            "ycbv",
        ] {
            let c = RunConfig::load(&dir.join(format!("{name}.json")), &[])
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(c.name, name);
        }
        let paper = RunConfig::load(&dir.join("linemod.json"), &[]).unwrap();
        assert_eq!(
            paper.schedule(),
            StepSchedule::paper(),
            "the real-data configs use the paper's schedule"
        );
        assert_eq!(paper.model_config(&[1]).unwrap().n_points, 1000);
    }

    #[test]
    fn shipped_configs_are_the_shipped_weights_recipes() {
        // configs/synth-lm(o).json extend the paper recipes, synth-ycbv-smooth.json the YCB-V
        // render recipe; resolved, they must still be the configs the weights in weights/ were
        // trained with (a changed base would break "reproduce the weights with this config").
        // weights/ycbv ran its first 60 epochs with synth-ycbv-fitted.json and was resumed
        // with synth-ycbv-smooth.json (its run config is the one it ended with).
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        for (config, weights) in [
            ("synth-lm", "synth-lm"),
            ("synth-lmo", "synth-lmo"),
            ("synth-ycbv-smooth", "ycbv"),
        ] {
            let cfg = RunConfig::load(&root.join(format!("configs/{config}.json")), &[]).unwrap();
            let shipped = RunConfig::load(
                &root.join(format!("weights/{weights}/run_config.json")),
                &[],
            )
            .unwrap();
            assert_eq!(
                cfg, shipped,
                "configs/{config}.json vs weights/{weights}/run_config.json"
            );
        }
    }

    /// A fresh folder of config files `(name, JSON)`.
    fn config_dir(tag: &str, files: &[(&str, serde_json::Value)]) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("bipose-extends-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("sub")).unwrap();
        for (name, v) in files {
            std::fs::write(dir.join(name), v.to_string()).unwrap();
        }
        dir
    }

    #[test]
    fn extends_merges_the_file_over_its_base_then_the_sets() {
        let base: serde_json::Value = serde_json::from_str(&demo_json()).unwrap();
        let dir = config_dir(
            "merge",
            &[
                ("base.json", base.clone()),
                // Two levels, the middle one in a sub-folder: paths are relative to each file.
                (
                    "sub/mid.json",
                    serde_json::json!({"extends": "../base.json", "name": "mid",
                        "model": {"overrides": {"n_points": 64}},
                        "train": {"lr_milestones": [[0, 1.0]], "seed": 7}}),
                ),
                (
                    "top.json",
                    serde_json::json!({"extends": "sub/mid.json", "name": "top",
                        "model": {"overrides": {"loss": {"loss_points": 32}}}}),
                ),
            ],
        );
        let top = RunConfig::load(&dir.join("top.json"), &["train.epochs=5".into()]).unwrap();
        let mut want = RunConfig::from_json(&demo_json(), Path::new("t.json"), &[]).unwrap();
        want.name = "top".into();
        want.train.epochs = 5;
        want.train.seed = 7;
        // Arrays are replaced, not merged.
        want.train.lr_milestones = vec![(0, 1.0)];
        want.model.overrides = serde_json::from_value(
            serde_json::json!({"n_points": 64, "loss": {"loss_points": 32}}),
        )
        .unwrap();
        assert_eq!(top, want);
        // The generator config of a run config is taken after its `extends` is resolved.
        let text = std::fs::read_to_string(dir.join("top.json")).unwrap();
        let synth =
            crate::dataset::synth_config_from_json(&text, &dir.join("top.json"), &[]).unwrap();
        assert_eq!(Some(synth), want.dataset.synth);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn bad_extends_name_the_file() {
        let dir = config_dir(
            "bad",
            &[
                (
                    "a.json",
                    serde_json::json!({"extends": "b.json", "name": "a"}),
                ),
                (
                    "b.json",
                    serde_json::json!({"extends": "a.json", "name": "b"}),
                ),
                ("num.json", serde_json::json!({"extends": 3})),
                ("gone.json", serde_json::json!({"extends": "missing.json"})),
                ("self.json", serde_json::json!({"extends": "./self.json"})),
            ],
        );
        let err = |f: &str| RunConfig::load(&dir.join(f), &[]).unwrap_err().to_string();
        let e = err("a.json");
        assert!(
            e.contains("cycle") && e.contains("a.json") && e.contains("b.json"),
            "{e}"
        );
        let e = err("self.json");
        assert!(e.contains("cycle") && e.contains("self.json"), "{e}");
        let e = err("num.json");
        assert!(e.contains("num.json") && e.contains("a string"), "{e}");
        let e = err("gone.json");
        assert!(e.contains("missing.json"), "{e}");
        // A chain one longer than allowed.
        let mut files = vec![(
            "c0.json".to_string(),
            serde_json::from_str(&demo_json()).unwrap(),
        )];
        for i in 1..=crate::overrides::MAX_EXTENDS + 1 {
            files.push((
                format!("c{i}.json"),
                serde_json::json!({"extends": format!("c{}.json", i - 1)}),
            ));
        }
        let refs: Vec<(&str, serde_json::Value)> =
            files.iter().map(|(n, v)| (n.as_str(), v.clone())).collect();
        let dir2 = config_dir("long", &refs);
        let max = crate::overrides::MAX_EXTENDS;
        assert!(RunConfig::load(&dir2.join(format!("c{max}.json")), &[]).is_ok());
        let e = RunConfig::load(&dir2.join(format!("c{}.json", max + 1)), &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("in a row"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
        let _ = std::fs::remove_dir_all(&dir2);
    }

    #[test]
    fn set_reaches_nested_keys_and_model_overrides() {
        let c = RunConfig::from_json(
            &demo_json(),
            Path::new("t.json"),
            &[
                "train.epochs=5".into(),
                "model.n_points=64".into(),
                "model.loss.loss_points=32".into(),
            ],
        )
        .unwrap();
        assert_eq!(c.train.epochs, 5);
        let m = c.model_config(&[3, 4]).unwrap();
        assert_eq!(m.n_points, 64);
        assert_eq!(m.loss.loss_points, 32);
        assert_eq!(m.object_ids, vec![3, 4]);
        assert!((c.schedule().lr_at(1) - 3e-4).abs() < 1e-9);
    }

    #[test]
    fn warmup_ramps_the_first_steps_then_follows_the_schedule() {
        let c = RunConfig::from_json(
            &demo_json(),
            Path::new("t.json"),
            &["train.warmup_steps=4".into()],
        )
        .unwrap();
        assert!((c.lr_at_step(0, 0) - 0.25e-3).abs() < 1e-9);
        assert!((c.lr_at_step(0, 3) - 1e-3).abs() < 1e-9);
        assert!((c.lr_at_step(1, 10) - 3e-4).abs() < 1e-9);
        let off = RunConfig::from_json(&demo_json(), Path::new("t.json"), &[]).unwrap();
        assert_eq!(off.train.warmup_steps, 0);
        assert!((off.lr_at_step(0, 0) - 1e-3).abs() < 1e-9);
    }

    #[test]
    fn unknown_and_out_of_range_keys_are_named() {
        let e = RunConfig::from_json(
            &demo_json(),
            Path::new("t.json"),
            &["train.epochz=5".into()],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("epochz"), "{e}");
        let e = RunConfig::from_json(&demo_json(), Path::new("t.json"), &["train.lr=2".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("train.lr"), "{e}");
        let e = RunConfig::from_json(
            &demo_json(),
            Path::new("t.json"),
            &["model.crop_size=30".into()],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("crop_size"), "{e}");
        let e = RunConfig::from_json(
            &demo_json(),
            Path::new("t.json"),
            &["dataset.synth.test_per_objekt=3".into()],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("dataset.synth.test_per_objekt"), "{e}");
        let e = RunConfig::from_json(
            &demo_json(),
            Path::new("t.json"),
            &["model.preset=huge".into()],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("model.preset"), "{e}");
    }
}
