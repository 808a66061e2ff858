//! The built-in I-24-like dataset: a microscopic simulation of a westbound freeway with an
//! on-ramp merge bottleneck and heterogeneous drivers.
