//! The autograd tape: an arena of nodes in creation order.
//!
//! Reverse-mode differentiation: for a scalar loss `L` and a node `y = f(x₁, …, x_k)`, each parent
//! receives `∂L/∂xᵢ += (∂f/∂xᵢ)ᵀ · ∂L/∂y`. Push order is a topological order, so `backward` is one
//! reverse sweep over the arena; gradients live in a `Vec<Option<Array>>` indexed by node id and are
//! accumulated in place. Intermediate gradients are freed as soon as they have been propagated;
//! leaves (parameters, constants, [`Graph::variable`]) keep theirs.
//!
//! A node *requires grad* when it is a parameter/variable leaf or any parent requires grad; only such
//! nodes store a backward closure. [`Graph::no_grad`] stores values only (no closures at all).
//!
//! ```
//! use bipose_tensor::{Array, Graph};
//! let g = Graph::new();
//! let x = g.variable(Array::from_shape_vec(vec![2], vec![1.0, 2.0]).unwrap());
//! let y = x.mul(x).unwrap().sum_all(); // y = Σ x², dy/dx = 2x
//! let grads = g.backward(y).unwrap();
//! assert_eq!(grads.get(x).unwrap().as_slice().unwrap(), &[2.0, 4.0]);
//! ```

use std::cell::{Cell, RefCell};
use std::sync::Arc;
use std::time::Instant;

use ndarray::{ArrayViewD, Zip};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::{profile, Array, ParamGrads, ParamId, ParamStore, Result, TensorError};

/// Backward rule of one node: receives `∂L/∂output` and the gradient sink.
pub(crate) type BackFn = Box<dyn Fn(&Array, &mut Sink)>;

struct Node {
    value: Arc<Array>,
    back: Option<BackFn>,
    /// Short op name, for the opt-in timers ([`crate::profile`]).
    name: &'static str,
    requires_grad: bool,
    param: Option<ParamId>,
}

/// The tape. One `Graph` per sample per step (per thread); not `Sync`.
pub struct Graph {
    nodes: RefCell<Vec<Node>>,
    record: bool,
    training: Cell<bool>,
    rng: RefCell<ChaCha8Rng>,
    /// When the last node was pushed (only while [`crate::profile`] is on).
    last_push: Cell<Option<Instant>>,
}

impl Default for Graph {
    fn default() -> Self {
        Self::new()
    }
}

/// Cheap handle to a node of a [`Graph`].
#[derive(Clone, Copy)]
pub struct Var<'g> {
    pub(crate) g: &'g Graph,
    pub(crate) id: usize,
}

impl std::fmt::Debug for Var<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Var(#{}, shape {:?})", self.id, self.shape())
    }
}

impl Graph {
    fn with_record(record: bool) -> Self {
        Self {
            nodes: RefCell::new(Vec::new()),
            record,
            training: Cell::new(false),
            rng: RefCell::new(ChaCha8Rng::seed_from_u64(0)),
            last_push: Cell::new(profile::is_enabled().then(Instant::now)),
        }
    }

    /// A graph that records backward rules.
    pub fn new() -> Self {
        Self::with_record(true)
    }

    /// A graph for inference: values only, `backward` returns `Err(NoGrad)`.
    pub fn no_grad() -> Self {
        Self::with_record(false)
    }

    /// True for [`Graph::new`], false for [`Graph::no_grad`].
    pub fn is_recording(&self) -> bool {
        self.record
    }

    /// Dropout is active only in training mode (default off).
    pub fn set_training(&self, on: bool) {
        self.training.set(on);
    }

    /// Whether training mode is on.
    pub fn is_training(&self) -> bool {
        self.training.get()
    }

    /// Re-seeds the dropout RNG (default seed 0).
    pub fn set_seed(&self, seed: u64) {
        *self.rng.borrow_mut() = ChaCha8Rng::seed_from_u64(seed);
    }

    /// Runs `f` with the graph's RNG.
    pub(crate) fn with_rng<T>(&self, f: impl FnOnce(&mut ChaCha8Rng) -> T) -> T {
        f(&mut self.rng.borrow_mut())
    }

    /// Number of nodes recorded so far.
    pub fn len(&self) -> usize {
        self.nodes.borrow().len()
    }

    /// True when no node exists.
    pub fn is_empty(&self) -> bool {
        self.nodes.borrow().is_empty()
    }

