//! Network tests: shapes per preset, the golden parameter names of `tiny`, the fast path against
//! the paper-literal concatenation, the switches and their exact parameter counts, and
//! checkpoint round trips.
#![allow(clippy::unwrap_used)]

mod common;

use bipose_attention::Temperature;
use bipose_model::config::{AttentionMode, AttentionSource, ModelConfig, SymmetricTargets};
use bipose_model::{checkpoint, ModelCache, ModelInput, Network, SceneInput};
use bipose_nn::Fwd;
use bipose_tensor::{seeded_rng, Array, Graph, ParamStore};

fn build(cfg: &ModelConfig) -> (Network, ParamStore) {
    let mut store = ParamStore::new();
    let mut rng = seeded_rng(7);
    let net = Network::new(cfg, &mut store, &mut rng).unwrap();
    (net, store)
}

fn max_abs_diff(a: &Array, b: &Array) -> f32 {
    assert_eq!(a.shape(), b.shape());
    a.iter()
        .zip(b.iter())
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

/// Runs a full forward pass and returns the six outputs (and the attention) as arrays.
fn outputs(net: &Network, store: &ParamStore, cfg: &ModelConfig) -> Vec<Array> {
    let obj = common::object(cfg.object_ids[0], cfg.n_points, 1);
    let gt = common::pose([0.3, -0.2, 0.5], [0.01, -0.02, 0.7]);
    let s = common::sample(cfg, &obj, &gt, 2);
    let scene = SceneInput::from_sample(cfg, &s).unwrap();
    let model = ModelInput::from_object(cfg, &obj).unwrap();
    let g = Graph::no_grad();
    let f = Fwd::new(&g, store);
    let o = net.forward_full(&f, &scene, &model, 0).unwrap();
    let mut v = vec![o.s2m_xyz, o.s2m_nrm, o.quat, o.trans, o.m2s_xyz, o.m2s_nrm]
        .into_iter()
        .map(|x| (*x.value()).clone())
        .collect::<Vec<_>>();
    if let Some(a) = o.attention {
        v.push((*a.value()).clone());
    }
    v
}

fn check_shapes(cfg: &ModelConfig) {
    let (net, store) = build(cfg);
    let o = outputs(&net, &store, cfg);
    let n = cfg.n_points;
    let want = [
        vec![n, 3],
        vec![n, 3],
        vec![n, 4],
        vec![n, 3],
        vec![n, 3],
        vec![n, 3],
        vec![n, n],
    ];
    assert_eq!(o.len(), 7);
    for (a, w) in o.iter().zip(want.iter()) {
        assert_eq!(a.shape(), w.as_slice());
        assert!(a.iter().all(|v| v.is_finite()));
    }
    // Unit normals and quaternions.
    for idx in [1, 2, 5] {
        for row in o[idx].outer_iter() {
            approx::assert_abs_diff_eq!(
                row.iter().map(|v| v * v).sum::<f32>().sqrt(),
                1.0,
                epsilon = 1e-4
            );
        }
    }
}

#[test]
fn tiny_output_shapes() {
    check_shapes(&ModelConfig::tiny());
}

#[test]
fn cpu_output_shapes() {
    check_shapes(&ModelConfig::cpu());
}

/// The paper preset (N = 1000, crop 128): about 0.5 s with `--release`.
#[test]
fn paper_output_shapes() {
    check_shapes(&ModelConfig::paper());
}

/// The checkpoint format: renaming a layer must be a deliberate change of this list.
#[test]
fn tiny_parameter_names_are_golden() {
    let (_, store) = build(&ModelConfig::tiny());
    let mut want: Vec<String> = Vec::new();
    let wb = |p: &str, want: &mut Vec<String>| {
        want.push(format!("{p}.weight"));
        want.push(format!("{p}.bias"));
    };
    wb("cnn.stem", &mut want);
    wb("cnn.stem_norm", &mut want);
    for s in ["stage1", "stage2"] {
        if s == "stage2" {
            wb("cnn.down_norm", &mut want);
            wb("cnn.down", &mut want);
        }
        wb(&format!("cnn.{s}.0.dw"), &mut want);
        wb(&format!("cnn.{s}.0.norm"), &mut want);
        wb(&format!("cnn.{s}.0.pw1"), &mut want);
        wb(&format!("cnn.{s}.0.pw2"), &mut want);
        want.push(format!("cnn.{s}.0.gamma"));
    }
    wb("cnn.dec1", &mut want);
    wb("cnn.dec2", &mut want);
    for e in ["scene_encoder", "model_encoder"] {
        for l in ["geo1", "geo2", "col1", "col2", "glob1", "glob2", "fuse"] {
            wb(&format!("{e}.{l}"), &mut want);
        }
    }
    for b in ["scene", "model"] {
        for l in ["l1", "l2", "l3", "l4", "l5", "out"] {
            wb(&format!("psn.{b}.{l}"), &mut want);
        }
    }
    for gname in ["glob_s", "glob_p", "glob_m"] {
        wb(&format!("{gname}.0"), &mut want);
        wb(&format!("{gname}.1"), &mut want);
    }
    for h in ["head_s2m", "head_reg", "head_m2s"] {
        for l in ["l1", "l2", "l3", "l4"] {
            wb(&format!("{h}.{l}"), &mut want);
        }
    }
    let mut got = store.names();
    got.sort();
    want.sort();
    assert_eq!(got, want);
}

/// Parameter count of the tiny preset from its sizes, written out independently of the code.
#[test]
fn tiny_parameter_count_from_sizes() {
    let c = ModelConfig::tiny();
    let (_, store) = build(&c);
    let lin = |i: usize, o: usize| i * o + o;
    let cc = c.cnn;
    let block = |ch: usize| ch * 49 + ch + 2 * ch + lin(ch, 4 * ch) + lin(4 * ch, ch) + ch;
    let cnn = lin(3 * 16, cc.c1)
        + 2 * cc.c1
        + block(cc.c1)
        + 2 * cc.c1
        + lin(cc.c1 * 4, cc.c2)
        + block(cc.c2)
        + lin((cc.c1 + cc.c2) * 9, cc.c1)
        + lin(cc.c1 * 9, cc.emb);
    let enc = |e: bipose_nn::PointNetFusionConfig| {
        lin(6, e.w1)
            + lin(e.col_in, e.w1)
            + 2 * lin(e.w1, e.w2)
            + lin(2 * e.w2, e.w3)
            + lin(e.w3, e.w4)
            + lin(2 * e.w1 + 2 * e.w2 + e.w4, e.out)
    };
    let p = c.attention.psn;
    let psn = 2
        * (lin(6, p.l1)
            + lin(p.l1, p.l2)
            + lin(p.l1 + p.l2, p.l3)
            + lin(p.l3, p.l4)
            + lin(p.l4, p.l5)
            + lin(p.l1 + p.l2 + p.l3 + 2 * p.l5, p.out));
    let g = c.global;
    let (fs, fm) = (c.scene_encoder.out, c.model_encoder.out);
    let globs = lin(fs, g.g1[0])
        + lin(g.g1[0], g.g1[1])
        + lin(fs, g.gp[0])
        + lin(g.gp[0], g.gp[1])
        + lin(fm, g.g2[0])
        + lin(g.g2[0], g.g2[1]);
    let [h1, h2, h3] = c.heads.hidden;
    let head = |i: usize, k: usize| {
        lin(i, h1) + lin(h1, h2) + lin(h2, h3) + lin(h3, c.object_ids.len() * k)
    };
    let n = c.n_points;
    let heads =
        head(fs + g.g1[1] + n, 6) + head(fs + g.g2[1] + g.gp[1] + n, 7) + head(fm + g.gp[1] + n, 6);
    let tau = 0; // tiny keeps the paper's fixed τ
    assert_eq!(
        store.num_scalars(),
        cnn + enc(c.scene_encoder) + enc(c.model_encoder) + psn + globs + heads + tau
    );
}

#[test]
fn switches_change_parameter_count_exactly() {
    let base = ModelConfig::tiny();
    let count = |c: &ModelConfig| build(c).1.num_scalars();
    let n0 = count(&base);
    let n = base.n_points;
    let h1 = base.heads.hidden[0];
    let p = base.attention.psn;
    let lin = |i: usize, o: usize| i * o + o;
    let psn_params = 2
        * (lin(6, p.l1)
            + lin(p.l1, p.l2)
            + lin(p.l1 + p.l2, p.l3)
            + lin(p.l3, p.l4)
            + lin(p.l4, p.l5)
            + lin(p.l1 + p.l2 + p.l3 + 2 * p.l5, p.out));

    // Attention off for regression: the regression head loses N input columns.
    let mut c = base.clone();
    c.attention.for_regression = false;
    assert_eq!(count(&c), n0 - n * h1);
    // Off for matching: both matching heads lose N columns.
    let mut c = base.clone();
    c.attention.for_matching = false;
    assert_eq!(count(&c), n0 - 2 * n * h1);
    // Weighted features: N columns become 6 + D in the three heads.
    let mut c = base.clone();
    c.attention.mode = AttentionMode::Weighted;
    let d = base.model_encoder.out;
    assert_eq!(
        count(&c) as i64,
        n0 as i64 + 3 * (6 + d as i64 - n as i64) * h1 as i64
    );
    // GCCN-style: no PSN.
    let mut c = base.clone();
    c.attention.source = AttentionSource::Gccn;
    assert_eq!(count(&c), n0 - psn_params);
    // No attention at all: no PSN and no attention columns.
    let mut c = base.clone();
    c.attention.source = AttentionSource::None;
    assert_eq!(count(&c), n0 - psn_params - 3 * n * h1);
    // Learnable τ: one scalar, log τ.
    let mut c = base.clone();
    c.attention.map.temperature = Temperature::Learnable { init: 0.1 };
    assert_eq!(count(&c), n0 + 1);
    // PPF terms change the target only.
    let mut c = base.clone();
    c.ppf.use_d = false;
    c.ppf.use_theta = false;
    assert_eq!(count(&c), n0);
}

/// The largest difference over every output between the fast path (broadcast vectors as
/// per-sample biases) and the paper-literal concatenation, with the same weights.
fn fast_minus_literal(net: &Network, store: &ParamStore, cfg: &ModelConfig) -> f32 {
    let fast = outputs(net, store, cfg);
    let mut lit_cfg = cfg.clone();
    lit_cfg.broadcast_as_bias = false;
    let mut lit_net = net.clone();
    lit_net.cfg = lit_cfg.clone();
    let lit = outputs(&lit_net, store, &lit_cfg);
    fast.iter()
        .zip(lit.iter())
        .map(|(a, b)| max_abs_diff(a, b))
        .fold(0.0, f32::max)
}

#[test]
fn fast_path_equals_paper_literal_concatenation() {
    for mode in [AttentionMode::Rows, AttentionMode::Weighted] {
        let mut cfg = ModelConfig::tiny();
        cfg.attention.mode = mode;
        let (net, store) = build(&cfg);
        let d = fast_minus_literal(&net, &store, &cfg);
        assert!(d < 1e-4, "{mode:?}: {d}");
    }
}

#[test]
fn cached_model_side_equals_full_forward() {
    let cfg = ModelConfig::tiny();
    let (net, store) = build(&cfg);
    let obj = common::object(cfg.object_ids[1], cfg.n_points, 3);
    let s = common::sample(
        &cfg,
        &obj,
        &common::pose([0.1, 0.2, 0.3], [0.0, 0.0, 0.5]),
        4,
    );
    let scene = SceneInput::from_sample(&cfg, &s).unwrap();
    let model = ModelInput::from_object(&cfg, &obj).unwrap();
    let cache = ModelCache::build(&net, &store, obj.obj_id, &model).unwrap();
    let g = Graph::no_grad();
    let f = Fwd::new(&g, &store);
    let full = net.forward_full(&f, &scene, &model, 1).unwrap();
    let side = cache.side(&f);
    let cached = net.forward(&f, &scene, &side, 1).unwrap();
    assert!(max_abs_diff(&full.trans.value(), &cached.trans.value()) < 1e-6);
    assert!(max_abs_diff(&full.m2s_xyz.value(), &cached.m2s_xyz.value()) < 1e-6);
    // A different class selects different output rows.
    let other = net.forward(&f, &scene, &side, 0).unwrap();
    assert!(max_abs_diff(&other.m2s_xyz.value(), &cached.m2s_xyz.value()) > 1e-6);
    assert!(net.forward(&f, &scene, &side, 2).is_err());
}

#[test]
fn every_switch_runs_a_training_step() {
    let base = ModelConfig::tiny();
    let mut variants = Vec::new();
    for source in [
        AttentionSource::Psn,
        AttentionSource::Gccn,
        AttentionSource::None,
    ] {
        for mode in [AttentionMode::Rows, AttentionMode::Weighted] {
            let mut c = base.clone();
            c.attention.source = source;
            c.attention.mode = mode;
            variants.push(c);
        }
    }
    let mut c = base.clone();
    c.attention.for_matching = false;
    variants.push(c);
    let mut c = base.clone();
    c.attention.for_regression = false;
    variants.push(c);
    let mut c = base.clone();
    c.attention.map.temperature = Temperature::Learnable { init: 0.1 };
    variants.push(c);
    for (k, flag) in ["d", "theta_d", "theta"].iter().enumerate() {
        let mut c = base.clone();
        match k {
            0 => c.ppf.use_d = false,
            1 => c.ppf.use_theta_d = false,
            _ => c.ppf.use_theta = false,
        }
        let _ = flag;
        variants.push(c);
    }
    let obj = common::object(base.object_ids[0], base.n_points, 5);
    for cfg in &variants {
        let (net, store) = build(cfg);
        let s = common::sample(
            cfg,
            &obj,
            &common::pose([0.4, 0.1, -0.3], [0.02, 0.01, 0.6]),
            6,
        );
        let item = bipose_model::TrainItem {
            sample: &s,
            model: &obj,
            symmetries: &[],
        };
        let out = bipose_model::train_step(&net, &store, &[item], 0).unwrap();
        let lb = out.losses[0];
        assert!(lb.total.is_finite() && lb.total > 0.0);
        assert_eq!(
            lb.att > 0.0,
            cfg.attention.source != AttentionSource::None,
            "{:?}",
            cfg.attention
        );
        assert!(out.grads.is_finite());
        assert!(out.grads.global_norm() > 0.0);
    }
}

#[test]
fn checkpoint_round_trip_gives_identical_outputs() {
    let cfg = ModelConfig::tiny();
    let (net, store) = build(&cfg);
    let dir = std::env::temp_dir().join(format!("bipose_ckpt_test_{}", std::process::id()));
    let state = checkpoint::TrainState {
        epochs_done: 3,
        global_step: 30,
        best_val_ad_pct: Some(12.5),
        best_epoch: Some(2),
        seed: 7,
        partial_epoch: None,
    };
    let obj = common::object(cfg.object_ids[0], cfg.n_points, 5);
    let mut adam = bipose_tensor::Adam::new(bipose_tensor::AdamConfig::default());
    checkpoint::save(
        &dir,
        &net,
        &store,
        Some(&adam),
        std::slice::from_ref(&obj),
        Some(&state),
    )
    .unwrap();
    let loaded = checkpoint::load(&dir).unwrap();
    assert_eq!(loaded.net.cfg, cfg);
    assert_eq!(
        loaded
            .metadata
            .get("bipose.epochs_done")
            .map(String::as_str),
        Some("3")
    );
    assert_eq!(loaded.state.as_ref(), Some(&state));
    let back = &loaded.objects[&obj.obj_id];
    assert_eq!(
        (&back.points, &back.normals, &back.colors),
        (&obj.points, &obj.normals, &obj.colors)
    );
    assert!(checkpoint::load_optimizer(&dir, &loaded.store, &mut adam).unwrap());
    // Saving again replaces the folder whole and leaves no temporary sibling.
    checkpoint::save(&dir, &net, &store, None, std::slice::from_ref(&obj), None).unwrap();
    assert!(checkpoint::load(&dir).unwrap().state.is_none());
    assert!(!dir.join(checkpoint::OPTIMIZER_FILE).exists());
    let a = outputs(&net, &store, &cfg);
    let b = outputs(&loaded.net, &loaded.store, &cfg);
    for (x, y) in a.iter().zip(b.iter()) {
        assert!(max_abs_diff(x, y) == 0.0);
    }
    assert!(!checkpoint::load_optimizer(&dir, &loaded.store, &mut adam).unwrap());
    // A checkpoint of another preset does not load into this layout.
    let other = ModelConfig {
        object_ids: vec![1, 2, 3],
        ..cfg.clone()
    };
    let (onet, ostore) = build(&other);
    let dir2 = dir.join("other");
    checkpoint::save(&dir2, &onet, &ostore, None, &[], None).unwrap();
    std::fs::copy(
        dir.join(checkpoint::CONFIG_FILE),
        dir2.join(checkpoint::CONFIG_FILE),
    )
    .unwrap();
    assert!(checkpoint::load(&dir2).is_err());
    std::fs::remove_dir_all(&dir).ok();
}

/// Found with the `checkpoint` fuzz target's binary (RELIABILITY.md §1, 2026-12-18): a
/// `config.json` with `scene_encoder.w1 = 10¹²` or `heads.hidden = [100000, 100000, 128]`
/// made `checkpoint::load` abort the process ("memory allocation of 24000000000000 bytes
/// failed") while building the network. Now `VarBuilder::get` refuses parameters past
/// `MAX_PARAM_ELEMENTS`, so the load is an error naming the parameter.
#[test]
fn configs_describing_huge_networks_are_errors_not_aborts() {
    let cfg = ModelConfig::tiny();
    let (net, store) = build(&cfg);
    let dir = std::env::temp_dir().join(format!("bipose_ckpt_huge_{}", std::process::id()));
    checkpoint::save(&dir, &net, &store, None, &[], None).unwrap();
    let mut wide = cfg.clone();
    wide.scene_encoder.w1 = 1_000_000_000_000;
    let mut deep = cfg.clone();
    deep.heads.hidden = [100_000, 100_000, 128];
    for (what, bad) in [("w1", wide), ("hidden", deep)] {
        let e = Network::new(&bad, &mut ParamStore::new(), &mut seeded_rng(0))
            .err()
            .unwrap_or_else(|| panic!("{what}: built"))
            .to_string();
        assert!(e.contains("MAX_PARAM_ELEMENTS"), "{what}: {e}");
        std::fs::write(dir.join(checkpoint::CONFIG_FILE), bad.to_json()).unwrap();
        let e = checkpoint::load(&dir).err().expect("refused").to_string();
        assert!(e.contains("MAX_PARAM_ELEMENTS"), "{what}: {e}");
    }
    // The largest preset is far inside the budget.
    let (_, paper) = build(&ModelConfig::paper());
    let n: usize = paper.iter().map(|(_, _, v)| v.len()).sum();
    assert!(
        n * 8 < bipose_tensor::init::MAX_PARAM_ELEMENTS,
        "paper: {n} parameters"
    );
    eprintln!("paper preset: {n} parameter values");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn symmetric_objects_switch_to_adds_and_pseudo_targets() {
    let cfg = ModelConfig::tiny();
    let (net, store) = build(&cfg);
    let mut obj = common::object(cfg.object_ids[0], cfg.n_points, 8);
    obj.symmetric = true;
    let mut s = common::sample(
        &cfg,
        &obj,
        &common::pose([0.2, 0.3, 0.1], [0.0, 0.0, 0.6]),
        9,
    );
    s.symmetric = true;
    let flip =
        *nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), std::f64::consts::PI)
            .matrix();
    let syms = [bipose_geom::symmetry::SymmetryTransform {
        r: flip,
        t: nalgebra::Vector3::zeros(),
    }];
    let mut losses = Vec::new();
    for (epoch, rule) in [
        (0, SymmetricTargets::SelfPose),
        (1, SymmetricTargets::SelfPose),
        (1, SymmetricTargets::NearestSymmetry),
    ] {
        let mut c = cfg.clone();
        c.loss.symmetric_targets = rule;
        let mut n2 = net.clone();
        n2.cfg = c;
        let item = bipose_model::TrainItem {
            sample: &s,
            model: &obj,
            symmetries: &syms,
        };
        let out = bipose_model::train_step(&n2, &store, &[item], epoch).unwrap();
        assert!(out.grads.is_finite());
        losses.push(out.losses[0]);
    }
    // ADD-S (nearest GT point) never exceeds ADD for the same prediction.
    assert!(losses[1].pose <= losses[0].pose + 1e-6, "{:?}", losses);
    assert!(
        losses[1].pose < losses[0].pose * 0.99,
        "ADD-S should be strictly smaller here: {:?}",
        losses
    );
    // Epoch 1 uses the network's own pose for the correspondence targets, so L_s changes.
    assert!((losses[1].s2m - losses[0].s2m).abs() > 1e-6);
    assert!(losses[2].total.is_finite());
}

