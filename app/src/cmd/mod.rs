//! One module per subcommand.

pub mod gmm;
pub mod scene;
