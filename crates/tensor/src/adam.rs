//! Adam and AdamW (PyTorch `torch.optim.Adam` / `AdamW` semantics).
//!
//! For parameter `θ` with gradient `g` at its step `t` (counted per parameter):
//! * L2 weight decay (Adam, `decoupled_weight_decay = false`): `g ← g + λθ`;
//! * decoupled weight decay (AdamW): `θ ← θ (1 − lr·λ)`;
//! * `m ← β₁m + (1−β₁)g`, `v ← β₂v + (1−β₂)g²`;
//! * `θ ← θ − lr/(1−β₁ᵗ) · m / (√v / √(1−β₂ᵗ) + ε)`.
//!
//! The state (m, v, steps) is saved as safetensors (`m.<name>`, `v.<name>`, step counts in the
//! metadata) so that training resumes bit-exactly.

use std::collections::BTreeMap;
use std::path::Path;

use ndarray::Zip;

use crate::error::shape_err;
use crate::safetensors_io::{read_named, serialize_named};
use crate::{Array, ParamGrads, ParamId, ParamStore, Result, TensorError};

/// Adam hyper-parameters (`lr` is the default; [`Adam::step`] takes the scheduled one).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdamConfig {
    /// Learning rate.
    pub lr: f32,
    /// First-moment decay.
    pub beta1: f32,
    /// Second-moment decay.
    pub beta2: f32,
    /// Denominator epsilon.
    pub eps: f32,
    /// Weight decay λ.
    pub weight_decay: f32,
    /// `true` = AdamW (decoupled), `false` = L2 penalty added to the gradient.
    pub decoupled_weight_decay: bool,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self {
            lr: 1e-4,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.0,
            decoupled_weight_decay: false,
        }
    }
}

impl AdamConfig {
    /// AdamW with learning rate `lr` and decoupled weight decay `weight_decay`.
    pub fn adamw(lr: f32, weight_decay: f32) -> Self {
        Self {
            lr,
            weight_decay,
            decoupled_weight_decay: true,
            ..Self::default()
        }
    }
}

#[derive(Clone, Debug)]
struct State {
    m: Array,
    v: Array,
    steps: u64,
}

/// The optimiser: per-parameter moments, created lazily on the first gradient.
#[derive(Clone, Debug)]
pub struct Adam {
    cfg: AdamConfig,
    state: Vec<Option<State>>,
    step_count: u64,
}

