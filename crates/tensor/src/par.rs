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
