//! The VLM client against a local OpenAI-compatible server (127.0.0.1, started by each test)
//! replying with recorded Qwen-style payloads, malformed ones, a slow one and 5xx: each has
//! its expected outcome, and the API key never shows in errors, traces or debug output.

use base64::Engine as _;
use rgmp::gss::vlm::{BoxConvention, VlmClient, VlmConfig, VlmError};
use rgmp::gss::{GroundError, Gss, GssError, VlmGrounder, VlmSkillSelector};
use rgmp::robot::Robot;
use rgmp::scene::{RenderOptions, Scene, SceneConfig};
use rgmp::Skill;
use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// One scripted reply.
#[derive(Clone)]
struct Reply {
    delay: Duration,
    status: u16,
    body: String,
}

fn chat(content: &str) -> Reply {
    Reply {
        delay: Duration::ZERO,
        status: 200,
        body: serde_json::json!({
            "id": "chatcmpl-1",
            "object": "chat.completion",
            "model": "qwen2.5-vl-7b-instruct",
            "choices": [{"index": 0, "message": {"role": "assistant", "content": content},
                         "finish_reason": "stop"}]
        })
        .to_string(),
    }
}

fn status(code: u16, body: &str) -> Reply {
    Reply {
        delay: Duration::ZERO,
        status: code,
        body: body.to_string(),
    }
}

/// A request as the server saw it.
#[derive(Debug, Clone)]
struct Seen {
    path: String,
    headers: Vec<(String, String)>,
    body: String,
}

impl Seen {
    fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }
}

/// A one-thread HTTP server answering each connection with the next scripted reply.
struct Server {
    url: String,
    seen: Arc<Mutex<Vec<Seen>>>,
}

fn read_request(s: &mut TcpStream) -> Option<Seen> {
    let mut buf = Vec::new();
    let mut chunk = [0u8; 4096];
    let head_end = loop {
        let n = s.read(&mut chunk).ok()?;
        if n == 0 {
            return None;
        }
        buf.extend_from_slice(&chunk[..n]);
        if let Some(p) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            break p + 4;
        }
    };
    let head = String::from_utf8_lossy(&buf[..head_end]).to_string();
    let mut lines = head.split("\r\n");
    let first = lines.next()?.to_string();
    let path = first.split(' ').nth(1)?.to_string();
    let headers: Vec<(String, String)> = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .collect();
    let len: usize = headers
        .iter()
        .find(|(k, _)| k.eq_ignore_ascii_case("content-length"))
        .and_then(|(_, v)| v.parse().ok())
        .unwrap_or(0);
    while buf.len() < head_end + len {
        let n = s.read(&mut chunk).ok()?;
        if n == 0 {
            break;
        }
        buf.extend_from_slice(&chunk[..n]);
    }
    Some(Seen {
        path,
        headers,
        body: String::from_utf8_lossy(&buf[head_end..]).to_string(),
    })
}

impl Server {
    fn start(script: Vec<Reply>) -> Server {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let url = format!("http://{}", listener.local_addr().unwrap());
        let seen = Arc::new(Mutex::new(Vec::new()));
        let seen2 = seen.clone();
        std::thread::spawn(move || {
            let mut script = script.into_iter();
            for stream in listener.incoming() {
                let Ok(mut s) = stream else { continue };
                let Some(req) = read_request(&mut s) else {
                    continue;
                };
                seen2.lock().unwrap().push(req);
                let Some(r) = script.next() else {
                    let _ = s.write_all(b"HTTP/1.1 500 Internal Server Error\r\nContent-Length: 0\r\nConnection: close\r\n\r\n");
                    continue;
                };
                std::thread::sleep(r.delay);
                let reason = match r.status {
                    200 => "OK",
                    401 => "Unauthorized",
                    503 => "Service Unavailable",
                    _ => "Status",
                };
                let msg = format!(
                    "HTTP/1.1 {} {reason}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{}",
                    r.status,
                    r.body.len(),
                    r.body
                );
                let _ = s.write_all(msg.as_bytes());
                let _ = s.flush();
            }
        });
        Server { url, seen }
    }

    fn requests(&self) -> Vec<Seen> {
        self.seen.lock().unwrap().clone()
    }
}

const KEY: &str = "sk-test-9f8e7d6c5b4a-DO-NOT-LEAK";

