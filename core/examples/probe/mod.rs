//! What the probe examples share: their settings come from environment variables.

/// The environment variable `k` parsed, or `d` when it is unset or does not parse.
pub fn env<T: std::str::FromStr>(k: &str, d: T) -> T {
    std::env::var(k)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(d)
}
