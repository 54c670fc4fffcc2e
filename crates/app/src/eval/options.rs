//! What `bipose eval` is asked to do: the options, the dataset argument and root, the
//! pose-step edits (`--set pose.KEY=VALUE`) and the default output folder.

use crate::dataset::{open_real, MaskKind, OpenOptions};
use crate::error::{AppError, AppResult};
use crate::masks::MaskProvider;
use crate::run_config::RunConfig;
use bipose_data::DatasetSource;
use bipose_data::YcbSymmetric;
use bipose_model::config::PoseConfig;
use std::path::{Path, PathBuf};

/// Which dataset `--dataset` names.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DatasetArg {
    /// A known dataset: `linemod`, `occ-linemod` or `ycbv` (root from `--root`,
    /// `$BIPOSE_DATA/<name>` or the checkpoint run's config).
    Named(String),
    /// `bop:<dir>`: any BOP dataset at a folder.
    Bop(PathBuf),
}

impl DatasetArg {
    /// Parses `linemod|occ-linemod|ycbv|bop:<dir>`; `lmo` is an alias of `occ-linemod`, as in the
    /// README.
    pub fn parse(s: &str) -> AppResult<Self> {
        if let Some(d) = s.strip_prefix("bop:") {
            return Ok(Self::Bop(PathBuf::from(d)));
        }
        match s {
            "linemod" | "occ-linemod" | "ycbv" => Ok(Self::Named(s.to_string())),
            "lmo" => Ok(Self::Named("occ-linemod".into())),
            other => Err(AppError::Input {
                what: "--dataset".into(),
                detail: format!(
                    "`{other}`: expected linemod, occ-linemod (or lmo), ycbv or bop:<dir>"
                ),
            }),
        }
    }

    /// The BOP name of a known dataset (`lm`, `lmo`, `ycbv`), for the symmetric-object table.
    pub fn bop_name(&self) -> Option<&'static str> {
        match self {
            Self::Named(n) if n == "linemod" => Some("lm"),
            Self::Named(n) if n == "occ-linemod" => Some("lmo"),
            Self::Named(n) if n == "ycbv" => Some("ycbv"),
            _ => None,
        }
    }
}

/// What `bipose eval` was asked to do.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// The dataset.
    pub dataset: DatasetArg,
    /// `--root`.
    pub root: Option<PathBuf>,
    /// Estimate with this checkpoint (run folder or checkpoint folder).
    pub checkpoint: Option<PathBuf>,
    /// Or score this BOP19 results CSV.
    pub results: Option<PathBuf>,
    /// Score every GT instance instead of the BOP19 targets.
    pub all_instances: bool,
    /// The split (`test`).
    pub split: String,
    /// Output folder.
    pub out: PathBuf,
    /// Score at most this many GT instances (the first ones in scene / image order).
    pub limit: Option<usize>,
    /// Score only these object ids (empty = all).
    pub objects: Vec<u32>,
    /// Refine every network estimate with ICP ([`bipose_model::estimate::register`]), whatever the
    /// checkpoint's `pose.icp` says.
    pub icp: bool,
    /// `KEY=VALUE` edits of the checkpoint's pose-step config (`pose.fusion=cluster`,
    /// `pose.icp=false`, ...); the network itself cannot be changed here.
    pub pose_sets: Vec<String>,
    /// Masks, frame lists and the symmetric set.
    pub data: EvalData,
}

/// The data-side choices of an evaluation (all default to the layout's protocol).
#[derive(Debug, Clone, Default)]
pub struct EvalData {
    /// Predicted masks instead of the layout's (`--masks`); `None` = the layout's masks.
    pub masks: Option<std::sync::Arc<dyn MaskProvider>>,
    /// YCB-Video: the frame list to score (`--keyframes keyframe.txt`).
    pub keyframes: Option<PathBuf>,
    /// YCB-Video: the symmetric classes of the tables (`--ycb-symmetric`).
    pub ycb_symmetric: YcbSymmetric,
}