fn client(server: &Server, key_var: &str, boxes: BoxConvention) -> VlmClient {
    std::env::set_var(key_var, KEY);
    let mut cfg = VlmConfig::new(&server.url, "qwen2.5-vl-7b-instruct");
    cfg.api_key_env = Some(key_var.to_string());
    cfg.boxes = boxes;
    cfg.timeout = Duration::from_millis(1500);
    cfg.retries = 2;
    cfg.backoff = Duration::from_millis(20);
    VlmClient::new(cfg).unwrap()
}

fn image() -> image::RgbImage {
    image::RgbImage::from_pixel(640, 480, image::Rgb([120, 90, 60]))
}

fn assert_no_key(text: &str) {
    assert!(!text.contains(KEY), "the API key leaked into: {text}");
    assert!(
        !text.contains("9f8e7d6c5b4a"),
        "part of the API key leaked into: {text}"
    );
}

#[test]
fn qwen25_json_reply_is_mapped_back_from_the_resized_image() {
    // Recorded Qwen2.5-VL style: fenced JSON, coordinates of the 644×476 resized image.
    let s = Server::start(vec![chat(
        "```json\n[\n\t{\"bbox_2d\": [322, 238, 644, 476], \"label\": \"fanta can\"}\n]\n```",
    )]);
    let c = client(&s, "RGMP_TEST_KEY_QWEN25", BoxConvention::QWEN25_DEFAULT);
    let r = c.ground("I want Fanta", &image()).unwrap();
    assert_eq!(r.boxes, vec![[320.0, 240.0, 640.0, 480.0]]);
    assert_eq!(r.raw[0].label.as_deref(), Some("fanta can"));
    assert_eq!(r.reply.attempts.len(), 1);
    // The request: endpoint, bearer key, model, the image as a PNG data URL, the instruction.
    let req = &s.requests()[0];
    assert_eq!(req.path, "/v1/chat/completions");
    assert_eq!(
        req.header("authorization"),
        Some(format!("Bearer {KEY}").as_str())
    );
    let body: serde_json::Value = serde_json::from_str(&req.body).unwrap();
    assert_eq!(body["model"], "qwen2.5-vl-7b-instruct");
    let content = &body["messages"][0]["content"];
    let url = content[0]["image_url"]["url"].as_str().unwrap();
    let b64 = url
        .strip_prefix("data:image/png;base64,")
        .expect("a PNG data URL");
    let png = base64::engine::general_purpose::STANDARD
        .decode(b64)
        .unwrap();
    let decoded = image::load_from_memory(&png).unwrap();
    assert_eq!((decoded.width(), decoded.height()), (640, 480));
    assert!(content[1]["text"]
        .as_str()
        .unwrap()
        .contains("I want Fanta"));
    assert_no_key(&format!(
        "{c:?} {r:?} {}",
        serde_json::to_string(&r).unwrap()
    ));
}

