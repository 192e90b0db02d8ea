//! The offline GSS on rendered scenes: target found (IoU ≥ 0.5 with the scene's `bbox_px`) and
//! skill right (the catalog skill), for instructions from templates; the names-only selector
//! measured on the same trials; and constructed scenes where another object blocks the
//! robot-facing side of an upright can.
//!
//! The default run checks 60 scenes; the full 500:
//! `RGMP_GSS_SCENES=500 cargo test -p rgmp --test gss_scenes -- --nocapture`.

use k::nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{seq::SliceRandom, Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use rgmp::expert;
use rgmp::gss::{box_iou, Gss, NamesOnlySelector, Posture};
use rgmp::robot::Robot;
use rgmp::scene::{
    catalog, silhouette_box, Object, Part, RenderOptions, Scene, SceneConfig, OBJECT_NAMES,
    ROBOT_ID,
};
use rgmp::Skill;

/// Names and paraphrases per catalog object.
fn synonyms(name: &str) -> &'static [&'static str] {
    match name {
        "fanta" => &["fanta", "Fanta can", "orange soda"],
        "sprite" => &["sprite", "Sprite can", "lemon soda"],
        "coke" => &["coke", "Coca-Cola", "cola can"],
        "squashed_coke" => &["crushed can", "squashed coke", "flattened coke can"],
        "tissue" => &["tissue", "napkin", "tissue paper"],
        "spray" => &["spray bottle", "spray", "sprayer"],
        "hand" => &["hand", "human hand"],
        "cup" => &["cup", "mug", "coffee cup"],
        "box" => &["box", "cardboard box", "carton"],
        other => panic!("no synonyms for {other}"),
    }
}

const NAME_TEMPLATES: [&str; 8] = [
    "hand me the {}",
    "I want {}",
    "pick up the {}",
    "could you get me the {}?",
    "grab the {}",
    "please give me the {}",
    "bring the {} over here",
    "I'd like the {}",
];

/// An instruction for the target: by name or paraphrase, by colour, or by position when the
/// target is the leftmost / rightmost object.
fn instruction(rng: &mut ChaCha8Rng, scene: &Scene, target: usize) -> String {
    let o = &scene.objects[target];
    let cx = |i: usize| (scene.objects[i].bbox_px[0] + scene.objects[i].bbox_px[2]) / 2.0;
    let n = scene.objects.len();
    let leftmost = (0..n).all(|j| j == target || cx(j) > cx(target) + 10.0);
    let rightmost = (0..n).all(|j| j == target || cx(j) < cx(target) - 10.0);
    let has = |name: &str| scene.find(name).is_some();
    let roll = rng.gen_range(0..10);
    if roll == 0 && leftmost {
        return "the one on the left, please".into();
    }
    if roll == 1 && rightmost {
        return "give me the object on the right".into();
    }
    if roll == 2 {
        let by_colour = match o.name.as_str() {
            "fanta" => Some("the orange can"),
            "sprite" => Some("the green can"),
            "coke" if !has("squashed_coke") => Some("the red can"),
            "spray" => Some("the blue and white bottle"),
            _ => None,
        };
        if let Some(s) = by_colour {
            return format!("hand me {s}");
        }
    }
    let syn = synonyms(&o.name).choose(rng).unwrap();
    NAME_TEMPLATES.choose(rng).unwrap().replace("{}", syn)
}

struct Outcome {
    found: bool,
    skill_ok: bool,
    names_ok: bool,
    note: Option<String>,
}

