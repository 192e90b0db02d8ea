#!/usr/bin/env python3
"""Writes robots/arm6.urdf and robots/dual_arm.urdf.

The single arm is rgmp's embedded default: a 6-DoF arm (shoulder pan, shoulder lift,
elbow, wrist roll, wrist pitch, tool roll) with a two-finger parallel gripper and a
`tcp` frame 1.5 cm behind the fingertips. The dual-arm robot mounts two copies
(prefixed `left_` / `right_`) on one torso, like the paper's desktop dual-arm platform.
Collision geometry is primitives only (cylinders, boxes, spheres); inertials are those
of solid primitives of the stated masses. Run it by hand after changing a dimension;
the outputs are committed.
"""
import math
import pathlib

HERE = pathlib.Path(__file__).resolve().parent


def cyl_inertia(m, r, h):
    ixx = m * (3 * r * r + h * h) / 12.0
    izz = m * r * r / 2.0
    return ixx, ixx, izz


def box_inertia(m, x, y, z):
    return m * (y * y + z * z) / 12.0, m * (x * x + z * z) / 12.0, m * (x * x + y * y) / 12.0


def inertial(m, com, diag):
    ixx, iyy, izz = diag
    return (f'    <inertial>\n      <origin xyz="{com[0]:.4f} {com[1]:.4f} {com[2]:.4f}" rpy="0 0 0"/>\n'
            f'      <mass value="{m}"/>\n'
            f'      <inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/>\n'
            '    </inertial>\n')


def geom(kind, dims):
    if kind == "cylinder":
        return f'<cylinder radius="{dims[0]}" length="{dims[1]}"/>'
    if kind == "box":
        return f'<box size="{dims[0]} {dims[1]} {dims[2]}"/>'
    return f'<sphere radius="{dims[0]}"/>'


def link(name, shapes, mass, color):
    """shapes: list of (kind, dims, xyz)."""
    out = f'  <link name="{name}">\n'
    kind, dims, xyz = shapes[0]
    if kind == "cylinder":
        diag = cyl_inertia(mass, dims[0], dims[1])
    elif kind == "box":
        diag = box_inertia(mass, *dims)
    else:
        diag = (0.4 * mass * dims[0] ** 2,) * 3
    out += inertial(mass, xyz, diag)
    for kind, dims, xyz in shapes:
        origin = f'<origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}" rpy="0 0 0"/>'
        out += (f'    <visual>\n      {origin}\n      <geometry>{geom(kind, dims)}</geometry>\n'
                f'      <material name="{color}"/>\n    </visual>\n')
        out += f'    <collision>\n      {origin}\n      <geometry>{geom(kind, dims)}</geometry>\n    </collision>\n'
    out += '  </link>\n'
    return out


def joint(name, kind, parent, child, xyz, rpy="0 0 0", axis=None, limit=None):
    out = f'  <joint name="{name}" type="{kind}">\n'
    out += f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
    out += f'    <origin xyz="{xyz}" rpy="{rpy}"/>\n'
    if axis:
        out += f'    <axis xyz="{axis}"/>\n'
    if limit:
        lo, hi, vel, eff = limit
        out += f'    <limit lower="{lo}" upper="{hi}" velocity="{vel}" effort="{eff}"/>\n'
    out += '  </joint>\n'
    return out


def deg(d):
    return round(math.radians(d), 4)