/// `attention.psn_input = invariant`: the attention map does not change when the scene cloud is
/// rotated and moved (the geometry input's does), the cached model side and the paper-literal
/// path agree with the full fast forward, and `psn.in_dim` must match.
#[test]
fn invariant_psn_input_gives_a_pose_independent_map() {
    use bipose_attention::{PsnInput, INVARIANT_DIM};
    let attention = |cfg: &ModelConfig, net: &Network, store: &ParamStore, rotate: bool| {
        let obj = common::object(cfg.object_ids[0], cfg.n_points, 1);
        let s = common::sample(
            cfg,
            &obj,
            &common::pose([0.3, -0.2, 0.5], [0.0, 0.0, 0.7]),
            2,
        );
        let mut scene = SceneInput::from_sample(cfg, &s).unwrap();
        if rotate {
            // 90° about z, then a shift: points and normals.
            for mut row in scene.geo.rows_mut() {
                let (x, y, nx, ny) = (row[0], row[1], row[3], row[4]);
                row[0] = -y + 0.05;
                row[1] = x - 0.02;
                row[2] += 0.03;
                row[3] = -ny;
                row[4] = nx;
            }
        }
        let model = ModelInput::from_object(cfg, &obj).unwrap();
        let g = Graph::no_grad();
        let f = Fwd::new(&g, store);
        let full = net.forward_full(&f, &scene, &model, 0).unwrap();
        let cache = ModelCache::build(net, store, obj.obj_id, &model).unwrap();
        let cached = net.forward(&f, &scene, &cache.side(&f), 0).unwrap();
        let a = (*full.attention.unwrap().value()).clone();
        assert!(max_abs_diff(&a, &cached.attention.unwrap().value()) < 1e-6);
        a
    };
    let mut geo_cfg = ModelConfig::tiny();
    geo_cfg.attention.source = AttentionSource::Psn;
    let mut inv_cfg = geo_cfg.clone();
    inv_cfg.attention.psn_input = PsnInput::Invariant;
    // The default in_dim (6) is refused, naming the key.
    let msg = inv_cfg.validate().unwrap_err().to_string();
    assert!(msg.contains("attention.psn.in_dim"), "{msg}");
    inv_cfg.attention.psn.in_dim = INVARIANT_DIM;
    inv_cfg.validate().unwrap();

    let (net, store) = build(&inv_cfg);
    let a = attention(&inv_cfg, &net, &store, false);
    let b = attention(&inv_cfg, &net, &store, true);
    assert!(max_abs_diff(&a, &b) < 1e-4, "{}", max_abs_diff(&a, &b));
    let (gnet, gstore) = build(&geo_cfg);
    let a = attention(&geo_cfg, &gnet, &gstore, false);
    let b = attention(&geo_cfg, &gnet, &gstore, true);
    assert!(
        max_abs_diff(&a, &b) > 1e-4,
        "the geometry map should depend on the pose"
    );

    let d = fast_minus_literal(&net, &store, &inv_cfg);
    assert!(d < 1e-4, "{d}");
}