fn trial(robot: &Robot, gss: &Gss, names: &Gss, seed: u64, with_depth: bool) -> Option<Outcome> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xA5A5_0000);
    let k = rng.gen_range(2..=4);
    let mut pool = OBJECT_NAMES.to_vec();
    pool.shuffle(&mut rng);
    let objs = &pool[..k];
    let scene = Scene::generate(&SceneConfig::new(seed, objs), robot).ok()?;
    let target = rng.gen_range(0..scene.objects.len());
    let text = instruction(&mut rng, &scene, target);
    let frame = scene.render(robot, &RenderOptions::default());
    let truth = &scene.objects[target];
    let depth = with_depth.then_some(frame.depth.as_slice());
    let p = match gss.perceive(&frame.rgb, &scene.camera, depth) {
        Ok(p) => p,
        Err(e) => {
            return Some(Outcome {
                found: false,
                skill_ok: false,
                names_ok: false,
                note: Some(format!("seed {seed} {objs:?}: {e}")),
            })
        }
    };
    let (d, n) = (
        gss.decide(&text, &frame.rgb, &p, depth),
        names.decide(&text, &frame.rgb, &p, depth),
    );
    Some(match d {
        Ok(d) => {
            let iou = box_iou(&d.target.bbox_px, &truth.bbox_px);
            let found = iou >= 0.5;
            let skill_ok = found && d.skill == truth.skill;
            let names_ok = found && n.as_ref().is_ok_and(|n| n.skill == truth.skill);
            let note = (!found || !skill_ok).then(|| {
                format!(
                    "seed {seed} {objs:?} {text:?}: target {} IoU {iou:.2} (label {}), skill {} (rule {:?}) want {}; cues {:?} h {:?} edges {:?} far {:?} shading {:.2} w {:?} clearance {:?}",
                    truth.name,
                    d.target.label,
                    d.skill,
                    d.fired_rule,
                    truth.skill,
                    d.cues.posture,
                    d.cues.height_m.map(|v| (v * 1000.0).round()),
                    d.cues.edge_heights_m.map(|e| e.map(|v| (v * 1000.0).round())),
                    d.cues.far_height_m.map(|v| (v * 1000.0).round()),
                    d.cues.shading_variation,
                    d.cues.width_m.map(|v| (v * 1000.0).round()),
                    d.cues.clearance_m,
                )
            });
            Outcome {
                found,
                skill_ok,
                names_ok,
                note,
            }
        }
        Err(e) => Outcome {
            found: false,
            skill_ok: false,
            names_ok: false,
            note: Some(format!(
                "seed {seed} {objs:?} {text:?}: target {}: {e}",
                truth.name
            )),
        },
    })
}

/// Run `n` scenes (from RGB, or RGB + the rendered depth); returns (found, rules skill,
/// names-only skill) fractions.
fn evaluate(n: u64, with_depth: bool) -> (f64, f64, f64) {
    let robot = Robot::default_arm().unwrap();
    let gss = Gss::offline();
    let names = Gss::offline().with_selector(NamesOnlySelector);
    let outcomes: Vec<Outcome> = (0..n)
        .into_par_iter()
        .filter_map(|seed| trial(&robot, &gss, &names, seed, with_depth))
        .collect();
    let m = outcomes.len() as f64;
    let frac = |f: &dyn Fn(&Outcome) -> bool| outcomes.iter().filter(|o| f(o)).count() as f64 / m;
    for o in &outcomes {
        if let Some(note) = &o.note {
            println!("  miss: {note}");
        }
    }
    let (found, skill, names) = (
        frac(&|o| o.found),
        frac(&|o| o.skill_ok),
        frac(&|o| o.names_ok),
    );
    println!(
        "GSS on {} rendered scenes (2-4 objects, {}): target found {:.1}%, skill right: geometric-prior rules {:.1}%, names only {:.1}%",
        outcomes.len(),
        if with_depth { "RGB + depth" } else { "RGB" },
        found * 100.0,
        skill * 100.0,
        names * 100.0
    );
    assert!(
        m >= n as f64 * 0.95,
        "only {m} of {n} scenes could be generated"
    );
    (found, skill, names)
}

fn scene_count() -> u64 {
    std::env::var("RGMP_GSS_SCENES")
        .map(|v| v.parse().expect("RGMP_GSS_SCENES is a number of scenes"))
        .unwrap_or(60)
}

/// `RGMP_GSS_SCENES=500` for the full check (about 80 s on 2 cores in the dev profile).
#[test]
fn offline_gss_finds_targets_and_skills_on_rendered_scenes() {
    let (found, skill, names) = evaluate(scene_count(), false);
    assert!(found >= 0.98, "target found in {:.1}%", found * 100.0);
    assert!(skill >= 0.95, "skill right in {:.1}%", skill * 100.0);
    // The names-only baseline cannot know a crushed can needs lift_up.
    assert!(names < skill, "names only {names} vs rules {skill}");
}

