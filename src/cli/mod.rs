//! The binary's side of the command line: flags (`flags`) and one function per command
//! (`commands`), thin over the library.

pub mod commands;
pub mod flags;
