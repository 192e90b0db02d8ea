//! Secrets: a VLM API key given through the environment reaches the server (as a bearer
//! token) and nothing else: not stdout, not stderr, not any file the command writes, on
//! success and on failure. The VLM is a server this test starts on 127.0.0.1.

use rgmp_tests::rgmp;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpListener;
use std::sync::{Arc, Mutex};

const MARKER: &str = "sk-rgmp-marker-5c1e7a90d3b2";

/// A one-thread HTTP server answering every request with `status` and `body`; it keeps the
/// `Authorization` header values it saw.
fn serve(status: u16, body: String) -> (String, Arc<Mutex<Vec<String>>>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}", listener.local_addr().unwrap());
    let seen = Arc::new(Mutex::new(Vec::new()));
    let seen2 = Arc::clone(&seen);
    std::thread::spawn(move || {
        for stream in listener.incoming() {
            let Ok(mut s) = stream else { continue };
            let mut reader = BufReader::new(s.try_clone().unwrap());
            let mut len = 0usize;
            loop {
                let mut line = String::new();
                if reader.read_line(&mut line).unwrap_or(0) == 0 || line == "\r\n" {
                    break;
                }
                let lower = line.to_ascii_lowercase();
                if let Some(v) = lower.strip_prefix("content-length:") {
                    len = v.trim().parse().unwrap_or(0);
                }
                if lower.starts_with("authorization:") {
                    let value = line["authorization:".len()..].trim().to_string();
                    seen2.lock().unwrap().push(value);
                }
            }
            let mut body_in = vec![0u8; len];
            let _ = reader.read_exact(&mut body_in);
            let msg = format!(
                "HTTP/1.1 {status} X\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
                body.len()
            );
            let _ = s.write_all(msg.as_bytes());
        }
    });
    (url, seen)
}

fn chat(content: &str) -> String {
    serde_json::json!({"choices": [{"message": {"role": "assistant", "content": content}}]})
        .to_string()
}

/// Every byte of every file under `dir`, with its name.
fn files(dir: &std::path::Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(files(&p));
        } else {
            out.push((p.display().to_string(), std::fs::read(&p).unwrap()));
        }
    }
    out
}

fn assert_nowhere(dir: &std::path::Path, out: &std::process::Output) {
    for (name, text) in [("stdout", &out.stdout), ("stderr", &out.stderr)] {
        assert!(
            !String::from_utf8_lossy(text).contains(MARKER),
            "the API key is in {name}"
        );
    }
    for (name, bytes) in files(dir) {
        let hit = bytes.windows(MARKER.len()).any(|w| w == MARKER.as_bytes());
        assert!(!hit, "the API key is in {name}");
    }
}

#[test]
fn the_vlm_key_goes_to_the_server_and_nowhere_else() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    rgmp_tests::run_ok(
        d,
        &[
            "scene",
            "--seed",
            "4",
            "--objects",
            "fanta",
            "--out",
            "s.png",
            "--json",
            "s.json",
        ],
    );
    let scene: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("s.json")).unwrap()).unwrap();
    let b: Vec<f64> = scene["objects"][0]["bbox_px"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let reply = chat(&format!(
        "[{{\"bbox_2d\": [{:.0}, {:.0}, {:.0}, {:.0}], \"label\": \"Fanta can\"}}]",
        b[0], b[1], b[2], b[3]
    ));
    let gss = |url: &str, extra: &[&str]| {
        let mut cmd = rgmp(d);
        cmd.env("RGMP_VLM_API_KEY", MARKER).args([
            "gss",
            "--instruction",
            "I want Fanta",
            "--image",
            "s.png",
            "--camera",
            "s.json",
            "--vlm-url",
            url,
            "--vlm-model",
            "qwen2.5-vl",
            "--vlm-boxes",
            "absolute",
            "--vlm-retries",
            "0",
        ]);
        cmd.args(extra);
        cmd.output().unwrap()
    };
    // Success: the decision, its JSON and the mask file.
    let (url, seen) = serve(200, reply);
    let out = gss(&url, &["--json", "--mask-out", "mask.png"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        seen.lock().unwrap().first().map(String::as_str),
        Some(format!("Bearer {MARKER}").as_str()),
        "the key reached the server as a bearer token"
    );
    assert_nowhere(d, &out);
    // Failure: the server refuses; the error says so without the key.
    let (url, _) = serve(401, r#"{"error": "invalid api key"}"#.into());
    let out = gss(&url, &["--json"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("error:"));
    assert_nowhere(d, &out);
}
