//! `bipose export-samples`: the training-sample stream of a run config, written as fixed-shape
//! safetensors shards for `python -m bipose_torch.train` (`python/bipose_torch/data.py`).
//!
//! **The stream.** Sample `i` is what `bipose train` draws at position `k = i mod P` of epoch
//! `e = ⌊i / P⌋` (`P` = `train.samples_per_epoch`, or every stored training instance once):
//! [`Source::train_sample`] with the run's seed, so renders, real frames, augmentation and the
//! real-frame mix are the training loop's. A draw the trainer would skip (an empty mask) is
//! replaced by a fresh draw for the same slot (the same seed at a position no other slot uses),
//! so every shard is full; `bipose.export.redrawn` in a shard's metadata counts them. Sample `i`
//! is a function of `(config, seed, i)` only: the same bytes whatever the shard range, the
//! number of threads or the machine.
//!
//! **The folder.** `OUT/shard-NNNNNN.safetensors` holds samples `[j·S, min((j+1)·S, N))` (`S` =
//! `--shard-size`; every shard but the last has exactly `S`):
//!
//! | tensor | shape | dtype |
//! |---|---|---|
//! | `rgb` | `[K, 3, C, C]` normalised colour crop | F32 |
//! | `points`, `normals` | `[K, N_p, 3]` scene points (camera frame minus `centroid`) and normals | F32 |
//! | `choose` | `[K, N_p]` flat crop pixel of each point | I64 |
//! | `obj_id` | `[K]` | I64 |
//! | `gt_r` | `[K, 3, 3]` model → camera rotation | F64 |
//! | `gt_t` | `[K, 3]` translation minus `centroid` | F64 |
//! | `symmetric` | `[K]` ADD-S object | U8 |
//! | `centroid` | `[K, 3]` the scene centroid, camera frame | F64 |
//! | `index` | `[K]` the stream position `i` | I64 |
//!
//! Beside them: `objects.json` (the network's model points, normals, colours per object in the
//! checkpoint format, plus `symmetries`, the 3×3 symmetry rotations the nearest-symmetry loss
//! uses), `model_config.json` (the network config with the dataset's object ids: the trainer's
//! `--config`) and `index.json` (the plan: format, seed, fingerprint, fields, every shard's file,
//! first sample and count). The PPF attention target and the other loss targets are functions of
//! these (the trainer computes them, as `bipose train` does).
//!
//! **Resume and parts.** A shard that exists is checked (format, fingerprint, first sample,
//! count, tensor shapes, length) and kept; files are written atomically (temporary file, sync,
//! rename), so a killed export leaves only complete shards. `--shard-range A..B` exports shards
//! `A..B` of the same plan, so disjoint ranges on several machines give together what one run
//! gives; `index.json`, `objects.json` and `model_config.json` are the same on every machine
//! (the plan leaves out `dataset.root`, the one path that may differ between machines).

use crate::dataset::{resolve_root, sample_seed, Source};
use crate::error::{AppError, AppResult};
use crate::run_config::RunConfig;
use crate::run_dir::{io_err, write_atomic};
use bipose_data::{DataError, Sample};
use bipose_model::checkpoint::StoredObject;
use bipose_tensor::seeded_rng;
use rand::seq::SliceRandom;
use rayon::prelude::*;
use serde_json::{json, Value};
use std::collections::{BTreeMap, HashMap};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The `format` of `index.json` and of every shard's `bipose.export.format`.
pub const FORMAT: &str = "bipose-samples/1";
/// The plan of an export.
pub const INDEX_FILE: &str = "index.json";
/// The object models (checkpoint format plus `symmetries`).
pub const OBJECTS_FILE: &str = "objects.json";
/// The network config with the dataset's object ids.
pub const MODEL_CONFIG_FILE: &str = "model_config.json";
/// Draws per slot before an export gives up on it (the first plus the redraws).
pub const MAX_DRAWS: usize = 8;
/// The first epoch of the redraw positions (far beyond any schedule, so no slot's redraw is
/// another slot's sample).
const REDRAW_EPOCH: usize = 1 << 24;

/// The file name of shard `j`.
pub fn shard_name(j: usize) -> String {
    format!("shard-{j:06}.safetensors")
}

