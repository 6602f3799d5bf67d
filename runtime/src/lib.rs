//! GPU compute runtime.
