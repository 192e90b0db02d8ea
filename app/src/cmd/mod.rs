//! One module per subcommand.

pub mod demos;
pub mod scene;