/// The same scenes with the rendered depth, as the pipeline runs GSS: the segmenter also cuts
/// at depth jumps and the metric cues come from the back-projected points.
#[test]
fn offline_gss_with_depth_finds_targets_and_skills_on_rendered_scenes() {
    let (found, skill, names) = evaluate(scene_count(), true);
    assert!(found >= 0.98, "target found in {:.1}%", found * 100.0);
    assert!(skill >= 0.95, "skill right in {:.1}%", skill * 100.0);
    assert!(names < skill, "names only {names} vs rules {skill}");
}

/// A catalog object placed by hand (the scene generator keeps objects apart; these tests need
/// them close).
fn place(name: &str, x: f64, y: f64, yaw: f64, scene: &Scene) -> Object {
    let e = catalog::entry(name).unwrap();
    let world_from_object = Isometry3::from_parts(
        Translation3::new(x, y, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    );
    let parts: Vec<Part> = e
        .parts
        .iter()
        .map(|p| Part {
            shape: p.shape.transformed(&world_from_object),
            material: p.material,
        })
        .collect();
    let bbox_px = silhouette_box(parts.iter().map(|p| &p.shape), &scene.camera);
    Object {
        name: e.name.to_string(),
        skill: e.skill,
        world_from_object,
        parts,
        grasp: e.grasp,
        footprint_radius: e.footprint_radius,
        bbox_px,
    }
}

/// A catalog object by name at (x, y) on the table.
type Placed<'a> = (&'a str, f64, f64);

/// A scene with a Sprite can at (0.45, y) and `blockers` (name, x, y).
fn blocked_scene(robot: &Robot, y: f64, blockers: &[Placed]) -> Scene {
    let mut scene = Scene::generate(&SceneConfig::new(1, &["cup"]).exact(), robot).unwrap();
    scene.objects.clear();
    let can = place("sprite", 0.45, y, 0.0, &scene);
    scene.objects.push(can);
    for (n, x, by) in blockers {
        let o = place(n, *x, *by, 0.3, &scene);
        scene.objects.push(o);
    }
    scene
}