/// Parses `--shard-range A..B` (shards `A` to `B − 1`).
pub fn parse_shard_range(s: &str) -> Result<Range<usize>, String> {
    let (a, b) = s
        .split_once("..")
        .ok_or_else(|| format!("`{s}`: expected A..B (shard indices, B exclusive), e.g. 0..8"))?;
    let num = |t: &str, which: &str| {
        t.trim()
            .parse::<usize>()
            .map_err(|e| format!("`{s}`: {which} `{t}` is not a shard index ({e})"))
    };
    let (a, b) = (num(a, "start")?, num(b, "end")?);
    if a >= b {
        return Err(format!("`{s}`: empty range (start {a} ≥ end {b})"));
    }
    Ok(a..b)
}

/// What `bipose export-samples` was asked to do.
#[derive(Debug, Clone)]
pub struct ExportOptions {
    /// The run config (with `--set` applied).
    pub config: RunConfig,
    /// `--root` (else `$BIPOSE_DATA/<name>`, else `dataset.root`).
    pub root: Option<PathBuf>,
    /// The output folder.
    pub out: PathBuf,
    /// Samples in the whole stream (all shards).
    pub samples: usize,
    /// Samples per shard.
    pub shard_size: usize,
    /// The shards this invocation writes (`None`: all).
    pub shard_range: Option<Range<usize>>,
    /// Replaces `train.seed`.
    pub seed: Option<u64>,
}

/// Progress of an export.
#[derive(Debug, Clone)]
pub enum ExportEvent {
    /// A free-form status line.
    Status(String),
    /// The shards to write are known.
    Start {
        /// Shards of the range.
        shards: usize,
        /// Of those, already complete (kept).
        kept: usize,
        /// Samples to draw.
        samples: usize,
    },
    /// Samples drawn so far in this invocation.
    Progress {
        /// Done.
        done: usize,
        /// To do.
        total: usize,
        /// Throughput so far.
        samples_per_s: f64,
    },
}

/// The outcome of an export.
#[derive(Debug, Clone)]
pub struct ExportReport {
    /// The output folder.
    pub out: PathBuf,
    /// Shards of the whole plan.
    pub shards_total: usize,
    /// The range this invocation covered.
    pub range: Range<usize>,
    /// Shards written now.
    pub shards_written: usize,
    /// Shards found complete and kept.
    pub shards_kept: usize,
    /// Samples drawn and written now.
    pub samples_written: usize,
    /// Slots whose first draw was skippable and was replaced.
    pub redrawn: usize,
    /// Wall time, seconds.
    pub seconds: f64,
    /// Samples per second of the drawing and writing (not the opening).
    pub samples_per_s: f64,
}

/// dtype, per-sample shape.
struct Field {
    name: &'static str,
    dtype: &'static str,
    shape: Vec<usize>,
}

fn fields(n: usize, crop: usize) -> Vec<Field> {
    let f = |name, dtype, shape: &[usize]| Field {
        name,
        dtype,
        shape: shape.to_vec(),
    };
    // Name order: the data order of the file.
    let mut v = vec![
        f("centroid", "F64", &[3]),
        f("choose", "I64", &[n]),
        f("gt_r", "F64", &[3, 3]),
        f("gt_t", "F64", &[3]),
        f("index", "I64", &[]),
        f("normals", "F32", &[n, 3]),
        f("obj_id", "I64", &[]),
        f("points", "F32", &[n, 3]),
        f("rgb", "F32", &[3, crop, crop]),
        f("symmetric", "U8", &[]),
    ];
    v.sort_by_key(|f| f.name);
    v
}

fn full_shape(f: &Field, k: usize) -> Vec<usize> {
    std::iter::once(k).chain(f.shape.iter().copied()).collect()
}

/// FNV-1a, 64 bits, as 16 hex digits.
fn fnv64(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// The run config as the plan records it: without `dataset.root` (and the generator's `out`),
/// which name where the data lies on one machine (parts exported on machines with other paths belong to the same plan).
fn portable(cfg: &RunConfig) -> RunConfig {
    let mut c = cfg.clone();
    c.dataset.root = None;
    if let Some(sc) = c.dataset.synth.as_mut() {
        // Replaced by the root when the source opens.
        sc.out = PathBuf::new();
    }
    c
}

/// What the samples depend on: the dataset config, the preprocessing, the epoch length, the seed.
fn fingerprint(cfg: &RunConfig, n: usize, crop: usize, per_epoch: usize) -> AppResult<String> {
    let v = json!({
        "format": FORMAT,
        "dataset": serde_json::to_value(&portable(cfg).dataset).map_err(json_err("dataset"))?,
        "n_points": n,
        "crop_size": crop,
        "samples_per_epoch": per_epoch,
        "seed": cfg.train.seed,
    });
    Ok(fnv64(v.to_string().as_bytes()))
}

fn json_err(what: &str) -> impl FnOnce(serde_json::Error) -> AppError + '_ {
    move |e| AppError::Json {
        path: PathBuf::from(what),
        detail: e.to_string(),
    }
}

