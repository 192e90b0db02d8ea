//! What the probe examples share: their settings come from environment variables.

/// The environment variable `k` parsed, or `d` when it is unset or does not parse.
pub fn env<T: std::str::FromStr>(k: &str, d: T) -> T {
    std::env::var(k)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(d)
}

/// Where the other objects of `scene` stand in its target's (object 0's) bearing frame:
/// `name (towards the robot, to the left)` in mm.
#[allow(dead_code)] // not every probe prints them
pub fn neighbours(scene: &rgmp::scene::Scene) -> Vec<String> {
    let t = scene.objects[0].position();
    let b = t.y.atan2(t.x);
    scene.objects[1..]
        .iter()
        .map(|o| {
            let v = o.position() - t;
            let to_robot = -(v.x * b.cos() + v.y * b.sin());
            let left = -v.x * b.sin() + v.y * b.cos();
            format!("{} ({:.0}, {:.0})", o.name, to_robot * 1e3, left * 1e3)
        })
        .collect()
}