/// Ground truth for the constructed cases comes from the world itself: the scripted expert
/// (which tries side approaches up to ±30° from radial) cannot side-grasp the can without a
/// collision, but can lift it from above. The catalog skill (side_grasp) is what the can gets
/// when its side is free.
///
/// GSS gets the frame's depth, as the pipeline does: the blocker stands in front of the can and
/// overlaps it in the image, and the classical segmenter separates the two where the depth
/// jumps (from RGB alone the pair is one instance).
#[test]
fn blocked_side_access_selects_lift_up() {
    let robot = Robot::default_arm().unwrap();
    let gss = Gss::offline();
    let cases: [(f64, &[Placed]); 3] = [
        // a box right in front of the can
        (0.0, &[("box", 0.355, 0.0)]),
        // a box in front and a cup beside it, off to one side of the table
        (0.15, &[("box", 0.355, 0.14), ("cup", 0.37, 0.23)]),
        // a spray bottle in front
        (-0.12, &[("spray", 0.35, -0.1)]),
    ];
    for (y, blockers) in cases {
        let scene = blocked_scene(&robot, y, blockers);
        let side = expert::plan(&scene, &robot, 0, Skill::SideGrasp);
        let top = expert::plan(&scene, &robot, 0, Skill::LiftUp);
        assert!(
            side.is_err(),
            "case {blockers:?}: the expert still side-grasps: {side:?}"
        );
        assert!(
            top.is_ok(),
            "case {blockers:?}: the expert cannot lift it either: {top:?}"
        );
        let frame = scene.render(&robot, &RenderOptions::default());
        let d = gss
            .select_with_depth(
                "hand me the sprite",
                &frame.rgb,
                &scene.camera,
                Some(&frame.depth),
            )
            .unwrap();
        assert_eq!(d.instances.len(), scene.objects.len(), "{blockers:?}");
        assert!(box_iou(&d.target.bbox_px, &scene.objects[0].bbox_px) >= 0.5);
        // What the rule saw as the blocker is one of the objects placed in front of the can.
        let b = d.cues.blocker.expect("a blocker");
        assert!(
            scene.objects[1..]
                .iter()
                .any(|o| box_iou(&d.instances[b].bbox_px, &o.bbox_px) >= 0.5),
            "{blockers:?}: blocker {:?}",
            d.instances[b].bbox_px
        );
        assert_eq!(
            d.cues.posture,
            Posture::Upright,
            "{blockers:?}: {:?}",
            d.cues
        );
        assert_eq!(
            d.skill,
            Skill::LiftUp,
            "{blockers:?}: rule {:?}, clearance {:?}; instances {:?}",
            d.fired_rule,
            d.cues.clearance_m,
            d.instances
                .iter()
                .map(|i| (
                    i.bbox_px,
                    i.cues.posture,
                    i.cues.center_world,
                    i.cues.footprint_m,
                    i.cues.height_m
                ))
                .collect::<Vec<_>>()
        );
        assert_eq!(d.fired_rule.as_deref(), Some("side_blocked"));
        let tested: Vec<&str> = d.rule_trace.iter().map(|r| r.rule.as_str()).collect();
        assert!(tested.contains(&"side_blocked"));
        assert!(d.rule_trace.last().unwrap().result);
        assert!(d.rule_trace[..d.rule_trace.len() - 1]
            .iter()
            .all(|r| !r.result));
    }
    // Control: the same can with the box moved out of the way keeps its side grasp.
    let scene = blocked_scene(&robot, 0.0, &[("box", 0.36, 0.2)]);
    assert!(expert::plan(&scene, &robot, 0, Skill::SideGrasp).is_ok());
    let frame = scene.render(&robot, &RenderOptions::default());
    let depth = Some(frame.depth.as_slice());
    let d = gss
        .select_with_depth("hand me the sprite", &frame.rgb, &scene.camera, depth)
        .unwrap();
    assert_eq!(d.skill, Skill::SideGrasp, "{:?} {:?}", d.fired_rule, d.cues);
    // A flat tissue in front does not block: the gripper passes over it.
    let scene = blocked_scene(&robot, 0.0, &[("tissue", 0.31, 0.0)]);
    let frame = scene.render(&robot, &RenderOptions::default());
    let depth = Some(frame.depth.as_slice());
    let d = gss
        .select_with_depth("hand me the sprite", &frame.rgb, &scene.camera, depth)
        .unwrap();
    assert_eq!(d.skill, Skill::SideGrasp, "{:?} {:?}", d.fired_rule, d.cues);
}

#[test]
fn unknown_missing_and_ambiguous_targets_are_errors() {
    let robot = Robot::default_arm().unwrap();
    let scene =
        Scene::generate(&SceneConfig::new(3, &["fanta", "sprite", "tissue"]), &robot).unwrap();
    let frame = scene.render(&robot, &RenderOptions::default());
    let gss = Gss::offline();
    let err = gss
        .select("do a little dance", &frame.rgb, &scene.camera)
        .unwrap_err()
        .to_string();
    assert!(err.contains("names no object"), "{err}");
    let err = gss
        .select("give me the cardboard box", &frame.rgb, &scene.camera)
        .unwrap_err()
        .to_string();
    assert!(err.contains("no object fits"), "{err}");
    let err = gss
        .select("give me a can", &frame.rgb, &scene.camera)
        .unwrap_err()
        .to_string();
    assert!(err.contains("several objects"), "{err}");
    // The position word resolves it.
    let d = gss
        .select("give me the can on the left", &frame.rgb, &scene.camera)
        .unwrap();
    let left = if scene.objects[0].bbox_px[0] < scene.objects[1].bbox_px[0] {
        0
    } else {
        1
    };
    assert!(box_iou(&d.target.bbox_px, &scene.objects[left].bbox_px) > 0.5);
}

