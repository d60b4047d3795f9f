//! Controllers of the dh framework: one-step-ahead pressure estimators, model-based force
//! controllers (N_cand and exhaustive searches), outer velocity and position loops, the
//! velocity filter, reference trajectories and linear robust analysis with exact delays.

pub mod linear;