/// Safetensors bytes laid out as `bipose_torch.safetensors_io.serialize` lays them out: data in
/// name order, the header's keys sorted, compact, padded with spaces to a multiple of 8.
fn serialize(
    tensors: &[(&Field, Vec<usize>, Vec<u8>)],
    meta: &BTreeMap<String, String>,
) -> Vec<u8> {
    let mut header = serde_json::Map::new();
    header.insert("__metadata__".into(), json!(meta));
    let mut off = 0usize;
    for (f, shape, bytes) in tensors {
        header.insert(
            f.name.into(),
            json!({"data_offsets": [off, off + bytes.len()], "dtype": f.dtype, "shape": shape}),
        );
        off += bytes.len();
    }
    let mut h = Value::Object(header).to_string().into_bytes();
    while !h.len().is_multiple_of(8) {
        h.push(b' ');
    }
    let mut out = Vec::with_capacity(8 + h.len() + off);
    out.extend_from_slice(&(h.len() as u64).to_le_bytes());
    out.extend_from_slice(&h);
    for (_, _, b) in tensors {
        out.extend_from_slice(b);
    }
    out
}

/// One drawn sample, ready to be written.
struct Drawn {
    sample: Sample,
    index: usize,
    redrawn: bool,
}

/// The plan shared by every part of an export.
struct Plan {
    seed: u64,
    per_epoch: usize,
    n_points: usize,
    crop: usize,
    fingerprint: String,
    samples: usize,
    shard_size: usize,
    shards: usize,
}

impl Plan {
    fn shard_samples(&self, j: usize) -> Range<usize> {
        let a = j * self.shard_size;
        a..((j + 1) * self.shard_size).min(self.samples)
    }

    fn metadata(&self, j: usize, redrawn: usize) -> BTreeMap<String, String> {
        let r = self.shard_samples(j);
        BTreeMap::from([
            ("bipose.export.format".into(), FORMAT.into()),
            ("bipose.export.fingerprint".into(), self.fingerprint.clone()),
            ("bipose.export.seed".into(), self.seed.to_string()),
            ("bipose.export.first".into(), r.start.to_string()),
            ("bipose.export.count".into(), r.len().to_string()),
            ("bipose.export.redrawn".into(), redrawn.to_string()),
        ])
    }
}

fn bad_file(path: &Path, detail: String) -> AppError {
    AppError::Input {
        what: path.display().to_string(),
        detail: format!(
            "{detail}; it is not part of this export (another config, seed, --samples or --shard-size): \
             remove it or export into another --out"
        ),
    }
}