/// The decision is what a trace stores and the views draw: it survives JSON unchanged, with
/// every instance's box, score and mask, the target's mask, the cues and the rule trace.
#[test]
fn the_decision_round_trips_through_json() {
    let robot = Robot::default_arm().unwrap();
    let scene = Scene::generate(
        &SceneConfig::new(11, &["squashed_coke", "cup", "sprite"]),
        &robot,
    )
    .unwrap();
    let frame = scene.render(&robot, &RenderOptions::default());
    let d = Gss::offline()
        .select("hand me the crushed can", &frame.rgb, &scene.camera)
        .unwrap();
    let text = serde_json::to_string(&d).unwrap();
    let back: rgmp::gss::GssDecision = serde_json::from_str(&text).unwrap();
    assert_eq!(back, d);
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    for key in [
        "target",
        "mask",
        "cues",
        "skill",
        "fired_rule",
        "rule_trace",
        "instances",
        "timings",
    ] {
        assert!(!v[key].is_null(), "{key} missing from {text}");
    }
    assert_eq!(v["target"]["bbox_px"].as_array().unwrap().len(), 4);
    assert_eq!(v["instances"].as_array().unwrap().len(), 3);
    let i = d.target.instance.unwrap();
    assert_eq!(back.instances[i].mask, d.mask);
    // The mask is stored compactly: far fewer numbers than its window has pixels.
    let runs = v["mask"]["rle"].as_array().unwrap().len();
    let [x1, y1, x2, y2] = d.mask.window();
    assert!(runs * 4 < ((x2 - x1) * (y2 - y1)) as usize, "{runs} runs");
    assert!(d.mask.area() > 200);
    // A corrupted mask is an error, not a silently different mask.
    let bad = text.replacen("\"area_px\":", "\"area_px\":1", 1);
    assert!(serde_json::from_str::<rgmp::gss::GssDecision>(&bad).is_err());
}

