//! One module per subcommand.

pub mod collect;
pub mod demos;
pub mod gmm;
pub mod gss;
pub mod scene;
pub mod demo;
pub mod eval;
pub mod run;
pub mod train;
