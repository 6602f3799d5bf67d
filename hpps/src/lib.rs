//! HPPS CPU layer: everything after the networks. Geometry, orientation decoding,
//! the Modified Moving Average Filter, the EPnP baseline, the planner and the
//! simulators. This crate has no GPU dependency by design, so it can run and be
//! tested on any robot computer.