#[test]
fn qwen3_relative_and_the_papers_plain_boxes() {
    let s = Server::start(vec![
        chat(r#"[{"bbox_2d": [500, 500, 750, 1000], "label": "tissue"}]"#),
        chat("The target is at [100, 120, 200, 220]."),
        chat("[100, 120, 200, 220]"),
    ]);
    let img = image();
    let c3 = client(&s, "RGMP_TEST_KEY_Q3", BoxConvention::Relative1000);
    assert_eq!(
        c3.ground("the tissue", &img).unwrap().boxes,
        vec![[320.0, 240.0, 480.0, 480.0]]
    );
    let abs = client(&s, "RGMP_TEST_KEY_Q3", BoxConvention::Absolute);
    assert_eq!(
        abs.ground("x", &img).unwrap().boxes,
        vec![[100.0, 120.0, 200.0, 220.0]]
    );
    assert_eq!(
        abs.ground("x", &img).unwrap().boxes,
        vec![[100.0, 120.0, 200.0, 220.0]]
    );
}

#[test]
fn malformed_replies_are_errors_carrying_the_raw_text() {
    let prose = "I'm sorry, I cannot find a Fanta can in this image.";
    let s = Server::start(vec![
        chat(prose),
        chat(r#"[{"bbox_2d": [10, 20, 30], "label": "fanta"}]"#),
        chat(r#"[{"bbox_2d": [700, 500, 900, 600], "label": "fanta"}]"#),
        status(200, "<html>gateway</html>"),
        status(200, r#"{"choices": []}"#),
    ]);
    let c = client(&s, "RGMP_TEST_KEY_BAD", BoxConvention::Absolute);
    let img = image();
    match c.ground("I want Fanta", &img) {
        Err(VlmError::Unparsable { raw, .. }) => assert_eq!(raw, prose),
        other => panic!("expected Unparsable, got {other:?}"),
    }
    match c.ground("I want Fanta", &img) {
        Err(VlmError::Unparsable { raw, .. }) => assert!(raw.contains("[10, 20, 30]")),
        other => panic!("expected Unparsable for a 3-number box, got {other:?}"),
    }
    // Entirely outside the 640×480 image: empty after clamping, not a default box.
    assert!(matches!(
        c.ground("x", &img),
        Err(VlmError::Degenerate { .. })
    ));
    match c.ground("x", &img) {
        Err(e @ VlmError::BadResponse { .. }) => assert!(e.to_string().contains("<html>")),
        other => panic!("expected BadResponse, got {other:?}"),
    }
    assert!(matches!(
        c.ground("x", &img),
        Err(VlmError::BadResponse { .. })
    ));
    // No retries for answers that arrived: one request each.
    assert_eq!(s.requests().len(), 5);
}

#[test]
fn a_slow_server_times_out_after_the_retries() {
    let slow = Reply {
        delay: Duration::from_millis(1500),
        ..chat("[1, 2, 3, 4]")
    };
    let s = Server::start(vec![slow.clone(), slow]);
    std::env::set_var("RGMP_TEST_KEY_SLOW", KEY);
    let mut cfg = VlmConfig::new(&s.url, "m");
    cfg.api_key_env = Some("RGMP_TEST_KEY_SLOW".into());
    cfg.timeout = Duration::from_millis(300);
    cfg.retries = 1;
    cfg.backoff = Duration::from_millis(10);
    let c = VlmClient::new(cfg).unwrap();
    let t = Instant::now();
    let err = c.ground("x", &image()).unwrap_err();
    let took = t.elapsed();
    match &err {
        VlmError::Timeout {
            attempts,
            timeout_ms,
            ..
        } => {
            assert_eq!(*attempts, 2);
            assert_eq!(*timeout_ms, 300);
        }
        other => panic!("expected Timeout, got {other:?}"),
    }
    assert!(
        took < Duration::from_millis(1400),
        "took {took:?}: the timeout was not applied"
    );
    assert_no_key(&format!("{err} {err:?}"));
}

#[test]
fn server_errors_are_retried_and_client_errors_are_not() {
    let s = Server::start(vec![
        status(503, r#"{"error": "overloaded"}"#),
        status(502, "bad gateway"),
        chat(r#"[{"bbox_2d": [10, 20, 110, 220], "label": "coke"}]"#),
        status(401, r#"{"error": {"message": "invalid api key"}}"#),
        status(503, "a"),
        status(503, "b"),
        status(503, "c"),
    ]);
    let c = client(&s, "RGMP_TEST_KEY_5XX", BoxConvention::Absolute);
    let img = image();
    let ok = c.ground("the coke", &img).unwrap();
    assert_eq!(ok.boxes, vec![[10.0, 20.0, 110.0, 220.0]]);
    let statuses: Vec<Option<u16>> = ok.reply.attempts.iter().map(|a| a.status).collect();
    assert_eq!(statuses, vec![Some(503), Some(502), Some(200)]);
    match c.ground("the coke", &img) {
        Err(VlmError::Http {
            status,
            attempts,
            body,
            ..
        }) => {
            assert_eq!((status, attempts), (401, 1));
            assert!(body.contains("invalid api key"));
        }
        other => panic!("expected HTTP 401 without retry, got {other:?}"),
    }
    match c.ground("the coke", &img) {
        Err(e @ VlmError::Http { .. }) => {
            let VlmError::Http {
                status, attempts, ..
            } = &e
            else {
                unreachable!()
            };
            assert_eq!((*status, *attempts), (503, 3));
            assert_no_key(&format!("{e} {e:?}"));
        }
        other => panic!("expected HTTP 503 after 3 attempts, got {other:?}"),
    }
    assert_eq!(s.requests().len(), 7);
    for r in s.requests() {
        assert_eq!(
            r.header("authorization"),
            Some(format!("Bearer {KEY}").as_str())
        );
    }
}

#[test]
fn a_named_but_unset_key_variable_is_an_error() {
    let mut cfg = VlmConfig::new("http://127.0.0.1:9", "m");
    cfg.api_key_env = Some("RGMP_TEST_KEY_NEVER_SET_ANYWHERE".into());
    match VlmClient::new(cfg) {
        Err(e @ VlmError::MissingKey { .. }) => {
            assert!(e.to_string().contains("RGMP_TEST_KEY_NEVER_SET_ANYWHERE"))
        }
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        VlmClient::new(VlmConfig::new("ftp://x", "m")),
        Err(VlmError::Config { .. })
    ));
}

#[test]
fn gss_with_the_vlm_grounder_and_the_vlm_skill_selector() {
    let robot = Robot::default_arm().unwrap();
    let scene = Scene::generate(
        &SceneConfig::new(7, &["fanta", "squashed_coke", "tissue"]),
        &robot,
    )
    .unwrap();
    let frame = scene.render(&robot, &RenderOptions::default());
    let i = scene.find("squashed_coke").unwrap();
    let b = scene.objects[i].bbox_px;
    // The box as Qwen3-VL would give it (0-1000), and a second call choosing the skill.
    let rel = |v: f64, s: f64| (v / s * 1000.0).round();
    let reply = format!(
        "[{{\"bbox_2d\": [{}, {}, {}, {}], \"label\": \"crushed coke can\"}}]",
        rel(b[0], 640.0),
        rel(b[1], 480.0),
        rel(b[2], 640.0),
        rel(b[3], 480.0)
    );
    let s = Server::start(vec![
        chat(&reply),
        chat("```json\n{\"skill\": \"lift_up\", \"reason\": \"it lies flat\"}\n```"),
        chat(&reply),
        chat("I would grasp it, maybe from the side or from the top."),
    ]);
    let c = client(&s, "RGMP_TEST_KEY_GSS", BoxConvention::Relative1000);
    let gss = Gss::offline()
        .with_grounder(VlmGrounder { client: c.clone() })
        .with_selector(VlmSkillSelector { client: c.clone() });
    let d = gss
        .select("hand me the crushed can", &frame.rgb, &scene.camera)
        .unwrap();
    assert_eq!(d.skill, Skill::LiftUp);
    assert_eq!(d.target.label, "crushed coke can");
    assert!(
        d.target.instance.is_some(),
        "the VLM box is matched to a segmented instance"
    );
    assert!(rgmp::gss::box_iou(&d.mask.bbox_px(), &b) > 0.5);
    assert_eq!(
        d.selector_reply.as_deref().map(|r| r.contains("lift_up")),
        Some(true)
    );
    // The second call's prompt carries the box and the cues.
    let second: serde_json::Value = serde_json::from_str(&s.requests()[1].body).unwrap();
    let prompt = second["messages"][0]["content"][1]["text"]
        .as_str()
        .unwrap();
    assert!(prompt.contains("posture") && prompt.contains("height") && prompt.contains("box ["));
    let json = serde_json::to_string(&d).unwrap();
    assert_no_key(&format!("{json} {d:?} {gss:?}"));
    // A skill reply naming no single skill is an error with the raw text, not a default skill.
    match gss.select("hand me the crushed can", &frame.rgb, &scene.camera) {
        Err(e @ GssError::Select { .. }) => {
            let text = e.to_string();
            assert!(text.contains("maybe from the side"), "{text}");
            assert_no_key(&format!("{text} {e:?}"));
        }
        other => panic!("expected a selection error, got {other:?}"),
    }
    // Grounding errors say which grounder failed.
    let dead = Server::start(vec![chat("no idea")]);
    let g = Gss::offline().with_grounder(VlmGrounder {
        client: client(&dead, "RGMP_TEST_KEY_GSS", BoxConvention::Relative1000),
    });
    match g.select("the fanta", &frame.rgb, &scene.camera) {
        Err(GssError::Ground {
            grounder,
            source: GroundError::Vlm(VlmError::Unparsable { raw, .. }),
        }) => {
            assert_eq!(grounder, "vlm");
            assert_eq!(raw, "no idea");
        }
        other => panic!("{other:?}"),
    }
}