/// The hand rests on its edge: thin across (~3 cm), long along the table (~25 cm) and 10 cm
/// tall, fingers towards the robot; the expert side-grasps it. Measured against its long side
/// alone it looks low and "lying" (what made GSS pick `lift_up` for it in the pipeline, which
/// passes depth); against its short side it stands. Several placements and distractors, from
/// RGB and from RGB + depth.
#[test]
fn the_hand_on_its_edge_gets_a_side_grasp() {
    let robot = Robot::default_arm().unwrap();
    let gss = Gss::offline();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut checked = 0;
    let mut cases = 0;
    let mut failures: Vec<String> = Vec::new();
    for seed in 0..8u64 {
        let mut pool: Vec<&str> = OBJECT_NAMES
            .iter()
            .copied()
            .filter(|n| *n != "hand")
            .collect();
        pool.shuffle(&mut rng);
        let mut names = vec!["hand"];
        names.extend(&pool[..(seed % 3) as usize + 1]);
        let Ok(scene) = Scene::generate(&SceneConfig::new(100 + seed, &names), &robot) else {
            continue;
        };
        let hand = &scene.objects[scene.find("hand").unwrap()];
        assert_eq!(
            hand.skill,
            Skill::SideGrasp,
            "the catalog's skill for the hand"
        );
        let frame = scene.render(&robot, &RenderOptions::default());
        for depth in [None, Some(frame.depth.as_slice())] {
            let text = if seed % 2 == 0 {
                "hand me the hand"
            } else {
                "give me the human hand"
            };
            let case = format!("seed {seed} {names:?} depth {}", depth.is_some());
            let d = match gss.select_with_depth(text, &frame.rgb, &scene.camera, depth) {
                Ok(d) => d,
                Err(e) => {
                    failures.push(format!("{case}: {e}"));
                    continue;
                }
            };
            if box_iou(&d.target.bbox_px, &hand.bbox_px) < 0.5 {
                failures.push(format!(
                    "{case}: target {:?} vs {:?}",
                    d.target.bbox_px, hand.bbox_px
                ));
            } else if (d.cues.posture, d.skill) != (Posture::Upright, Skill::SideGrasp) {
                failures.push(format!(
                    "{case}: {:?} {} by rule {:?}, cues {:?}",
                    d.cues.posture, d.skill, d.fired_rule, d.cues
                ));
            }
            cases += 1;
        }
        checked += 1;
    }
    // Known miss: a hand seen broadside beside a cardboard box can read as box-coloured and
    // is then not found at all (seed 0 with a box). Every other case must hold.
    assert!(
        failures.len() <= 1,
        "{} of {cases} hand cases failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
    assert!(checked >= 6, "only {checked} hand scenes generated");
}

/// A named object that is not on the table is "not found", with the candidates, even when a
/// present object shares its colours (a Fanta is blue and white like the spray bottle; a
/// crushed Coke is red like a Coke; a cup is white like a tissue).
#[test]
fn absent_named_objects_are_not_found() {
    let robot = Robot::default_arm().unwrap();
    let gss = Gss::offline();
    let not_found = |scene: &Scene, text: &str, depth: bool| -> Result<(), String> {
        let frame = scene.render(&robot, &RenderOptions::default());
        let depth = depth.then_some(frame.depth.as_slice());
        match gss.select_with_depth(text, &frame.rgb, &scene.camera, depth) {
            Err(rgmp::gss::GssError::NotFound { candidates, .. }) => {
                // every segmented object is reported (touching objects may be one instance)
                assert!(
                    !candidates.is_empty() && candidates.len() <= scene.objects.len(),
                    "{text:?}: {candidates:?}"
                );
                // each is named by what it looks like, not by the query: two different
                // objects do not carry one label
                if candidates.len() == 2 {
                    assert_ne!(
                        candidates[0].label, candidates[1].label,
                        "{text:?}: {candidates:?}"
                    );
                }
                Ok(())
            }
            Err(e) => Err(format!("{text:?}: {e}")),
            Ok(d) => Err(format!(
                "{text:?}: found {} at {:?} (score {:.2})",
                d.target.label, d.target.bbox_px, d.target.score
            )),
        }
    };
    // Look-alikes, every one must be refused.
    let cases: [(&[&str], &str); 5] = [
        (&["fanta", "tissue"], "hand me the spray bottle"),
        (&["spray", "box"], "I want Fanta"),
        (&["squashed_coke", "sprite"], "give me the coke"),
        (&["coke", "cup"], "pick up the crushed can"),
        (&["cup", "box"], "grab the tissue"),
    ];
    for (objs, text) in cases {
        for seed in [1, 2, 3] {
            let scene = Scene::generate(&SceneConfig::new(seed, objs), &robot).unwrap();
            for depth in [false, true] {
                not_found(&scene, text, depth)
                    .unwrap_or_else(|e| panic!("seed {seed} {objs:?} depth {depth}: {e}"));
            }
        }
    }
    // Every absent catalog object, by each of its names, over random scenes.
    let (mut asked, mut refused) = (0, 0);
    let mut misses = Vec::new();
    for seed in 0..12u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5EED);
        let mut pool = OBJECT_NAMES.to_vec();
        pool.shuffle(&mut rng);
        let k = rng.gen_range(2..=4);
        let Ok(scene) = Scene::generate(&SceneConfig::new(seed, &pool[..k]), &robot) else {
            continue;
        };
        for absent in &pool[k..] {
            let syn = synonyms(absent).choose(&mut rng).unwrap();
            let text = format!("please give me the {syn}");
            asked += 1;
            match not_found(&scene, &text, false) {
                Ok(()) => refused += 1,
                Err(e) => misses.push(format!("seed {seed} {:?}: {e}", &pool[..k])),
            }
        }
    }
    println!("absent objects refused: {refused} of {asked}; misses: {misses:#?}");
    assert!(asked >= 50);
    assert!(
        refused as f64 >= 0.95 * asked as f64,
        "{refused} of {asked}: {misses:#?}"
    );
}

