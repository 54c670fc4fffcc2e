//! Parameter initialisation and hierarchical parameter names.
//!
//! * Kaiming-uniform with `a = sqrt(5)` (PyTorch's default for `Linear`/`Conv`):
//!   `gain = sqrt(2 / (1 + a²)) = sqrt(1/3)`, `bound = gain * sqrt(3 / fan_in) = 1 / sqrt(fan_in)`,
//!   weights `~ U(-bound, bound)`; PyTorch draws the bias from the same bound.
//! * Normal: Box–Muller, `z = sqrt(-2 ln u1) cos(2π u2)`, scaled by `std`.
//!
//! All draws come from a [`ChaCha8Rng`], so the same seed gives the same numbers on every platform.
//!
//! ```
//! use bipose_tensor::{seeded_rng, Init, ParamStore, VarBuilder};
//! let mut store = ParamStore::new();
//! let mut rng = seeded_rng(7);
//! let mut vb = VarBuilder::new(&mut store, &mut rng);
//! let id = vb.pp("enc").pp("conv1").get("weight", &[4, 3], Init::KaimingUniform { fan_in: 3 }).unwrap();
//! assert_eq!(store.name(id), "enc.conv1.weight");
//! assert!(store.value(id).iter().all(|w| w.abs() <= 1.0 / 3f32.sqrt()));
//! ```

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::{Array, ParamId, ParamStore, Result, TensorError};

/// A ChaCha8 generator from a 64-bit seed.
pub fn seeded_rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// How to fill a new parameter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Init {
    /// `U(-1/sqrt(fan_in), 1/sqrt(fan_in))` (PyTorch `kaiming_uniform_(a=sqrt(5))`; also its bias init).
    KaimingUniform {
        /// Input fan (`in_channels * kh * kw` for a conv, `in_features` for a linear layer).
        fan_in: usize,
    },
    /// `U(lo, hi)`.
    Uniform {
        /// Lower bound.
        lo: f32,
        /// Upper bound.
        hi: f32,
    },
    /// `N(0, std²)`.
    Normal {
        /// Standard deviation.
        std: f32,
    },
    /// Every element equal to the constant.
    Const(f32),
    /// All zeros.
    Zeros,
    /// All ones.
    Ones,
}

impl Init {
    /// Draws an array of `shape` from `rng`.
    pub fn sample(&self, shape: &[usize], rng: &mut ChaCha8Rng) -> Result<Array> {
        let n = elements(shape).ok_or_else(|| TensorError::Invalid {
            op: "Init::sample",
            detail: format!("shape {shape:?}: the element count overflows usize"),
        })?;
        let data: Vec<f32> = match *self {
            Init::KaimingUniform { fan_in } => {
                if fan_in == 0 {
                    return Err(TensorError::Invalid {
                        op: "Init::KaimingUniform",
                        detail: "fan_in must be > 0".into(),
                    });
                }
                let b = 1.0 / (fan_in as f32).sqrt();
                (0..n).map(|_| rng.random_range(-b..b)).collect()
            }
            Init::Uniform { lo, hi } => {
                if lo.partial_cmp(&hi) != Some(std::cmp::Ordering::Less) {
                    return Err(TensorError::Invalid {
                        op: "Init::Uniform",
                        detail: format!("need lo < hi, got lo={lo} hi={hi}"),
                    });
                }
                (0..n).map(|_| rng.random_range(lo..hi)).collect()
            }
            Init::Normal { std } => (0..n)
                .map(|_| {
                    let u1: f32 = 1.0 - rng.random::<f32>(); // (0, 1]
                    let u2: f32 = rng.random::<f32>();
                    std * (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
                })
                .collect(),
            Init::Const(c) => vec![c; n],
            Init::Zeros => vec![0.0; n],
            Init::Ones => vec![1.0; n],
        };
        Array::from_shape_vec(shape.to_vec(), data).map_err(|e| TensorError::Invalid {
            op: "Init::sample",
            detail: e.to_string(),
        })
    }
}

/// Most `f32` values that the parameters built by one [`VarBuilder`] store may hold
/// together: 2²⁸ (1 GiB), about 14 times the `paper` network (19.5 M values). A config that
/// describes a larger network (for instance a corrupt or hostile checkpoint `config.json`) is
/// then an error naming the parameter, not an allocation of what it claims.
pub const MAX_PARAM_ELEMENTS: usize = 1 << 28;

/// The number of elements of `shape`, `None` when it overflows `usize`.
fn elements(shape: &[usize]) -> Option<usize> {
    shape.iter().try_fold(1usize, |n, &d| n.checked_mul(d))
}

/// Builds parameters under hierarchical dotted names (`vb.pp("a").pp("b").get("weight", ..)` →
/// `"a.b.weight"`), drawing initial values from a shared seeded RNG.
pub struct VarBuilder<'a> {
    store: &'a mut ParamStore,
    rng: &'a mut ChaCha8Rng,
    prefix: String,
}

