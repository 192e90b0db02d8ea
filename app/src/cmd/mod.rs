//! One module per subcommand.

pub mod gss;
pub mod scene;
