//! bipose-model (grows in its own issue; see docs/architecture.md).
