//! bipose-nn (grows in its own issue; see docs/architecture.md).