impl<'a> VarBuilder<'a> {
    /// A root builder (empty prefix).
    pub fn new(store: &'a mut ParamStore, rng: &'a mut ChaCha8Rng) -> Self {
        Self {
            store,
            rng,
            prefix: String::new(),
        }
    }

    /// A child builder whose prefix is `self.prefix + "." + name`.
    pub fn pp(&mut self, name: &str) -> VarBuilder<'_> {
        VarBuilder {
            prefix: self.full(name),
            store: self.store,
            rng: self.rng,
        }
    }

    fn full(&self, name: &str) -> String {
        if self.prefix.is_empty() {
            name.to_string()
        } else {
            format!("{}.{}", self.prefix, name)
        }
    }

    /// Creates parameter `prefix.name` of `shape` filled by `init`; `Err` if it already exists,
    /// or if the store would then hold more than [`MAX_PARAM_ELEMENTS`] values (checked before
    /// anything is allocated).
    pub fn get(&mut self, name: &str, shape: &[usize], init: Init) -> Result<ParamId> {
        let full = self.full(name);
        if self.store.id(&full).is_some() {
            return Err(TensorError::DuplicateParam { name: full });
        }
        let held: usize = self.store.iter().map(|(_, _, v)| v.len()).sum();
        if elements(shape).is_none_or(|n| n > MAX_PARAM_ELEMENTS.saturating_sub(held)) {
            return Err(TensorError::Invalid {
                op: "VarBuilder::get",
                detail: format!(
                    "parameter {full} of shape {shape:?} would take the parameters past \
                     {MAX_PARAM_ELEMENTS} values (bipose_tensor::init::MAX_PARAM_ELEMENTS; \
                     {held} held already)"
                ),
            });
        }
        let value = init.sample(shape, self.rng)?;
        self.store.add(&full, value)
    }

    /// The current dotted prefix (empty at the root).
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// Read access to the store being filled.
    pub fn store(&self) -> &ParamStore {
        self.store
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn parameters_beyond_the_budget_are_errors_before_allocating() {
        let mut store = ParamStore::new();
        let mut rng = seeded_rng(1);
        let mut vb = VarBuilder::new(&mut store, &mut rng);
        vb.get("small", &[4, 3], Init::Zeros).unwrap();
        // 2⁴⁰ values (4 TiB), and a shape whose element count overflows usize: both refused
        // without an allocation (the fuzz target `checkpoint` aborted on such configs).
        for shape in [vec![1 << 20, 1 << 20], vec![usize::MAX, 2]] {
            let e = vb.get("big", &shape, Init::Zeros).unwrap_err().to_string();
            assert!(e.contains("big") && e.contains("MAX_PARAM_ELEMENTS"), "{e}");
        }
        // the budget counts what the store holds already
        let e = vb
            .get("fill", &[MAX_PARAM_ELEMENTS - 11], Init::Zeros)
            .unwrap_err()
            .to_string();
        assert!(e.contains("12 held already"), "{e}");
        assert_eq!(store.len(), 1, "nothing was added");
        assert!(Init::Zeros.sample(&[usize::MAX, 2], &mut rng).is_err());
    }

    #[test]
    fn same_seed_same_numbers_and_bounds() {
        let a = Init::KaimingUniform { fan_in: 16 }
            .sample(&[8, 16], &mut seeded_rng(3))
            .unwrap();
        let b = Init::KaimingUniform { fan_in: 16 }
            .sample(&[8, 16], &mut seeded_rng(3))
            .unwrap();
        let c = Init::KaimingUniform { fan_in: 16 }
            .sample(&[8, 16], &mut seeded_rng(4))
            .unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert!(a.iter().all(|x| x.abs() <= 0.25));
        // Uniform variance is bound²/3 = 1/48; 128 samples give a loose check.
        let var = a.iter().map(|x| x * x).sum::<f32>() / a.len() as f32;
        assert!((var - 1.0 / 48.0).abs() < 0.01, "var {var}");
    }

    #[test]
    fn normal_has_requested_std() {
        let a = Init::Normal { std: 2.0 }
            .sample(&[4000], &mut seeded_rng(1))
            .unwrap();
        let mean = a.mean().unwrap();
        let std = (a.mapv(|x| (x - mean) * (x - mean)).mean().unwrap()).sqrt();
        assert!(mean.abs() < 0.15 && (std - 2.0).abs() < 0.1, "{mean} {std}");
    }

    #[test]
    fn builder_paths() {
        let mut store = ParamStore::new();
        let mut rng = seeded_rng(0);
        let mut vb = VarBuilder::new(&mut store, &mut rng);
        {
            let mut enc = vb.pp("enc");
            assert_eq!(enc.prefix(), "enc");
            enc.pp("l1").get("weight", &[2, 2], Init::Ones).unwrap();
            assert!(enc.pp("l1").get("weight", &[2, 2], Init::Ones).is_err());
        }
        vb.get("tau", &[1], Init::Const(0.1)).unwrap();
        assert_eq!(
            store.names(),
            vec!["enc.l1.weight".to_string(), "tau".to_string()]
        );
    }
}