/// Whether shard `j` at `path` is complete and belongs to `plan` (`Ok(false)`: absent).
fn check_shard(path: &Path, plan: &Plan, j: usize) -> AppResult<bool> {
    use std::io::Read;
    let mut f = match std::fs::File::open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(false),
        Err(e) => return Err(io_err(path)(e)),
    };
    let len = f.metadata().map_err(io_err(path))?.len();
    let mut n8 = [0u8; 8];
    f.read_exact(&mut n8)
        .map_err(|_| bad_file(path, "shorter than a safetensors header".into()))?;
    let n = u64::from_le_bytes(n8);
    if n > len.saturating_sub(8) || n > 1 << 24 {
        return Err(bad_file(
            path,
            format!("header length {n} beyond the file ({len} bytes)"),
        ));
    }
    let mut h = vec![0u8; n as usize];
    f.read_exact(&mut h).map_err(io_err(path))?;
    let header: Value = serde_json::from_slice(&h)
        .map_err(|e| bad_file(path, format!("header is not JSON ({e})")))?;
    let meta = &header["__metadata__"];
    let r = plan.shard_samples(j);
    for (key, want) in [
        ("bipose.export.format", FORMAT.to_string()),
        ("bipose.export.fingerprint", plan.fingerprint.clone()),
        ("bipose.export.first", r.start.to_string()),
        ("bipose.export.count", r.len().to_string()),
    ] {
        let got = meta[key].as_str().unwrap_or("(missing)");
        if got != want {
            return Err(bad_file(
                path,
                format!("metadata {key} is {got}, expected {want}"),
            ));
        }
    }
    let mut end = 0u64;
    for f in fields(plan.n_points, plan.crop) {
        let t = &header[f.name];
        let want = json!(full_shape(&f, r.len()));
        if t["dtype"] != json!(f.dtype) || t["shape"] != want {
            return Err(bad_file(
                path,
                format!(
                    "tensor {}: {} {}, expected {} {want}",
                    f.name, t["dtype"], t["shape"], f.dtype
                ),
            ));
        }
        end = end.max(t["data_offsets"][1].as_u64().unwrap_or(u64::MAX));
    }
    if 8 + n + end != len {
        return Err(bad_file(
            path,
            format!("{len} bytes, the header describes {}", 8 + n + end),
        ));
    }
    Ok(true)
}