/// Opens the dataset of an evaluation through the front door.
pub fn open_eval_source(opts: &EvalOptions, root: &Path) -> AppResult<DatasetSource> {
    open_real(
        root,
        &OpenOptions {
            name: opts.dataset.bop_name().map(str::to_string),
            test_split: Some(opts.split.clone()),
            full_masks: false,
            test_list: opts.data.keyframes.clone(),
            ycb_symmetric: opts.data.ycb_symmetric,
        },
    )
}

/// The dataset root of an evaluation: `bop:<dir>`, else `--root`, `$BIPOSE_DATA/<name>`, or the
/// dataset root in the checkpoint run's `run_config.json`.
pub fn eval_root(opts: &EvalOptions) -> AppResult<PathBuf> {
    let name = match &opts.dataset {
        DatasetArg::Bop(d) => {
            return if d.is_dir() {
                Ok(d.clone())
            } else {
                Err(AppError::Input {
                    what: "--dataset".into(),
                    detail: format!("bop:{}: no such folder", d.display()),
                })
            };
        }
        DatasetArg::Named(n) => n.clone(),
    };
    let run_cfg = opts.checkpoint.as_ref().and_then(|c| {
        [
            c.join(crate::run_dir::RUN_CONFIG_FILE),
            c.join("..").join(crate::run_dir::RUN_CONFIG_FILE),
        ]
        .into_iter()
        .find(|p| p.is_file())
    });
    let cfg_root = run_cfg
        .and_then(|p| crate::run_dir::read_json::<RunConfig>(&p).ok())
        .and_then(|c| c.dataset.root);
    let dcfg = crate::dataset::DatasetConfig {
        name,
        bop_name: None,
        root: cfg_root,
        kind: crate::dataset::DatasetKind::Real,
        train_splits: vec!["train".into()],
        test_split: opts.split.clone(),
        objects: vec![],
        mask: MaskKind::Visib,
        val_every: 0,
        min_visib_fract: 0.0,
        augment: None,
        ycb_symmetric: opts.data.ycb_symmetric,
        synth: None,
        frame_reuse: 1,
        render_window: false,
        real_mix: None,
        object_weights: Default::default(),
    };
    crate::dataset::resolve_root(&dcfg, opts.root.as_deref())
}

/// `bipose eval`'s BOP19 switch. Kept apart from [`EvalOptions`] so that callers that build
/// the options field by field keep compiling; [`run`](super::run) uses the default (on).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BopArOptions {
    /// Compute the BOP19 AR (`--no-bop-ar` turns it off). Needs `test_targets_bop19.json`.
    pub enabled: bool,
}

impl Default for BopArOptions {
    fn default() -> Self {
        Self { enabled: true }
    }
}

/// The pose-step config with `KEY=VALUE` edits applied (`pose.fusion=cluster` or `fusion=cluster`).
pub fn edit_pose_config(pose: &PoseConfig, sets: &[String]) -> AppResult<PoseConfig> {
    if sets.is_empty() {
        return Ok(*pose);
    }
    let mut v = serde_json::json!({ "pose": pose });
    for s in sets {
        let s = s.trim();
        let full = if s.starts_with("pose.") {
            s.to_string()
        } else {
            format!("pose.{s}")
        };
        let key = full.split('=').next().unwrap_or_default().to_string();
        let field = key.trim_start_matches("pose.");
        if v["pose"].get(field).is_none() {
            return Err(AppError::Set {
                assignment: s.to_string(),
                detail: format!(
                    "unknown key `{key}`: eval can only change the pose step; known keys: {}",
                    pose_keys(pose).join(", ")
                ),
            });
        }
        crate::overrides::apply_set(&mut v, &full)?;
        // Each value is checked as it is applied, so the error names its assignment.
        serde_json::from_value::<PoseConfig>(v["pose"].clone()).map_err(|e| {
            crate::overrides::blame_set(
                &full,
                AppError::Json {
                    path: "--set".into(),
                    detail: e.to_string(),
                },
            )
        })?;
    }
    let out: PoseConfig =
        serde_json::from_value(v["pose"].take()).map_err(|e| AppError::Config {
            key: "--set".into(),
            detail: e.to_string(),
        })?;
    // Choosing how registration starts while it is off would silently run the network alone.
    let sets_init = sets.iter().any(|s| {
        s.trim()
            .trim_start_matches("pose.")
            .starts_with("icp_init=")
    });
    if sets_init && !out.icp {
        return Err(AppError::Config {
            key: "--set pose.icp_init".into(),
            detail: "chooses how registration starts, but registration is off (pose.icp = false): \
                     add --set pose.icp=true"
                .into(),
        });
    }
    Ok(out)
}

