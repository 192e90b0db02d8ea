use rgmp::gss::{Gss, box_iou};
use rgmp::robot::Robot;
use rgmp::scene::{RenderOptions, Scene, SceneConfig, OBJECT_NAMES};
fn main() {
    let robot = Robot::default_arm().unwrap();
    let gss = Gss::offline();
    for name in OBJECT_NAMES {
        for seed in 0..4u64 {
            let Ok(scene) = Scene::generate(&SceneConfig::new(seed, &[name]), &robot) else { continue };
            let f = scene.render(&robot, &RenderOptions::default());
            let p = gss.perceive(&f.rgb, &scene.camera, None).unwrap();
            let pd = gss.perceive(&f.rgb, &scene.camera, Some(&f.depth)).unwrap();
            let o = &scene.objects[0];
            let Some(i) = p.segmentation.instances.iter().position(|inst| box_iou(&inst.bbox_px, &o.bbox_px) > 0.5) else { println!("{name} {seed}: not found"); continue };
            let c = &p.cues[i];
            let cd = &pd.cues[i];
            let a = &p.appearance[i];
            let top: Vec<String> = rgmp::gss::Colour::ALL.iter().zip(a.fractions.iter()).filter(|(_, f)| **f > 0.05).map(|(c, f)| format!("{}:{:.2}", c.as_str(), f)).collect();
            let pos = o.position();
            let mm = |v: Option<f64>| v.map(|x| (x * 1000.0).round() as i64).unwrap_or(-1);
            println!("{name:>13} {seed}: at ({:.2},{:.2}) plane: w {} d {} h {} {:?} centre {:?} | depth: w {} d {} h {} {:?} centre {:?} | circ {:.2} ar {:.2} sol {:.2} | {}",
                pos.x, pos.y, mm(c.width_m), mm(c.depth_m), mm(c.height_m), c.posture, c.center_world.map(|v| [(v[0]*100.0).round()/100.0, (v[1]*100.0).round()/100.0]),
                mm(cd.width_m), mm(cd.depth_m), mm(cd.height_m), cd.posture, cd.center_world.map(|v| [(v[0]*100.0).round()/100.0, (v[1]*100.0).round()/100.0]), c.circularity, c.aspect_ratio, c.solidity, top.join(" "));
        }
    }
}
