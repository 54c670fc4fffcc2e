//! Scratch: overfit diagnostics.
use bipose_model::synthetic::{object, pose, sample};
use bipose_model::{sample_loss, train_step, ModelConfig, Network, TrainItem};
use bipose_nn::Fwd;
use bipose_tensor::{seeded_rng, Adam, AdamConfig, Graph, ParamStore};
fn main() {
    let cfg = ModelConfig::tiny();
    let mut store = ParamStore::new();
    let net = Network::new(&cfg, &mut store, &mut seeded_rng(3)).unwrap();
    let objs = [object(1, cfg.n_points, 10), object(2, cfg.n_points, 11)];
    let poses = [pose([0.3, -0.4, 0.2], [0.02, -0.01, 0.55]), pose([-1.0, 0.5, 2.0], [-0.03, 0.02, 0.7]), pose([2.2, 0.1, -0.7], [0.0, 0.03, 0.6]), pose([0.9, -1.3, 0.4], [0.01, 0.0, 0.8])];
    let samples: Vec<_> = poses.iter().enumerate().map(|(k, p)| sample(&cfg, &objs[k % 2], p, 100 + k as u64)).collect();
    let items: Vec<TrainItem<'_>> = samples.iter().enumerate().map(|(k, s)| TrainItem { sample: s, model: &objs[k % 2], symmetries: &[] }).collect();
    let lr: f32 = std::env::args().nth(1).and_then(|v| v.parse().ok()).unwrap_or(2e-3);
    let steps: usize = std::env::args().nth(2).and_then(|v| v.parse().ok()).unwrap_or(400);
    let mut adam = Adam::new(AdamConfig::default());
    let t = std::time::Instant::now();
    for step in 0..steps {
        let out = train_step(&net, &store, &items, 0).unwrap();
        adam.step(&mut store, &out.grads, lr).unwrap();
        if step % 50 == 0 || step + 1 == steps {
            let g = Graph::no_grad();
            let f = Fwd::new(&g, &store);
            let (_, lb, o) = sample_loss(&net, &f, &items[0], 0).unwrap();
            let tg = bipose_model::targets::centred_gt(&samples[0]).unwrap();
            let x = o.s2m_xyz.value();
            let rt = tg.cam_r_model.transpose();
            let mut e = 0.0;
            for i in 0..cfg.n_points {
                let p = nalgebra::Vector3::new(samples[0].scene_points[[i, 0]] as f64, samples[0].scene_points[[i, 1]] as f64, samples[0].scene_points[[i, 2]] as f64);
                let y = rt * (p - tg.cam_t_model);
                e += ((x[[i, 0]] as f64 - y.x).powi(2) + (x[[i, 1]] as f64 - y.y).powi(2) + (x[[i, 2]] as f64 - y.z).powi(2)).sqrt();
            }
            eprintln!("{step} {:.1}s total {:.4} s2m-xyz(sample0) {:.4} {:?}", t.elapsed().as_secs_f64(), out.total().total, e / cfg.n_points as f64, lb);
        }
    }
}
