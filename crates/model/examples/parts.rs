//! Scratch: time the parts of the forward pass (no_grad).
use bipose_model::synthetic::{object, pose, sample};
use bipose_model::{ModelConfig, ModelInput, Network, SceneInput};
use bipose_nn::{gather_rows, Fwd, Input};
use bipose_tensor::{seeded_rng, Graph, ParamStore};
use std::time::Instant;
fn main() {
    let preset = std::env::args().nth(1).unwrap_or("cpu".into());
    let cfg = ModelConfig::preset(&preset).unwrap();
    let mut store = ParamStore::new();
    let net = Network::new(&cfg, &mut store, &mut seeded_rng(0)).unwrap();
    let obj = object(1, cfg.n_points, 1);
    let s = sample(&cfg, &obj, &pose([0.3, -0.2, 0.5], [0.01, -0.02, 0.7]), 2);
    let scene = SceneInput::from_sample(&cfg, &s).unwrap();
    let model = ModelInput::from_object(&cfg, &obj).unwrap();
    for _ in 0..3 {
        let g = Graph::no_grad();
        let f = Fwd::new(&g, &store);
        let t = Instant::now();
        let mut lap = |name: &str| { eprint!("{name} {:.1}  ", t.elapsed().as_secs_f64() * 1e3); };
        let rgb = g.constant(scene.rgb.clone());
        let xs = g.constant(scene.geo.clone());
        let map = net.cnn.forward(&f, rgb).unwrap();
        lap("cnn");
        let emb = gather_rows(map, &scene.choose).unwrap();
        let f_s = net.scene_encoder.forward(&f, xs, emb).unwrap();
        lap("enc");
        let ms = net.encode_model(&f, &model).unwrap();
        lap("model");
        let psn = net.psn.as_ref().unwrap();
        let sl = psn.scene.local(&f, xs).unwrap();
        let a = psn.scene.finish(&f, sl.pre, ms.psn.unwrap().global).unwrap();
        let b = psn.model.finish(&f, ms.psn.unwrap().pre, sl.global).unwrap();
        lap("psn");
        let m = net.attention.as_ref().unwrap().forward(&f, a, b).unwrap();
        lap("att");
        let g1 = net.glob_s.forward(&f, f_s).unwrap().mean_axes(&[0], true).unwrap();
        lap("glob");
        let pre = net.head_s2m.first(&f, cfg.n_points, &[Input::Points(f_s), Input::Broadcast(g1), Input::Points(m)], true).unwrap();
        lap("head1");
        let _o = net.head_s2m.finish(&f, pre, 0).unwrap();
        lap("head_rest");
        eprintln!();
    }
}
