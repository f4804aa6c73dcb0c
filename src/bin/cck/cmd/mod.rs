//! The commands other than `reproduce`, one file each with its flags and its handler; `args`
//! holds the flags and value parsers they share, `io` how they read, write and fail.

pub mod args;
pub mod evaluate;
pub mod fit;
pub mod io;
pub mod search;
pub mod simulate;
pub mod train;
