//! Writes parity fixtures for the PyTorch port (`python/bipose_torch`): a checkpoint, a few
//! preprocessed samples with the network's forward outputs, one sample's training loss and
//! gradients, and Adam updates.
//!
//! ```text
//! cargo run -p bipose-model --example export_parity -- fixture OUT_DIR \
//!     [--preset tiny|small|cpu|paper | --config FILE.json | --checkpoint DIR] [--seed S] [--samples K]
//!     [--lr LR]
//! cargo run -p bipose-model --example export_parity -- roundtrip CHECKPOINT_DIR OUT.safetensors [--lr LR]
//! ```
//!
//! `fixture` writes `OUT_DIR/checkpoint/` (the network: from `--checkpoint`, or a preset / config
//! initialised from `--seed`, saved in the checkpoint format) and `OUT_DIR/fixture.safetensors`:
//! - `s<k>.rgb [1, 3, S, S]`, `s<k>.points`, `s<k>.normals [N, 3]`, `s<k>.choose [N]`,
//!   `s<k>.model_points`, `s<k>.model_normals`, `s<k>.model_colors [N, 3]`, `s<k>.cls [1]`
//!   (indices as f32), `s<k>.gt_r [3, 3]`, `s<k>.gt_t [3]` (the centred GT pose), and the forward
//!   outputs `s<k>.out.<name>` (`s2m_xyz`, `s2m_nrm`, `quat`,
//!   `rot [N, 3, 3]`, `trans`, `m2s_xyz`, `m2s_nrm`, `attention`, `attention_logits`,
//!   `psn_in_scene`, `psn_in_model`);
//! - for the first two samples the training step's inputs `t<k>.gt_r [3, 3]`, `t<k>.gt_t [3]`
//!   (centred), `t<k>.symmetric`, `t<k>.epoch`, the losses `t<k>.loss [6]` (total, pose, s2m,
//!   m2s, att, rot) and the gradients `t<k>.grad.<param>` (sample 1 is marked symmetric and trained
//!   at epoch `symmetric_from_epoch`, the ADD-S path);
//! - `adam.lr [1]` and `adam.after.<param>`: the parameters after one fresh Adam step on the sum
//!   of both samples' gradients; with `--checkpoint` whose folder has `optimizer.safetensors`,
//!   `adam_resume.after.<param>` after one step from that state.
//!
//! `roundtrip` loads a checkpoint (names and shapes checked) and writes its weights again (and, when
//! the folder has one, its optimizer state as `OUT.optimizer.safetensors`, with Adam's config at
//! `--lr`, default 1e-3), so files written by another tool can be compared byte for byte with the
//! originals.

use bipose_data::{ObjectModel, Sample};
use bipose_model::checkpoint;
use bipose_model::network::{ModelInput, Network, SceneInput};
use bipose_model::train_step::{sample_grads, TrainItem};
use bipose_model::{synthetic, ModelCache, ModelConfig};
use bipose_nn::Fwd;
use bipose_tensor::{seeded_rng, Adam, AdamConfig, Array, Graph, ParamGrads, ParamStore};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

type BoxErr = Box<dyn std::error::Error>;

fn arr(shape: &[usize], v: Vec<f32>) -> Result<Array, BoxErr> {
    Ok(Array::from_shape_vec(shape.to_vec(), v)?)
}

struct Args {
    cmd: String,
    pos: Vec<String>,
    preset: Option<String>,
    config: Option<PathBuf>,
    checkpoint: Option<PathBuf>,
    seed: u64,
    samples: usize,
    lr: f32,
}

fn parse() -> Result<Args, BoxErr> {
    let mut it = std::env::args().skip(1);
    let cmd = it
        .next()
        .ok_or("usage: export_parity fixture|roundtrip ...")?;
    let mut a = Args {
        cmd,
        pos: Vec::new(),
        preset: None,
        config: None,
        checkpoint: None,
        seed: 0,
        samples: 2,
        lr: 1e-3,
    };
    while let Some(x) = it.next() {
        let mut val = || it.next().ok_or(format!("{x} needs a value"));
        match x.as_str() {
            "--preset" => a.preset = Some(val()?),
            "--config" => a.config = Some(val()?.into()),
            "--checkpoint" => a.checkpoint = Some(val()?.into()),
            "--seed" => a.seed = val()?.parse()?,
            "--samples" => a.samples = val()?.parse()?,
            "--lr" => a.lr = val()?.parse()?,
            _ => a.pos.push(x),
        }
    }
    Ok(a)
}

