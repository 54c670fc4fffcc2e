//! Parameter initialisation rules shared by the layers.
//!
//! PyTorch's default for `Conv1d`/`Conv2d`/`Linear` (Kaiming-uniform with `a = √5`) reduces to
//! `U(−1/√fan_in, 1/√fan_in)` for the weight and the same bound for the bias, with
//! `fan_in = in_channels / groups · kernel_h · kernel_w`. The layers here use exactly that bound.

use bipose_tensor::Init;

/// `U(−1/√fan_in, 1/√fan_in)`, PyTorch's default for convolution and linear weights and biases.
pub fn torch_default(fan_in: usize) -> Init {
    let bound = 1.0 / (fan_in.max(1) as f32).sqrt();
    Init::Uniform {
        lo: -bound,
        hi: bound,
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn bound_is_inverse_sqrt_fan_in() {
        match torch_default(64) {
            Init::Uniform { lo, hi } => {
                assert!((hi - 0.125).abs() < 1e-7);
                assert!((lo + 0.125).abs() < 1e-7);
            }
            _ => panic!("expected a uniform init"),
        }
    }
}