    fn push_leaf(&self, value: Arc<Array>, requires_grad: bool, param: Option<ParamId>) -> Var<'_> {
        let value = if value.is_standard_layout() {
            value
        } else {
            Arc::new(value.as_standard_layout().into_owned())
        };
        self.time_push("leaf");
        let mut nodes = self.nodes.borrow_mut();
        nodes.push(Node {
            value,
            back: None,
            name: "leaf",
            requires_grad: requires_grad && self.record,
            param,
        });
        Var {
            g: self,
            id: nodes.len() - 1,
        }
    }

    /// A parameter leaf; its gradient is reported per [`ParamId`] in [`Grads::params`].
    ///
    /// # Panics
    /// If `id` does not belong to `store`.
    pub fn param<'g>(&'g self, store: &ParamStore, id: ParamId) -> Var<'g> {
        self.push_leaf(store.value_arc(id), true, Some(id))
    }

    /// A leaf without gradient (input data).
    pub fn constant<'g>(&'g self, value: Array) -> Var<'g> {
        self.push_leaf(Arc::new(value), false, None)
    }

    /// A constant leaf sharing an existing `Arc`.
    pub fn constant_arc<'g>(&'g self, value: Arc<Array>) -> Var<'g> {
        self.push_leaf(value, false, None)
    }

    /// A leaf that requires grad but is not a parameter (its gradient is read with [`Grads::get`]).
    pub fn variable<'g>(&'g self, value: Array) -> Var<'g> {
        self.push_leaf(Arc::new(value), true, None)
    }

    /// A scalar constant of shape `[]`.
    pub fn scalar<'g>(&'g self, v: f32) -> Var<'g> {
        self.constant(Array::from_elem(ndarray::IxDyn(&[]), v))
    }

    /// True if any of `parents` requires grad (and the graph records).
    pub(crate) fn needs_grad(&self, parents: &[usize]) -> bool {
        if !self.record {
            return false;
        }
        let nodes = self.nodes.borrow();
        parents.iter().any(|&p| nodes[p].requires_grad)
    }

    /// Pushes an op result. `back` is kept only if some parent requires grad.
    pub(crate) fn push_op<F: Fn(&Array, &mut Sink) + 'static>(
        &self,
        value: Array,
        parents: &[usize],
        back: F,
    ) -> Var<'_> {
        let requires = self.needs_grad(parents);
        self.push_arc(
            Arc::new(value),
            requires,
            if requires { Some(Box::new(back)) } else { None },
            profile::op_name_of::<F>(),
        )
    }

    /// Pushes an op result with an already decided backward rule; `name` labels it for the
    /// timers.
    pub(crate) fn push_op_boxed(
        &self,
        value: Array,
        requires_grad: bool,
        back: Option<BackFn>,
        name: &'static str,
    ) -> Var<'_> {
        self.push_arc(Arc::new(value), requires_grad, back, name)
    }

    /// Pushes an op result whose value the backward closure shares (e.g. `exp`, `softmax`).
    pub(crate) fn push_op_arc<F: Fn(&Array, &mut Sink) + 'static>(
        &self,
        value: Arc<Array>,
        parents: &[usize],
        back: F,
    ) -> Var<'_> {
        self.push_op_arc_named(value, parents, back, profile::op_name_of::<F>())
    }

    /// [`Graph::push_op_arc`] with the timers' label given (for shared helpers, which name the
    /// op that called them).
    pub(crate) fn push_op_arc_named(
        &self,
        value: Arc<Array>,
        parents: &[usize],
        back: impl Fn(&Array, &mut Sink) + 'static,
        name: &'static str,
    ) -> Var<'_> {
        let requires = self.needs_grad(parents);
        self.push_arc(
            value,
            requires,
            if requires { Some(Box::new(back)) } else { None },
            name,
        )
    }

    /// Attributes the time since the previous push on this tape to `name` (timers on only).
    #[inline]
    fn time_push(&self, name: &'static str) {
        if profile::is_enabled() {
            let now = Instant::now();
            if let Some(t) = self.last_push.replace(Some(now)) {
                profile::add_op(profile::Phase::Forward, name, (now - t).as_secs_f64());
            }
        }
    }

    fn push_arc(
        &self,
        value: Arc<Array>,
        requires_grad: bool,
        back: Option<BackFn>,
        name: &'static str,
    ) -> Var<'_> {
        let value = if value.is_standard_layout() {
            value
        } else {
            Arc::new(value.as_standard_layout().into_owned())
        };
        self.time_push(name);
        let mut nodes = self.nodes.borrow_mut();
        nodes.push(Node {
            value,
            back,
            name,
            requires_grad: requires_grad && self.record,
            param: None,
        });
        Var {
            g: self,
            id: nodes.len() - 1,
        }
    }

    pub(crate) fn value_of(&self, id: usize) -> Arc<Array> {
        Arc::clone(&self.nodes.borrow()[id].value)
    }

    pub(crate) fn requires_grad(&self, id: usize) -> bool {
        self.nodes.borrow()[id].requires_grad
    }

    /// Reverse sweep from `loss` (exactly one element, seeded with ∂L/∂L = 1).
    pub fn backward(&self, loss: Var<'_>) -> Result<Grads> {
        if !self.record {
            return Err(TensorError::NoGrad);
        }
        if !std::ptr::eq(loss.g, self) {
            return Err(TensorError::ForeignVar { op: "backward" });
        }
        let nodes = self.nodes.borrow();
        let n = loss.id + 1;
        let lv = &nodes[loss.id].value;
        if lv.len() != 1 {
            return Err(TensorError::NotScalar {
                op: "backward",
                shape: lv.shape().to_vec(),
            });
        }
        let mut sink = Sink {
            slots: (0..n).map(|_| None).collect(),
            wants: nodes[..n].iter().map(|nd| nd.requires_grad).collect(),
        };
        if nodes[loss.id].requires_grad {
            sink.slots[loss.id] = Some(Array::ones(lv.raw_dim()));
        }
        let timed = profile::is_enabled();
        for i in (0..n).rev() {
            if let Some(back) = &nodes[i].back {
                if let Some(grad) = sink.slots[i].take() {
                    if timed {
                        let t = Instant::now();
                        back(&grad, &mut sink);
                        profile::add_op(
                            profile::Phase::Backward,
                            nodes[i].name,
                            t.elapsed().as_secs_f64(),
                        );
                    } else {
                        back(&grad, &mut sink);
                    }
                }
            }
        }
        let mut params = ParamGrads::default();
        let mut param_of = Vec::with_capacity(n);
        for (i, nd) in nodes[..n].iter().enumerate() {
            param_of.push(nd.param);
            if let Some(pid) = nd.param {
                if let Some(gv) = sink.slots[i].take() {
                    params.accumulate(pid, gv);
                }
            }
        }
        Ok(Grads {
            slots: sink.slots,
            param_of,
            params,
        })
    }
}