impl Adam {
    /// A fresh optimiser.
    pub fn new(cfg: AdamConfig) -> Self {
        Self {
            cfg,
            state: Vec::new(),
            step_count: 0,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &AdamConfig {
        &self.cfg
    }

    /// Number of `step` calls so far.
    pub fn step_count(&self) -> u64 {
        self.step_count
    }

    /// One update of every parameter that has a gradient in `grads`, with learning rate `lr`.
    /// `Err` (and no change at all) if a gradient's shape differs from its parameter's.
    pub fn step(&mut self, store: &mut ParamStore, grads: &ParamGrads, lr: f32) -> Result<()> {
        let _timed = crate::profile::scope("adam step");
        for (id, g) in grads.iter() {
            if id.0 >= store.len() {
                return Err(TensorError::UnknownParam {
                    name: format!("#{}", id.0),
                });
            }
            if g.shape() != store.value(id).shape() {
                return Err(shape_err(
                    "Adam::step",
                    store.value(id).shape(),
                    g.shape(),
                    format!("gradient of {}", store.name(id)),
                ));
            }
        }
        if self.state.len() < store.len() {
            self.state.resize_with(store.len(), || None);
        }
        let c = self.cfg;
        for (id, g) in grads.iter() {
            let st = self.state[id.0].get_or_insert_with(|| State {
                m: Array::zeros(g.raw_dim()),
                v: Array::zeros(g.raw_dim()),
                steps: 0,
            });
            st.steps += 1;
            let t = st.steps as i32;
            let bc1 = 1.0 - (c.beta1 as f64).powi(t);
            let bc2 = 1.0 - (c.beta2 as f64).powi(t);
            let step_size = (lr as f64 / bc1) as f32;
            let bc2_sqrt = bc2.sqrt() as f32;
            let decay = if c.decoupled_weight_decay {
                1.0 - lr * c.weight_decay
            } else {
                1.0
            };
            let l2 = if c.decoupled_weight_decay {
                0.0
            } else {
                c.weight_decay
            };
            let (b1, b2, eps) = (c.beta1, c.beta2, c.eps);
            let p = store.value_mut(id);
            let n = p.len();
            crate::par::zip4(
                Zip::from(p).and(&mut st.m).and(&mut st.v).and(g),
                n,
                |p, m, v, &g| {
                    let g = g + l2 * *p;
                    *p *= decay;
                    *m = b1 * *m + (1.0 - b1) * g;
                    *v = b2 * *v + (1.0 - b2) * g * g;
                    *p -= step_size * *m / (v.sqrt() / bc2_sqrt + eps);
                },
            );
        }
        self.step_count += 1;
        Ok(())
    }

    /// m, v and the step counts (names from `store`) as safetensors bytes for the file `path`
    /// (named in errors; the caller writes the bytes, atomically).
    pub fn to_safetensors(&self, store: &ParamStore, path: &Path) -> Result<Vec<u8>> {
        let mut named = Vec::new();
        let mut steps = BTreeMap::new();
        for (i, st) in self.state.iter().enumerate() {
            if let Some(st) = st {
                if i >= store.len() {
                    return Err(TensorError::UnknownParam {
                        name: format!("#{i}"),
                    });
                }
                let name = store.name(ParamId(i));
                named.push((format!("m.{name}"), &st.m));
                named.push((format!("v.{name}"), &st.v));
                steps.insert(name.to_string(), st.steps);
            }
        }
        let mut meta = BTreeMap::new();
        meta.insert("format".to_string(), "bipose-adam-v1".to_string());
        meta.insert("step_count".to_string(), self.step_count.to_string());
        meta.insert(
            "param_steps".to_string(),
            serde_json::to_string(&steps).map_err(|e| TensorError::Format {
                path: path.to_path_buf(),
                detail: e.to_string(),
            })?,
        );
        meta.insert(
            "config".to_string(),
            format!(
                "lr={} beta1={} beta2={} eps={} weight_decay={} decoupled={}",
                self.cfg.lr,
                self.cfg.beta1,
                self.cfg.beta2,
                self.cfg.eps,
                self.cfg.weight_decay,
                self.cfg.decoupled_weight_decay
            ),
        );
        serialize_named(path, &named, &meta)
    }

    /// Loads the state saved by [`Adam::to_safetensors`]; every state tensor must name a parameter of
    /// `store` with the same shape. The configuration is kept. Nothing changes on error.
    pub fn load(&mut self, store: &ParamStore, path: &Path) -> Result<()> {
        let (mut tensors, meta) = read_named(path)?;
        let fmt = |detail: String| TensorError::Format {
            path: path.to_path_buf(),
            detail,
        };
        if meta.get("format").map(String::as_str) != Some("bipose-adam-v1") {
            return Err(fmt(format!(
                "metadata format {:?}, expected bipose-adam-v1",
                meta.get("format")
            )));
        }
        let step_count: u64 = meta
            .get("step_count")
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| fmt("missing or bad step_count".into()))?;
        let steps: BTreeMap<String, u64> =
            serde_json::from_str(meta.get("param_steps").map_or("", String::as_str))
                .map_err(|e| fmt(format!("param_steps: {e}")))?;
        let mut state: Vec<Option<State>> = (0..store.len()).map(|_| None).collect();
        for (name, &n) in &steps {
            let id = store
                .id(name)
                .ok_or_else(|| fmt(format!("state for unknown parameter {name}")))?;
            let m = tensors
                .remove(&format!("m.{name}"))
                .ok_or_else(|| fmt(format!("missing tensor m.{name}")))?;
            let v = tensors
                .remove(&format!("v.{name}"))
                .ok_or_else(|| fmt(format!("missing tensor v.{name}")))?;
            let want = store.value(id).shape();
            if m.shape() != want || v.shape() != want {
                return Err(fmt(format!(
                    "state of {name}: shapes {:?}/{:?}, parameter is {want:?}",
                    m.shape(),
                    v.shape()
                )));
            }
            state[id.0] = Some(State { m, v, steps: n });
        }
        if let Some(extra) = tensors.keys().next() {
            return Err(fmt(format!("unexpected tensor {extra}")));
        }
        self.state = state;
        self.step_count = step_count;
        Ok(())
    }
}