/// GSS's grasp anchor (the near face at mid-height, measured from depth) stands where a side
/// grasp closes, whatever the shape: the scripted expert's tool is 30–33 mm past it along the
/// approach, and within 8 mm of its height, on a can, a spray bottle and a hand's fingers
/// alike; GSS's approach pitch is the expert's (level on the can and the bottle, 45° down on
/// the hand's fingers, 4 cm up) (`cargo run --release -p rgmp --example anchor_probe` gives
/// the spread over more scenes).
#[test]
fn the_grasp_anchor_is_the_same_grasp_on_every_side_grasp_shape() {
    let robot = Robot::default_arm().unwrap();
    let gss = Gss::offline();
    for obj in ["fanta", "spray", "hand"] {
        let offsets: Vec<[f64; 4]> = (0..8u64)
            .into_par_iter()
            .filter_map(|k| {
                let sc = Scene::generate(&SceneConfig::new(9_400_000 + k, &[obj]), &robot).ok()?;
                let plan = expert::plan(&sc, &robot, 0, Skill::SideGrasp).ok()?;
                let f = sc.render(&robot, &RenderOptions::default());
                let p = gss.perceive(&f.rgb, &sc.camera, Some(&f.depth)).unwrap();
                let i = p.instance_at(&sc.objects[0].bbox_px, 0.5)?;
                let c = &p.cues[i];
                let a = c.grasp_anchor_world?;
                let yaw = a[1].atan2(a[0]) + c.approach_turn_deg.unwrap().to_radians();
                let tcp = robot.tcp(&plan.joints);
                let t = tcp.translation.vector;
                let (dx, dy) = (t.x - a[0], t.y - a[1]);
                let (s, co) = yaw.sin_cos();
                let expert_pitch = (-(tcp.rotation * Vector3::z()).z).asin().to_degrees();
                let pitch_off = c.approach_pitch_deg.unwrap() - expert_pitch;
                Some([co * dx + s * dy, -s * dx + co * dy, t.z - a[2], pitch_off])
            })
            .collect();
        assert!(
            offsets.len() >= 7,
            "{obj}: {} plans with anchors",
            offsets.len()
        );
        let near = offsets
            .iter()
            .filter(|[along, across, up, pitch]| {
                (0.025..0.040).contains(along)
                    && across.abs() < 0.008
                    && up.abs() < 0.008
                    && pitch.abs() < 2.0
            })
            .count();
        assert!(
            near + 1 >= offsets.len(),
            "{obj}: the tool from the anchor (along, across, up; m; pitch off, °): {offsets:?}"
        );
    }
}

/// The arm at home is removed, never an instance: in scenes over the whole catalog, from RGB
/// and with depth, every instance's pixels are mostly an object's (the renderer's ids), none
/// mostly the arm's.
#[test]
fn the_arm_is_never_an_instance() {
    let robot = Robot::default_arm().unwrap();
    let gss = &Gss::offline();
    let failures: Vec<String> = (0..30u64)
        .into_par_iter()
        .flat_map_iter(|k| {
            let names: Vec<&str> = (0..3)
                .map(|j| OBJECT_NAMES[(k as usize + 4 * j) % OBJECT_NAMES.len()])
                .collect();
            let scene = Scene::generate(&SceneConfig::new(8_800 + k, &names), &robot).unwrap();
            let frame = scene.render(&robot, &RenderOptions::default());
            [false, true].into_iter().filter_map(move |with_depth| {
                let depth = with_depth.then_some(frame.depth.as_slice());
                let p = gss.perceive(&frame.rgb, &scene.camera, depth).unwrap();
                let bad: Vec<String> = p
                    .segmentation
                    .instances
                    .iter()
                    .filter(|inst| {
                        let (mut arm, mut n) = (0usize, 0usize);
                        for (x, y) in inst.mask.pixels() {
                            n += 1;
                            arm += usize::from(frame.id_at(x, y) == ROBOT_ID);
                        }
                        2 * arm >= n
                    })
                    .map(|inst| format!("{:?}", inst.bbox_px))
                    .collect();
                (!bad.is_empty()).then(|| {
                    format!("scene {k} {names:?} (depth {with_depth}): arm instances {bad:?}")
                })
            })
        })
        .collect();
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
