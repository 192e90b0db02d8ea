use rand::{seq::SliceRandom, Rng, SeedableRng};
use rgmp::gss::{box_iou, ClassicalSegmenter, Segmenter};
use rgmp::robot::Robot;
use rgmp::scene::{RenderOptions, Scene, SceneConfig, OBJECT_NAMES, ROBOT_ID};
use std::time::Instant;
fn main() {
    let n: u64 = std::env::args().nth(1).map(|s| s.parse().unwrap()).unwrap_or(100);
    let robot = Robot::default_arm().unwrap();
    let seg = ClassicalSegmenter::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let (mut objs, mut ok, mut ok_vis, mut extra) = (0, 0, 0, 0);
    let mut tseg = Vec::new();
    let only: Option<Vec<u64>> = std::env::var("SEEDS").ok().map(|v| v.split(',').map(|x| x.parse().unwrap()).collect());
    for seed in 0..n {
        let k = rng.gen_range(2..=4);
        let mut names: Vec<&str> = OBJECT_NAMES.to_vec();
        names.shuffle(&mut rng);
        let names = &names[..k];
        if only.as_ref().is_some_and(|o| !o.contains(&seed)) { continue; }
        let Ok(scene) = Scene::generate(&SceneConfig::new(seed, names), &robot) else { continue };
        let f = scene.render(&robot, &RenderOptions::default());
        let t = Instant::now();
        let s = seg.segment(&f.rgb, None).unwrap();
        tseg.push(t.elapsed().as_secs_f64() * 1e3);
        let mut used = vec![false; s.instances.len()];
        for (i, o) in scene.objects.iter().enumerate() {
            objs += 1;
            let vis = f.id_box((i + 1) as u16).map(|b| b.0).unwrap_or([0.0; 4]);
            let (mut best, mut bj) = (0.0, usize::MAX);
            for (j, inst) in s.instances.iter().enumerate() {
                let v = box_iou(&inst.bbox_px, &o.bbox_px);
                if v > best { best = v; bj = j; }
            }
            let bv = s.instances.iter().map(|inst| box_iou(&inst.bbox_px, &vis)).fold(0.0, f64::max);
            if bj != usize::MAX { used[bj] = true; }
            if best >= 0.5 { ok += 1 } else {
                println!("seed {seed} {names:?}: {} best IoU {best:.2} (visible-box {bv:.2}) gt {:?} vis {:?} got {:?}", o.name, o.bbox_px, vis,
                    s.instances.iter().map(|i| i.bbox_px).collect::<Vec<_>>());
            }
            if bv >= 0.5 { ok_vis += 1 }
        }
        for (j, u) in used.iter().enumerate() {
            if !u {
                extra += 1;
                let inst = &s.instances[j];
                let robot_px = inst.mask.pixels().filter(|&(x, y)| f.id_at(x, y) == ROBOT_ID).count();
                println!("seed {seed}: extra instance {:?} area {} robot px {robot_px}", inst.bbox_px, inst.mask.area());
            }
        }
        if std::env::var("SAVE").is_ok() {
            let mut img = f.rgb.clone();
            if let Some(r) = &s.robot { for (x, y) in r.pixels() { let p = img.get_pixel_mut(x, y); p.0 = [p.0[0] / 3, p.0[1] / 3, 255]; } }
            for (k, inst) in s.instances.iter().enumerate() {
                let col = [[255u8, 0, 0], [0, 255, 0], [255, 0, 255], [255, 255, 0], [0, 255, 255]][k % 5];
                for (x, y) in inst.mask.pixels() { let p = img.get_pixel_mut(x, y); for c in 0..3 { p.0[c] = ((p.0[c] as u16 + col[c] as u16) / 2) as u8; } }
            }
            img.save(format!("/tmp/gss/p{seed}.png")).unwrap();
            f.rgb.save(format!("/tmp/gss/p{seed}_rgb.png")).unwrap();
        }
    }
    tseg.sort_by(f64::total_cmp);
    println!("objects {objs}: IoU>=0.5 with bbox_px {ok} ({:.1}%), with visible box {ok_vis}; extra instances {extra}; segment median {:.2} ms", 100.0 * ok as f64 / objs as f64, tseg[tseg.len() / 2]);
}
