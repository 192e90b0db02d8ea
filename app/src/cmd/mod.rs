//! One module per subcommand.

pub mod app;
pub mod collect;
pub mod common;
pub mod demo;
pub mod demos;
pub mod eval;
pub mod execute;
pub mod gmm;
pub mod gss;
pub mod paper;
pub mod pretrain;
pub mod run;
pub mod scene;
pub mod train;
