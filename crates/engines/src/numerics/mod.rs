//! Numerical building blocks shared by the engines: the random-number
//! generator and the run-time choice of vector instructions.

pub mod isa;
pub mod splitmix;