def arm(p, mount_parent, mount_xyz, mount_rpy="0 0 0"):
    """One arm; `p` is the name prefix."""
    s = ""
    s += link(f"{p}base_link", [("cylinder", (0.07, 0.08), (0, 0, 0.04))], 2.0, "dark")
    s += link(f"{p}shoulder_link", [("cylinder", (0.055, 0.09), (0, 0, 0.035))], 1.5, "light")
    s += link(f"{p}upper_arm_link", [("cylinder", (0.045, 0.30), (0, 0, 0.15)),
                                    ("sphere", (0.05,), (0, 0, 0.0))], 2.0, "light")
    s += link(f"{p}forearm_link", [("cylinder", (0.04, 0.12), (0, 0, 0.06)),
                                  ("sphere", (0.045,), (0, 0, 0.0))], 1.0, "light")
    s += link(f"{p}wrist1_link", [("cylinder", (0.035, 0.16), (0, 0, 0.08))], 0.8, "light")
    s += link(f"{p}wrist2_link", [("cylinder", (0.035, 0.06), (0, 0, 0.03)),
                                 ("sphere", (0.038,), (0, 0, 0.0))], 0.5, "dark")
    s += link(f"{p}gripper_base", [("box", (0.05, 0.12, 0.05), (0, 0, 0.025))], 0.4, "dark")
    s += link(f"{p}left_finger", [("box", (0.02, 0.015, 0.07), (0, 0.0075, 0.035))], 0.05, "finger")
    s += link(f"{p}right_finger", [("box", (0.02, 0.015, 0.07), (0, -0.0075, 0.035))], 0.05, "finger")
    s += f'  <link name="{p}tcp"/>\n'

    s += joint(f"{p}mount", "fixed", mount_parent, f"{p}base_link", mount_xyz, mount_rpy)
    s += joint(f"{p}shoulder_pan", "revolute", f"{p}base_link", f"{p}shoulder_link", "0 0 0.08",
               axis="0 0 1", limit=(deg(-170), deg(170), 3.14, 60))
    s += joint(f"{p}shoulder_lift", "revolute", f"{p}shoulder_link", f"{p}upper_arm_link", "0 0 0.06",
               axis="0 1 0", limit=(deg(-120), deg(120), 3.14, 60))
    s += joint(f"{p}elbow", "revolute", f"{p}upper_arm_link", f"{p}forearm_link", "0 0 0.30",
               axis="0 1 0", limit=(deg(-150), deg(150), 3.14, 40))
    s += joint(f"{p}wrist_roll", "revolute", f"{p}forearm_link", f"{p}wrist1_link", "0 0 0.12",
               axis="0 0 1", limit=(deg(-170), deg(170), 6.28, 12))
    s += joint(f"{p}wrist_pitch", "revolute", f"{p}wrist1_link", f"{p}wrist2_link", "0 0 0.16",
               axis="0 1 0", limit=(deg(-125), deg(125), 6.28, 12))
    s += joint(f"{p}tool_roll", "revolute", f"{p}wrist2_link", f"{p}gripper_base", "0 0 0.06",
               axis="0 0 1", limit=(deg(-175), deg(175), 6.28, 12))
    s += joint(f"{p}left_finger_joint", "prismatic", f"{p}gripper_base", f"{p}left_finger", "0 0 0.05",
               axis="0 1 0", limit=(0.0, 0.05, 0.1, 40))
    s += joint(f"{p}right_finger_joint", "prismatic", f"{p}gripper_base", f"{p}right_finger", "0 0 0.05",
               axis="0 -1 0", limit=(0.0, 0.05, 0.1, 40))
    s += joint(f"{p}tcp_joint", "fixed", f"{p}gripper_base", f"{p}tcp", "0 0 0.105")
    return s


MATERIALS = """  <material name="dark"><color rgba="0.22 0.23 0.25 1"/></material>
  <material name="light"><color rgba="0.82 0.83 0.85 1"/></material>
  <material name="finger"><color rgba="0.35 0.36 0.38 1"/></material>
"""


def main():
    single = '<?xml version="1.0"?>\n<robot name="rgmp_arm6">\n' + MATERIALS
    single += '  <link name="world"/>\n' + arm("", "world", "0 0 0") + '</robot>\n'
    (HERE / "arm6.urdf").write_text(single)

    dual = '<?xml version="1.0"?>\n<robot name="rgmp_dual_arm">\n' + MATERIALS
    dual += '  <link name="world"/>\n'
    dual += link("torso", [("box", (0.16, 0.36, 0.30), (0, 0, 0.15))], 8.0, "dark")
    dual += joint("torso_mount", "fixed", "world", "torso", "-0.12 0 0")
    dual += arm("left_", "torso", "0.12 0.22 0.0")
    dual += arm("right_", "torso", "0.12 -0.22 0.0")
    dual += '</robot>\n'
    (HERE / "dual_arm.urdf").write_text(dual)


if __name__ == "__main__":
    main()
