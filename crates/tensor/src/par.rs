//! Size-gated rayon parallelism for elementwise kernels.
//!
//! Elementwise work runs on the rayon pool only when it touches at least [`PAR_MIN_ELEMS`]
//! elements; below that the scheduling overhead outweighs the gain.

use ndarray::{Dimension, NdProducer, Zip};

/// Elementwise kernels with at least this many elements run in parallel.
pub const PAR_MIN_ELEMS: usize = 1 << 15;

/// `Zip` of three producers, parallel above the threshold.
pub(crate) fn zip3<P1, P2, P3, D, F>(z: Zip<(P1, P2, P3), D>, len: usize, f: F)
where
    D: Dimension,
    P1: NdProducer<Dim = D> + Send,
    P2: NdProducer<Dim = D> + Send,
    P3: NdProducer<Dim = D> + Send,
    P1::Item: Send,
    P2::Item: Send,
    P3::Item: Send,
    F: Fn(P1::Item, P2::Item, P3::Item) + Sync + Send,
{
    if len >= PAR_MIN_ELEMS && rayon::current_num_threads() > 1 {
        z.par_for_each(f);
    } else {
        z.for_each(f);
    }
}

/// `Zip` of four producers, parallel above the threshold.
pub(crate) fn zip4<P1, P2, P3, P4, D, F>(z: Zip<(P1, P2, P3, P4), D>, len: usize, f: F)
where
    D: Dimension,
    P1: NdProducer<Dim = D> + Send,
    P2: NdProducer<Dim = D> + Send,
    P3: NdProducer<Dim = D> + Send,
    P4: NdProducer<Dim = D> + Send,
    P1::Item: Send,
    P2::Item: Send,
    P3::Item: Send,
    P4::Item: Send,
    F: Fn(P1::Item, P2::Item, P3::Item, P4::Item) + Sync + Send,
{
    if len >= PAR_MIN_ELEMS && rayon::current_num_threads() > 1 {
        z.par_for_each(f);
    } else {
        z.for_each(f);
    }
}

/// `Zip` of two producers, parallel above the threshold.
pub(crate) fn zip2<P1, P2, D, F>(z: Zip<(P1, P2), D>, len: usize, f: F)
where
    D: Dimension,
    P1: NdProducer<Dim = D> + Send,
    P2: NdProducer<Dim = D> + Send,
    P1::Item: Send,
    P2::Item: Send,
    F: Fn(P1::Item, P2::Item) + Sync + Send,
{
    if len >= PAR_MIN_ELEMS && rayon::current_num_threads() > 1 {
        z.par_for_each(f);
    } else {
        z.for_each(f);
    }
}

/// `f` applied to every element into a new array (each element written once, no zero fill),
/// parallel above the threshold. The result is in standard layout (copied only if the inputs were not).
pub(crate) fn map1(x: &crate::Array, f: impl Fn(f32) -> f32 + Sync + Send) -> crate::Array {
    let z = Zip::from(x);
    (if x.len() >= PAR_MIN_ELEMS && rayon::current_num_threads() > 1 {
        z.par_map_collect(|&v| f(v))
    } else {
        z.map_collect(|&v| f(v))
    })
    .pipe_standard()
}

/// `f(a, b)` elementwise into a new array (same shapes), parallel above the threshold.
pub(crate) fn map2(
    a: &crate::Array,
    b: &crate::Array,
    f: impl Fn(f32, f32) -> f32 + Sync + Send,
) -> crate::Array {
    let z = Zip::from(a).and(b);
    (if a.len() >= PAR_MIN_ELEMS && rayon::current_num_threads() > 1 {
        z.par_map_collect(|&p, &q| f(p, q))
    } else {
        z.map_collect(|&p, &q| f(p, q))
    })
    .pipe_standard()
}

/// `f(a, b, c)` elementwise into a new array (same shapes), parallel above the threshold.
pub(crate) fn map3(
    a: &crate::Array,
    b: &crate::Array,
    c: &crate::Array,
    f: impl Fn(f32, f32, f32) -> f32 + Sync + Send,
) -> crate::Array {
    let z = Zip::from(a).and(b).and(c);
    (if a.len() >= PAR_MIN_ELEMS && rayon::current_num_threads() > 1 {
        z.par_map_collect(|&p, &q, &r| f(p, q, r))
    } else {
        z.map_collect(|&p, &q, &r| f(p, q, r))
    })
    .pipe_standard()
}

/// Converts to standard layout when needed (a no-op for the usual standard-layout inputs).
trait PipeStandard {
    fn pipe_standard(self) -> Self;
}

impl PipeStandard for crate::Array {
    fn pipe_standard(self) -> Self {
        if self.is_standard_layout() {
            self
        } else {
            self.as_standard_layout().into_owned()
        }
    }
}
