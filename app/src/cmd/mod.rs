//! One module per subcommand.

pub mod collect;
pub mod demos;
pub mod gmm;
pub mod gss;
pub mod scene;
