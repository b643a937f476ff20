//! The plants from the outside: the MuJoCo tasks and their timing models, the spec files
//! against the built-in tasks, and SafeRL's Dubins rejoin on hand-built situations. One
//! test binary, one module per plant family.

mod dubins;
mod plants;
mod specs;