/// Writes `bytes` to `path` unless the file holds them already; a file with other bytes is an
/// error naming its first differing top-level key (JSON).
fn write_same(path: &Path, bytes: &[u8]) -> AppResult<()> {
    match std::fs::read(path) {
        Ok(old) if old == bytes => Ok(()),
        Ok(old) => {
            let (a, b): (Value, Value) = (
                serde_json::from_slice(&old).unwrap_or(Value::Null),
                serde_json::from_slice(bytes).unwrap_or(Value::Null),
            );
            let key = match (&a, &b) {
                (Value::Object(x), Value::Object(y)) => {
                    let keys: Vec<String> = y
                        .iter()
                        .filter(|(k, v)| x.get(*k) != Some(*v))
                        .map(|(k, _)| format!("`{k}`"))
                        .collect();
                    (!keys.is_empty()).then(|| format!("{} differ", keys.join(", ")))
                }
                _ => None,
            };
            Err(bad_file(
                path,
                format!(
                    "written by another export ({})",
                    key.unwrap_or_else(|| "differs".into())
                ),
            ))
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => write_atomic(path, bytes),
        Err(e) => Err(io_err(path)(e)),
    }
}

/// The side files: `objects.json`, `model_config.json`, `index.json`.
fn side_files(opts: &ExportOptions, cfg: &RunConfig, src: &Source, plan: &Plan) -> AppResult<()> {
    let mcfg = cfg.model_config(&src.obj_ids)?;
    let mut objects = Vec::new();
    for o in &src.obj_ids {
        let mut v = serde_json::to_value(StoredObject::from_model(&src.models[o]))
            .map_err(json_err(OBJECTS_FILE))?;
        let sym: Vec<Vec<Vec<f64>>> = src.symmetries.get(o).map_or_else(Vec::new, |s| {
            s.iter()
                .map(|m| {
                    (0..3)
                        .map(|r| (0..3).map(|c| m.r[(r, c)]).collect())
                        .collect()
                })
                .collect()
        });
        v["symmetries"] = json!(sym);
        objects.push(v);
    }
    let text = serde_json::to_string_pretty(&objects).map_err(json_err(OBJECTS_FILE))?;
    write_same(&opts.out.join(OBJECTS_FILE), text.as_bytes())?;
    write_same(&opts.out.join(MODEL_CONFIG_FILE), mcfg.to_json().as_bytes())?;
    let flds: BTreeMap<&str, Value> = fields(plan.n_points, plan.crop)
        .iter()
        .map(|f| {
            (
                f.name,
                json!({"dtype": f.dtype, "shape": full_shape(f, plan.shard_size)}),
            )
        })
        .collect();
    let shards: Vec<Value> = (0..plan.shards)
        .map(|j| {
            let r = plan.shard_samples(j);
            json!({"file": shard_name(j), "first": r.start, "count": r.len()})
        })
        .collect();
    let index = json!({
        "format": FORMAT,
        "config": cfg.name,
        "seed": plan.seed,
        "fingerprint": plan.fingerprint,
        "samples": plan.samples,
        "shard_size": plan.shard_size,
        "samples_per_epoch": plan.per_epoch,
        "n_points": plan.n_points,
        "crop_size": plan.crop,
        "object_ids": src.obj_ids,
        "objects": OBJECTS_FILE,
        "model_config": MODEL_CONFIG_FILE,
        "fields": flds,
        "shards": shards,
        "run_config": serde_json::to_value(portable(cfg)).map_err(json_err(INDEX_FILE))?,
    });
    let text = serde_json::to_string_pretty(&index).map_err(json_err(INDEX_FILE))?;
    write_same(&opts.out.join(INDEX_FILE), text.as_bytes())
}

/// Stream sample `i`, redrawn at fresh positions while the draw is skippable.
fn draw(
    src: &Source,
    plan: &Plan,
    orders: &HashMap<usize, Vec<usize>>,
    i: usize,
) -> AppResult<Drawn> {
    let (epoch, k) = (i / plan.per_epoch, i % plan.per_epoch);
    let order = orders.get(&epoch).map_or(&[][..], |v| v.as_slice());
    for a in 0..MAX_DRAWS {
        let (e, kk) = if a == 0 {
            (epoch, k)
        } else {
            (REDRAW_EPOCH + i * MAX_DRAWS + a, (k + a) % plan.per_epoch)
        };
        match src.train_sample(plan.seed, e, kk, plan.per_epoch, order) {
            Ok(sample) => {
                return Ok(Drawn {
                    sample,
                    index: i,
                    redrawn: a > 0,
                })
            }
            Err(AppError::Data(DataError::EmptyMask { .. })) => continue,
            Err(e) => return Err(e),
        }
    }
    Err(AppError::Input {
        what: format!("sample {i}"),
        detail: format!("{MAX_DRAWS} draws in a row had an empty mask (check the dataset's masks)"),
    })
}

fn check_dims(d: &Drawn, plan: &Plan) -> AppResult<()> {
    let s = &d.sample;
    let (n, c) = (plan.n_points, plan.crop);
    let bad = |field: &str, got: String, want: String| {
        Err(AppError::Input {
            what: format!("sample {}", d.index),
            detail: format!("{field}: {got}, expected {want}"),
        })
    };
    if s.rgb_crop.dim() != (3, c, c) {
        return bad(
            "rgb_crop",
            format!("{:?}", s.rgb_crop.dim()),
            format!("(3, {c}, {c})"),
        );
    }
    if s.scene_points.dim() != (n, 3) || s.scene_normals.dim() != (n, 3) || s.choose.len() != n {
        return bad(
            "scene_points",
            format!(
                "{:?}, {:?}, {}",
                s.scene_points.dim(),
                s.scene_normals.dim(),
                s.choose.len()
            ),
            format!("[{n}, 3] points, normals and {n} pixel indices"),
        );
    }
    if s.gt.is_none() {
        return bad("gt", "none".into(), "a ground-truth pose".into());
    }
    Ok(())
}

/// The shard bytes of drawn samples.
fn shard_bytes(
    drawn: &[Drawn],
    plan: &Plan,
    meta: &BTreeMap<String, String>,
) -> AppResult<Vec<u8>> {
    let flds = fields(plan.n_points, plan.crop);
    let mut bufs: BTreeMap<&str, Vec<u8>> = flds.iter().map(|f| (f.name, Vec::new())).collect();
    let mut put = |name: &str, b: &[u8]| {
        if let Some(v) = bufs.get_mut(name) {
            v.extend_from_slice(b);
        }
    };
    for d in drawn {
        check_dims(d, plan)?;
        let s = &d.sample;
        let gt = bipose_model::targets::centred_gt(s)?;
        let f64s = |v: &mut Vec<u8>, xs: &[f64]| {
            xs.iter()
                .for_each(|x| v.extend_from_slice(&x.to_le_bytes()))
        };
        let f32s = |it: &mut dyn Iterator<Item = &f32>| {
            it.flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>()
        };
        let mut b = Vec::new();
        f64s(&mut b, &[s.centroid.x, s.centroid.y, s.centroid.z]);
        put("centroid", &b);
        put(
            "choose",
            &s.choose
                .iter()
                .flat_map(|&c| (c as i64).to_le_bytes())
                .collect::<Vec<u8>>(),
        );
        let r = gt.cam_r_model;
        b.clear();
        f64s(
            &mut b,
            &(0..9).map(|i| r[(i / 3, i % 3)]).collect::<Vec<f64>>(),
        );
        put("gt_r", &b);
        b.clear();
        f64s(
            &mut b,
            &[gt.cam_t_model.x, gt.cam_t_model.y, gt.cam_t_model.z],
        );
        put("gt_t", &b);
        put("index", &(d.index as i64).to_le_bytes());
        put("normals", &f32s(&mut s.scene_normals.iter()));
        put("obj_id", &i64::from(s.obj_id).to_le_bytes());
        put("points", &f32s(&mut s.scene_points.iter()));
        put("rgb", &f32s(&mut s.rgb_crop.iter()));
        put("symmetric", &[u8::from(s.symmetric)]);
    }
    let k = drawn.len();
    let tensors: Vec<(&Field, Vec<usize>, Vec<u8>)> = flds
        .iter()
        .map(|f| (f, full_shape(f, k), bufs.remove(f.name).unwrap_or_default()))
        .collect();
    Ok(serialize(&tensors, meta))
}

/// Refuses `--samples 0` and `--shard-size 0`.
fn check_sizes(opts: &ExportOptions) -> AppResult<()> {
    let input = |what: &str, detail: String| AppError::Input {
        what: what.into(),
        detail,
    };
    if opts.samples == 0 {
        return Err(input("--samples", "must be > 0".into()));
    }
    if opts.shard_size == 0 {
        return Err(input("--shard-size", "must be > 0".into()));
    }
    Ok(())
}

/// The number of shards of the export and the ones to write (`--shard-range`, all by default),
/// checked to lie inside.
fn shard_range(opts: &ExportOptions) -> AppResult<(usize, Range<usize>)> {
    let shards = opts.samples.div_ceil(opts.shard_size);
    let range = opts.shard_range.clone().unwrap_or(0..shards);
    if range.start >= range.end || range.end > shards {
        return Err(AppError::Input {
            what: "--shard-range".into(),
            detail: format!(
                "{}..{} is outside the {shards} shards of {} samples in shards of {} (0..{shards})",
                range.start, range.end, opts.samples, opts.shard_size
            ),
        });
    }
    Ok((shards, range))
}

/// The samples of one epoch: `train.samples_per_epoch`, or the dataset's stored training
/// instances when it is 0 (an error when there are none).
fn samples_per_epoch(cfg: &RunConfig, src: &Source) -> AppResult<usize> {
    let per_epoch = if cfg.train.samples_per_epoch > 0 {
        cfg.train.samples_per_epoch
    } else {
        src.train_len().unwrap_or(0)
    };
    if per_epoch == 0 {
        return Err(AppError::Config {
            key: "train.samples_per_epoch".into(),
            detail: "0 and the dataset has no stored training instances".into(),
        });
    }
    Ok(per_epoch)
}

/// The epochs' permutations of the stored instances that the samples `r` draw from, as
/// `bipose train` shuffles them; the permutations of earlier epochs are dropped.
fn update_orders(
    orders: &mut HashMap<usize, Vec<usize>>,
    src: &Source,
    plan: &Plan,
    r: &Range<usize>,
) {
    let per_epoch = plan.per_epoch;
    orders.retain(|e, _| *e >= r.start / per_epoch);
    if let Some(n) = src.train_len() {
        for e in r.start / per_epoch..=(r.end - 1) / per_epoch {
            orders.entry(e).or_insert_with(|| {
                let mut o: Vec<usize> = (0..n).collect();
                o.shuffle(&mut seeded_rng(sample_seed(plan.seed, e as u64, u64::MAX)));
                o
            });
        }
    }
}

/// Exports the shards of `opts.shard_range` (all by default); see the module doc.
pub fn run(
    opts: &ExportOptions,
    progress: &mut dyn FnMut(&ExportEvent),
) -> AppResult<ExportReport> {
    let start = Instant::now();
    check_sizes(opts)?;
    let mut cfg = opts.config.clone();
    if let Some(s) = opts.seed {
        cfg.train.seed = s;
    }
    let (shards, range) = shard_range(opts)?;
    let root = resolve_root(&cfg.dataset, opts.root.as_deref())?;
    let pre = cfg.model_config(&[])?;
    progress(&ExportEvent::Status(format!(
        "dataset {} at {}",
        cfg.dataset.name,
        root.display()
    )));
    let src = Source::open(&cfg.dataset, &root, pre.n_points, pre.crop_size, &|_, _| {})?;
    let per_epoch = samples_per_epoch(&cfg, &src)?;
    if let (Some((n, share)), Some(m)) = (src.real_mix(), &cfg.dataset.real_mix) {
        progress(&ExportEvent::Status(format!(
            "mixing in {n} real training instances of {} ({:.0} % of the samples)",
            m.root.display(),
            100.0 * share
        )));
    }
    let plan = Plan {
        seed: cfg.train.seed,
        per_epoch,
        n_points: pre.n_points,
        crop: pre.crop_size,
        fingerprint: fingerprint(&cfg, pre.n_points, pre.crop_size, per_epoch)?,
        samples: opts.samples,
        shard_size: opts.shard_size,
        shards,
    };
    std::fs::create_dir_all(&opts.out).map_err(io_err(&opts.out))?;
    side_files(opts, &cfg, &src, &plan)?;
    let mut todo = Vec::new();
    for j in range.clone() {
        if !check_shard(&opts.out.join(shard_name(j)), &plan, j)? {
            todo.push(j);
        }
    }
    let kept = range.len() - todo.len();
    let total: usize = todo.iter().map(|&j| plan.shard_samples(j).len()).sum();
    progress(&ExportEvent::Start {
        shards: range.len(),
        kept,
        samples: total,
    });
    let t0 = Instant::now();
    let chunk = (rayon::current_num_threads() * 4).max(16);
    let (mut done, mut redrawn) = (0usize, 0usize);
    let mut orders: HashMap<usize, Vec<usize>> = HashMap::new();
    for &j in &todo {
        let r = plan.shard_samples(j);
        update_orders(&mut orders, &src, &plan, &r);
        let mut drawn = Vec::with_capacity(r.len());
        let idx: Vec<usize> = r.clone().collect();
        for part in idx.chunks(chunk) {
            let got: Vec<AppResult<Drawn>> = part
                .par_iter()
                .map(|&i| draw(&src, &plan, &orders, i))
                .collect();
            for g in got {
                drawn.push(g?);
            }
            done += part.len();
            progress(&ExportEvent::Progress {
                done,
                total,
                samples_per_s: done as f64 / t0.elapsed().as_secs_f64().max(1e-9),
            });
        }
        let n_re = drawn.iter().filter(|d| d.redrawn).count();
        redrawn += n_re;
        let bytes = shard_bytes(&drawn, &plan, &plan.metadata(j, n_re))?;
        write_atomic(&opts.out.join(shard_name(j)), &bytes)?;
    }
    let secs = t0.elapsed().as_secs_f64();
    Ok(ExportReport {
        out: opts.out.clone(),
        shards_total: shards,
        range,
        shards_written: todo.len(),
        shards_kept: kept,
        samples_written: done,
        redrawn,
        seconds: start.elapsed().as_secs_f64(),
        samples_per_s: if done > 0 {
            done as f64 / secs.max(1e-9)
        } else {
            0.0
        },
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn shard_ranges_parse_and_bad_ones_say_why() {
        assert_eq!(parse_shard_range("0..8").unwrap(), 0..8);
        assert_eq!(parse_shard_range(" 3 .. 4").unwrap(), 3..4);
        assert!(parse_shard_range("4").unwrap_err().contains("A..B"));
        assert!(parse_shard_range("4..4").unwrap_err().contains("empty"));
        assert!(parse_shard_range("a..4").unwrap_err().contains("start"));
    }

    #[test]
    fn header_is_sorted_compact_and_padded() {
        let f = Field {
            name: "a",
            dtype: "U8",
            shape: vec![],
        };
        let b = serialize(
            &[(&f, vec![3], vec![1, 2, 3])],
            &BTreeMap::from([("k".to_string(), "v".to_string())]),
        );
        let n = u64::from_le_bytes(b[..8].try_into().unwrap()) as usize;
        assert_eq!(n % 8, 0);
        let h = std::str::from_utf8(&b[8..8 + n]).unwrap().trim_end();
        assert_eq!(
            h,
            r#"{"__metadata__":{"k":"v"},"a":{"data_offsets":[0,3],"dtype":"U8","shape":[3]}}"#
        );
        assert_eq!(&b[8 + n..], &[1, 2, 3]);
    }
}
