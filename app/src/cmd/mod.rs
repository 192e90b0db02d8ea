//! One module per subcommand.

pub mod gss;
pub mod collect;
pub mod demos;
pub mod gmm;
pub mod scene;