/// The network, its parameters and the objects to use as model inputs.
fn network(a: &Args) -> Result<(Network, ParamStore, Vec<ObjectModel>), BoxErr> {
    if let Some(dir) = &a.checkpoint {
        let l = checkpoint::load(dir)?;
        let objs = l.objects.values().cloned().collect();
        return Ok((l.net, l.store, objs));
    }
    let cfg = match (&a.config, &a.preset) {
        (Some(p), _) => ModelConfig::load(p)?,
        (None, Some(n)) => ModelConfig::preset(n)?,
        (None, None) => ModelConfig::tiny(),
    };
    let mut store = ParamStore::new();
    let net = Network::new(&cfg, &mut store, &mut seeded_rng(a.seed))?;
    let objs = cfg
        .object_ids
        .iter()
        .enumerate()
        .map(|(i, &o)| synthetic::object(o, cfg.n_points, a.seed * 100 + i as u64))
        .collect();
    Ok((net, store, objs))
}

fn put(t: &mut Vec<(String, Array)>, name: String, a: Array) {
    t.push((name, a));
}

fn rows3(a: &ndarray::Array2<f32>) -> Array {
    a.clone().into_dyn()
}

fn write(path: &Path, tensors: &[(String, Array)]) -> Result<(), BoxErr> {
    let named: Vec<(String, &Array)> = tensors.iter().map(|(n, a)| (n.clone(), a)).collect();
    let bytes = bipose_tensor::safetensors_io::serialize_named(path, &named, &BTreeMap::new())?;
    std::fs::write(path, bytes)?;
    Ok(())
}

fn grads_by_name(store: &ParamStore, g: &ParamGrads, prefix: &str, t: &mut Vec<(String, Array)>) {
    for (id, v) in g.iter() {
        put(t, format!("{prefix}{}", store.name(id)), v.clone());
    }
}

