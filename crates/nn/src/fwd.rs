//! The forward context: the tape being recorded and the parameter values it reads.

use bipose_tensor::{Graph, ParamId, ParamStore, Var};

/// Borrowed pair (graph, parameters) passed to every `forward`.
///
/// One `Fwd` per sample per thread: the `Graph` is not `Sync`, the `ParamStore` is shared.
#[derive(Clone, Copy)]
pub struct Fwd<'g> {
    /// The tape the forward pass is recorded on.
    pub graph: &'g Graph,
    /// The parameter values.
    pub store: &'g ParamStore,
}

impl<'g> Fwd<'g> {
    /// Pairs a graph with a parameter store.
    pub fn new(graph: &'g Graph, store: &'g ParamStore) -> Self {
        Self { graph, store }
    }

    /// The parameter `id` as a leaf of the graph (its gradient is reported per `ParamId`).
    pub fn param(&self, id: ParamId) -> Var<'g> {
        self.graph.param(self.store, id)
    }

    /// A constant leaf (no gradient).
    pub fn constant(&self, value: bipose_tensor::Array) -> Var<'g> {
        self.graph.constant(value)
    }
}
