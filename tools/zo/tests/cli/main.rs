//! `zo` as a user runs it: every command from the outside, against the real processes,
//! real MuJoCo, real iceoryx2 and MCAP files read back by the official readers. One test
//! binary (each links tract, iceoryx2 and the Foxglove SDK); one module per command.

mod common;

mod commands;
mod controllers;
mod dubins;
mod measured;
mod optimize;
mod policy;
mod replay;
mod report;
mod sb3;
mod soak;
mod spec;
mod strength;
mod study;
mod timing;
mod tutorial;