fn fixture(a: &Args) -> Result<(), BoxErr> {
    let out = PathBuf::from(a.pos.first().ok_or("fixture needs OUT_DIR")?);
    std::fs::create_dir_all(&out)?;
    let (net, mut store, objs) = network(a)?;
    let cfg = net.cfg.clone();
    checkpoint::save(&out.join("checkpoint"), &net, &store, None, &objs, None)?;
    let n = cfg.n_points;
    let mut t: Vec<(String, Array)> = Vec::new();
    let mut samples: Vec<(Sample, usize)> = Vec::new();
    for k in 0..a.samples {
        let oi = k % objs.len();
        let obj = &objs[oi];
        let gt = synthetic::pose(
            [
                0.3 + 0.7 * k as f64,
                -0.2 + 0.4 * k as f64,
                0.5 - 0.9 * k as f64,
            ],
            [0.01 * k as f64, -0.02, 0.7 + 0.05 * k as f64],
        );
        let s = synthetic::sample(&cfg, obj, &gt, a.seed * 1000 + k as u64 + 1);
        let cls = cfg.class_of(obj.obj_id)?;
        let scene = SceneInput::from_sample(&cfg, &s)?;
        let model = ModelInput::from_object(&cfg, obj)?;
        let p = format!("s{k}.");
        put(&mut t, format!("{p}rgb"), scene.rgb.clone());
        put(&mut t, format!("{p}points"), rows3(&s.scene_points));
        put(&mut t, format!("{p}normals"), rows3(&s.scene_normals));
        put(
            &mut t,
            format!("{p}choose"),
            arr(&[n], s.choose.iter().map(|&c| c as f32).collect())?,
        );
        put(&mut t, format!("{p}model_points"), rows3(&obj.points));
        put(&mut t, format!("{p}model_normals"), rows3(&obj.normals));
        put(&mut t, format!("{p}model_colors"), rows3(&obj.colors));
        put(&mut t, format!("{p}cls"), arr(&[1], vec![cls as f32])?);
        let cg = bipose_model::targets::centred_gt(&s)?;
        let r = cg.cam_r_model;
        put(
            &mut t,
            format!("{p}gt_r"),
            arr(&[3, 3], (0..9).map(|i| r[(i / 3, i % 3)] as f32).collect())?,
        );
        let ct = cg.cam_t_model;
        put(
            &mut t,
            format!("{p}gt_t"),
            arr(&[3], vec![ct.x as f32, ct.y as f32, ct.z as f32])?,
        );
        // The inference path: the per-object cache, then the scene forward.
        let cache = ModelCache::build(&net, &store, obj.obj_id, &model)?;
        let g = Graph::no_grad();
        let f = Fwd::new(&g, &store);
        let side = cache.side(&f);
        let o = net.forward(&f, &scene, &side, cls)?;
        let own = |v: bipose_tensor::Var<'_>| (*v.value()).clone();
        put(&mut t, format!("{p}out.s2m_xyz"), own(o.s2m_xyz));
        put(&mut t, format!("{p}out.s2m_nrm"), own(o.s2m_nrm));
        put(&mut t, format!("{p}out.quat"), own(o.quat));
        put(
            &mut t,
            format!("{p}out.rot"),
            own(o.rot).into_shape_with_order(vec![n, 3, 3])?,
        );
        put(&mut t, format!("{p}out.trans"), own(o.trans));
        put(&mut t, format!("{p}out.m2s_xyz"), own(o.m2s_xyz));
        put(&mut t, format!("{p}out.m2s_nrm"), own(o.m2s_nrm));
        if let (Some(m), Some(l)) = (o.attention, o.attention_logits) {
            put(&mut t, format!("{p}out.attention"), own(m));
            put(&mut t, format!("{p}out.attention_logits"), own(l));
        }
        put(&mut t, format!("{p}out.psn_in_model"), own(side.psn_in));
        if cfg.attention.psn_input == bipose_attention::PsnInput::Invariant {
            put(
                &mut t,
                format!("{p}out.psn_in_scene"),
                bipose_attention::invariant_features(&scene.geo, side.psn_scale)?,
            );
        }
        samples.push((s, oi));
    }
    // Training: sample 0 as it is at epoch 0, sample 1 as a symmetric object past the switch.
    let mut total = ParamGrads::default();
    for (k, (s, oi)) in samples.iter_mut().enumerate().take(2) {
        let epoch = if k == 1 {
            s.symmetric = true;
            cfg.loss.symmetric_from_epoch
        } else {
            0
        };
        let item = TrainItem {
            sample: s,
            model: &objs[*oi],
            symmetries: &[],
        };
        let (lb, _, g) = sample_grads(&net, &store, &item, epoch)?;
        let gt = bipose_model::targets::centred_gt(s)?;
        let p = format!("t{k}.");
        let r = gt.cam_r_model;
        put(
            &mut t,
            format!("{p}gt_r"),
            arr(&[3, 3], (0..9).map(|i| r[(i / 3, i % 3)] as f32).collect())?,
        );
        let tt = gt.cam_t_model;
        put(
            &mut t,
            format!("{p}gt_t"),
            arr(&[3], vec![tt.x as f32, tt.y as f32, tt.z as f32])?,
        );
        put(
            &mut t,
            format!("{p}symmetric"),
            arr(&[1], vec![f32::from(u8::from(s.symmetric))])?,
        );
        put(&mut t, format!("{p}epoch"), arr(&[1], vec![epoch as f32])?);
        put(
            &mut t,
            format!("{p}loss"),
            arr(
                &[6],
                vec![lb.total, lb.pose, lb.s2m, lb.m2s, lb.att, lb.rot],
            )?,
        );
        grads_by_name(&store, &g, &format!("{p}grad."), &mut t);
        total.add_assign(&g);
    }
    // One fresh Adam step on the summed gradients; with `--checkpoint` and its optimizer state, one
    // resumed step too.
    let lr = a.lr;
    if let Some(dir) = &a.checkpoint {
        let mut resumed = Adam::new(AdamConfig {
            lr,
            ..AdamConfig::default()
        });
        if checkpoint::load_optimizer(dir, &store, &mut resumed)? {
            let mut s2 = store.clone();
            resumed.step(&mut s2, &total, lr)?;
            for (_, name, v) in s2.iter() {
                put(&mut t, format!("adam_resume.after.{name}"), v.clone());
            }
        }
    }
    let mut adam = Adam::new(AdamConfig {
        lr,
        ..AdamConfig::default()
    });
    adam.step(&mut store, &total, lr)?;
    put(&mut t, "adam.lr".into(), arr(&[1], vec![lr])?);
    for (_, name, v) in store.iter() {
        put(&mut t, format!("adam.after.{name}"), v.clone());
    }
    write(&out.join("fixture.safetensors"), &t)?;
    Ok(())
}

fn roundtrip(a: &Args) -> Result<(), BoxErr> {
    let (dir, out) = match a.pos.as_slice() {
        [d, o] => (PathBuf::from(d), PathBuf::from(o)),
        _ => return Err("roundtrip needs CHECKPOINT_DIR OUT.safetensors".into()),
    };
    let l = checkpoint::load(&dir)?;
    std::fs::write(&out, l.store.to_safetensors(&out, &l.metadata)?)?;
    // With an optimizer file, it must load against the network too.
    let mut adam = Adam::new(AdamConfig {
        lr: a.lr,
        ..AdamConfig::default()
    });
    if checkpoint::load_optimizer(&dir, &l.store, &mut adam)? {
        let opt = out.with_extension("optimizer.safetensors");
        std::fs::write(&opt, adam.to_safetensors(&l.store, &opt)?)?;
    }
    Ok(())
}

fn main() -> Result<(), BoxErr> {
    let a = parse()?;
    match a.cmd.as_str() {
        "fixture" => fixture(&a),
        "roundtrip" => roundtrip(&a),
        other => Err(format!("unknown command {other} (fixture, roundtrip)").into()),
    }
}
