//! Receive supervision.
