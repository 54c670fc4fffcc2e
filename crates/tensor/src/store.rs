//! Named parameter storage.
//!
//! A [`ParamStore`] is an ordered list of `(name, value)` pairs; a [`ParamId`] is the index of a
//! parameter in insertion order. Values are kept as `Arc<Array>` so that a [`crate::Graph`] can use
//! them as leaves without copying; [`ParamStore::value_mut`] goes through `Arc::make_mut`, which
//! copies only if a graph still holds the value.

use std::collections::HashMap;
use std::sync::Arc;

use crate::{Array, Result, TensorError};

/// Index of a parameter in a [`ParamStore`] (insertion order).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ParamId(pub usize);

/// Named parameters in insertion order.
///
/// `Send + Sync`: one store can be shared read-only by the threads of a data-parallel step.
#[derive(Clone, Debug, Default)]
pub struct ParamStore {
    names: Vec<String>,
    values: Vec<Arc<Array>>,
    index: HashMap<String, ParamId>,
}

impl ParamStore {
    /// An empty store.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a parameter; `Err(DuplicateParam)` if the name exists.
    pub fn add(&mut self, name: &str, value: Array) -> Result<ParamId> {
        if self.index.contains_key(name) {
            return Err(TensorError::DuplicateParam {
                name: name.to_string(),
            });
        }
        let id = ParamId(self.names.len());
        self.names.push(name.to_string());
        self.values
            .push(Arc::new(value.as_standard_layout().into_owned()));
        self.index.insert(name.to_string(), id);
        Ok(id)
    }

    /// The id of `name`, if present.
    pub fn id(&self, name: &str) -> Option<ParamId> {
        self.index.get(name).copied()
    }

    /// The name of `id`.
    ///
    /// # Panics
    /// If `id` was not produced by this store (ids are only created by [`ParamStore::add`]).
    pub fn name(&self, id: ParamId) -> &str {
        &self.names[id.0]
    }

    /// The value of `id`.
    ///
    /// # Panics
    /// If `id` was not produced by this store.
    pub fn value(&self, id: ParamId) -> &Array {
        &self.values[id.0]
    }

    /// The shared value of `id` (what a graph leaf holds).
    ///
    /// # Panics
    /// If `id` was not produced by this store.
    pub fn value_arc(&self, id: ParamId) -> Arc<Array> {
        Arc::clone(&self.values[id.0])
    }

    /// Mutable access to the value of `id` (copies first if a graph still shares it).
    ///
    /// # Panics
    /// If `id` was not produced by this store.
    pub fn value_mut(&mut self, id: ParamId) -> &mut Array {
        Arc::make_mut(&mut self.values[id.0])
    }

    /// Replaces the value of `id`; the shape must stay the same.
    pub fn set(&mut self, id: ParamId, value: Array) -> Result<()> {
        let cur = self
            .values
            .get(id.0)
            .ok_or_else(|| TensorError::UnknownParam {
                name: format!("#{}", id.0),
            })?;
        if cur.shape() != value.shape() {
            return Err(crate::error::shape_err(
                "ParamStore::set",
                cur.shape(),
                value.shape(),
                format!("parameter {} keeps its shape", self.names[id.0]),
            ));
        }
        self.values[id.0] = Arc::new(value.as_standard_layout().into_owned());
        Ok(())
    }

    /// Number of parameters (tensors).
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// True when no parameter is stored.
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// Total number of scalars over all parameters.
    pub fn num_scalars(&self) -> usize {
        self.values.iter().map(|v| v.len()).sum()
    }

    /// All names in insertion order.
    pub fn names(&self) -> Vec<String> {
        self.names.clone()
    }

    /// Iterates `(id, name, value)` in insertion order.
    pub fn iter(&self) -> impl Iterator<Item = (ParamId, &str, &Array)> {
        self.names
            .iter()
            .zip(self.values.iter())
            .enumerate()
            .map(|(i, (n, v))| (ParamId(i), n.as_str(), &**v))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn store_is_send_sync_and_rejects_duplicates() {
        fn assert_send_sync<T: Send + Sync>() {}
        assert_send_sync::<ParamStore>();
        let mut s = ParamStore::new();
        let a = s.add("a", Array::zeros(vec![2, 3])).unwrap();
        assert!(matches!(
            s.add("a", Array::zeros(vec![1])),
            Err(TensorError::DuplicateParam { .. })
        ));
        assert_eq!(s.id("a"), Some(a));
        assert_eq!(s.name(a), "a");
        assert_eq!(s.num_scalars(), 6);
        s.value_mut(a)[[1, 2]] = 5.0;
        assert!((s.value(a)[[1, 2]] - 5.0).abs() < 1e-12);
    }
}