fn pose_keys(pose: &PoseConfig) -> Vec<String> {
    match serde_json::to_value(pose) {
        Ok(serde_json::Value::Object(m)) => m.keys().map(|k| format!("pose.{k}")).collect(),
        _ => Vec::new(),
    }
}

/// The default output folder of an evaluation: `runs/eval-<dataset>` (under the current folder).
pub fn default_out(dataset: &DatasetArg) -> PathBuf {
    match dataset {
        DatasetArg::Named(n) => PathBuf::from(format!("runs/eval-{n}")),
        DatasetArg::Bop(d) => PathBuf::from(format!(
            "runs/eval-{}",
            d.file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| "bop".into())
        )),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// The default output lands under `runs/`, which git ignores (no untracked folder).
    #[test]
    fn default_out_is_under_runs() {
        assert_eq!(
            default_out(&DatasetArg::Named("ycbv".into())),
            PathBuf::from("runs/eval-ycbv")
        );
        assert_eq!(
            default_out(&DatasetArg::Bop(PathBuf::from("out/synth-lmo-val"))),
            PathBuf::from("runs/eval-synth-lmo-val")
        );
        let ignore =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../.gitignore"))
                .unwrap();
        assert!(ignore.lines().any(|l| l.trim() == "/runs"), "{ignore}");
    }

    #[test]
    fn dataset_names_parse() {
        assert_eq!(
            DatasetArg::parse("occ-linemod").unwrap().bop_name(),
            Some("lmo")
        );
        assert_eq!(
            DatasetArg::parse("lmo").unwrap(),
            DatasetArg::parse("occ-linemod").unwrap(),
            "lmo is the README's alias of occ-linemod"
        );
        assert_eq!(
            DatasetArg::parse("bop:/x/y").unwrap(),
            DatasetArg::Bop(PathBuf::from("/x/y"))
        );
        assert!(DatasetArg::parse("coco")
            .unwrap_err()
            .to_string()
            .contains("--dataset"));
    }

    #[test]
    fn setting_icp_init_with_registration_off_is_refused() {
        let mut pose = bipose_model::ModelConfig::tiny().pose;
        pose.icp = false;
        let e = edit_pose_config(&pose, &["pose.icp_init=centroid".into()]).unwrap_err();
        assert!(e.to_string().contains("pose.icp=true"), "{e}");
        let ok = edit_pose_config(
            &pose,
            &["pose.icp=true".into(), "pose.icp_init=seeded".into()],
        )
        .unwrap();
        assert!(ok.icp && ok.icp_init == bipose_model::config::IcpInit::Seeded);
        // Turning registration off on a checkpoint that registers from seeds is fine.
        pose.icp = true;
        pose.icp_init = bipose_model::config::IcpInit::Seeded;
        assert!(
            !edit_pose_config(&pose, &["pose.icp=false".into()])
                .unwrap()
                .icp
        );
    }

    #[test]
    fn pose_sets_change_only_the_pose_step() {
        let base = bipose_model::config::ModelConfig::tiny().pose;
        let sets = ["pose.fusion=cluster".to_string(), "icp=true".to_string()];
        let p = edit_pose_config(&base, &sets).unwrap();
        assert_eq!(p.fusion, bipose_pose::Fusion::Cluster { angle_deg: 10.0 });
        assert!(p.icp && !base.icp);
        assert_eq!(p.num_fps, base.num_fps);
        let e = edit_pose_config(&base, &["pose.widths=3".to_string()])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("pose.widths") && e.contains("pose.fusion"),
            "{e}"
        );
        let e = edit_pose_config(&base, &["pose.fusion=blend".to_string()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("blend"), "{e}");
    }
}