/// Gradient buffers during the reverse sweep.
pub(crate) struct Sink {
    slots: Vec<Option<Array>>,
    wants: Vec<bool>,
}

impl Sink {
    /// Whether node `id` needs a gradient.
    pub(crate) fn wants(&self, id: usize) -> bool {
        self.wants.get(id).copied().unwrap_or(false)
    }

    /// `grad[id] += g` (moves `g` in when the slot is empty).
    pub(crate) fn acc(&mut self, id: usize, g: Array) {
        if !self.wants(id) {
            return;
        }
        match &mut self.slots[id] {
            Some(s) => *s += &g,
            slot @ None => *slot = Some(g.as_standard_layout().into_owned()),
        }
    }

    /// `grad[id] += g` from a view (copies only when the slot is empty).
    pub(crate) fn acc_view(&mut self, id: usize, g: ArrayViewD<f32>) {
        if !self.wants(id) {
            return;
        }
        match &mut self.slots[id] {
            Some(s) => *s += &g,
            slot @ None => *slot = Some(g.as_standard_layout().into_owned()),
        }
    }

    /// The gradient buffer of `id`, created as zeros of `shape` when empty; the flag is true when
    /// the buffer was just created (so a caller may overwrite instead of add).
    pub(crate) fn slot(&mut self, id: usize, shape: &[usize]) -> (&mut Array, bool) {
        let fresh = self.slots[id].is_none();
        let s = self.slots[id].get_or_insert_with(|| Array::zeros(shape));
        (s, fresh)
    }

    /// `grad[id] += f(g, …)` elementwise over same-shaped operands.
    pub(crate) fn acc_map2(
        &mut self,
        id: usize,
        g: &Array,
        x: &Array,
        f: impl Fn(f32, f32) -> f32 + Sync + Send,
    ) {
        if !self.wants(id) {
            return;
        }
        match &mut self.slots[id] {
            Some(s) => {
                let z = Zip::from(s).and(g).and(x);
                crate::par::zip3(z, g.len(), |s, &g, &x| *s += f(g, x));
            }
            slot @ None => *slot = Some(crate::par::map2(g, x, f)),
        }
    }

    /// `grad[id] += f(g, x, y)` elementwise over same-shaped operands.
    pub(crate) fn acc_map3(
        &mut self,
        id: usize,
        g: &Array,
        x: &Array,
        y: &Array,
        f: impl Fn(f32, f32, f32) -> f32 + Sync + Send,
    ) {
        if !self.wants(id) {
            return;
        }
        match &mut self.slots[id] {
            Some(s) => {
                let z = Zip::from(s).and(g).and(x).and(y);
                crate::par::zip4(z, g.len(), |s, &g, &x, &y| *s += f(g, x, y));
            }
            slot @ None => *slot = Some(crate::par::map3(g, x, y, f)),
        }
    }
}

/// The result of [`Graph::backward`].
pub struct Grads {
    slots: Vec<Option<Array>>,
    param_of: Vec<Option<ParamId>>,
    params: ParamGrads,
}

impl Grads {
    /// The gradient of a leaf (`param`, `variable`); `None` for constants, intermediate nodes and
    /// leaves that did not reach the loss. For a parameter this is its total gradient.
    pub fn get(&self, v: Var<'_>) -> Option<&Array> {
        match self.param_of.get(v.id).copied().flatten() {
            Some(pid) => self.params.get(pid),
            None => self.slots.get(v.id).and_then(|s| s.as_ref()),
        }
    }

    /// Gradients per parameter.
    pub fn params(&self) -> &ParamGrads {
        &self.params
    }

    /// Consumes `self`, keeping the parameter gradients.
    pub fn into_params(self) -> ParamGrads {
        self.params
    }
}
