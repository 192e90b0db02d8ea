//! Fuzzes the URDF → robot chain loader: any text must give a 6-DOF arm or an error naming the
//! source, never a panic. A loaded robot's forward kinematics at home are finite.
//! Seeds: `fuzz/corpus/urdf/` (the shipped arm6.urdf and dual_arm.urdf, and small variants).
#![no_main]

use libfuzzer_sys::fuzz_target;
use rgmp::robot::Robot;

fuzz_target!(|data: &[u8]| {
    // First line: the tool link (empty: `tcp`); the rest: the URDF.
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let (tool, urdf) = text.split_once('\n').unwrap_or(("", text));
    let tool = if tool.trim().is_empty() {
        "tcp"
    } else {
        tool.trim()
    };
    match Robot::from_urdf_str(urdf, "fuzz.urdf", tool) {
        Ok(robot) => {
            let home = robot.home();
            let reach = robot.max_reach();
            assert!(reach.is_finite(), "max reach {reach}");
            let tcp = robot.tcp(&home);
            assert!(
                tcp.translation.vector.iter().all(|v| v.is_finite()),
                "{tcp:?}"
            );
            let _ = robot.fk(&home, robot.gripper_max_opening());
        }
        Err(e) => assert!(e.to_string().contains("fuzz.urdf"), "{e}"),
    }
});
