//! The VLM client: OpenAI-compatible `/v1/chat/completions` (vLLM, Ollama, DashScope
//! compatible mode, LM Studio), the reply parsers, and the VLM grounder.
//!
//! The image goes as a base64 PNG data URL. The API key is read from an environment variable
//! named in the config; it is sent in the `Authorization` header and nowhere else — not in
//! errors, traces or `Debug` output. Transient failures (timeouts, connection errors, 429, 5xx)
//! are retried with exponential backoff; other HTTP errors are not.
//!
//! Box replies are parsed loudly. Accepted: Qwen2.5-VL JSON (`[{"bbox_2d": [x1, y1, x2, y2],
//! "label": ..}]`, inside a ```json fence or not), a bare `[x1, y1, x2, y2]` (the paper's
//! format), and the same numbers inside prose. What the numbers mean is the explicit
//! [`BoxConvention`]: absolute pixels of the image sent, Qwen2.5-VL's absolute pixels of the
//! image as its processor resized it ([`smart_resize`]), or Qwen3-VL's 0–1000 relative
//! coordinates. Boxes are mapped back to the input image and clamped. A reply without a usable
//! box is [`VlmError::Unparsable`] carrying the raw text; there is no default box.

use super::grounder::{Candidate, GroundError, Grounder, Grounding, GroundingContext, Target};
use super::mask::box_iou;
use crate::scene::BoxPx;
use crate::types::Skill;
use base64::Engine as _;
use image::RgbImage;
use serde::Serialize;
use serde_json::{json, Value};
use std::time::{Duration, Instant};

/// What a VLM's box coordinates are relative to.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum BoxConvention {
    /// Absolute pixels of the image as sent.
    Absolute,
    /// Qwen2.5-VL: absolute pixels of the image after the processor's `smart_resize` (sides
    /// rounded to multiples of 28 within the pixel budget).
    Qwen25 { min_pixels: u64, max_pixels: u64 },
    /// Qwen3-VL: 0–1000 relative to the image's width and height.
    Relative1000,
}

impl BoxConvention {
    /// Qwen2.5-VL with the processor's default budget (56² … 28²·1280 pixels).
    pub const QWEN25_DEFAULT: BoxConvention = BoxConvention::Qwen25 {
        min_pixels: 56 * 56,
        max_pixels: 28 * 28 * 1280,
    };
}

impl std::str::FromStr for BoxConvention {
    type Err = VlmError;
    /// `absolute`, `qwen2.5` (default budget) or `qwen3`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "absolute" | "abs" | "pixels" => Ok(BoxConvention::Absolute),
            "qwen2.5" | "qwen25" | "qwen2.5-vl" => Ok(BoxConvention::QWEN25_DEFAULT),
            "qwen3" | "qwen3-vl" | "relative1000" | "rel1000" => Ok(BoxConvention::Relative1000),
            other => Err(VlmError::Config {
                message: format!(
                    "unknown box convention {other:?} (expected absolute, qwen2.5 or qwen3)"
                ),
            }),
        }
    }
}

/// The image size Qwen2.5-VL's processor resizes an image of `height` × `width` to: each side
/// rounded (half to even, as Python does) to a multiple of `factor`, then scaled down or up to
/// stay within `[min_pixels, max_pixels]`. Returns `(height, width)`.
///
/// ```
/// use rgmp::gss::vlm::smart_resize;
/// assert_eq!(smart_resize(480, 640, 28, 56 * 56, 28 * 28 * 1280), (476, 644));
/// assert_eq!(smart_resize(2000, 3000, 28, 56 * 56, 28 * 28 * 1280), (812, 1204));
/// ```
pub fn smart_resize(
    height: u32,
    width: u32,
    factor: u32,
    min_pixels: u64,
    max_pixels: u64,
) -> (u32, u32) {
    let f = factor as f64;
    let (h, w) = (height as f64, width as f64);
    let round = |v: f64| ((v / f).round_ties_even() * f).max(f);
    let floor = |v: f64| ((v / f).floor() * f).max(f);
    let ceil = |v: f64| (v / f).ceil() * f;
    let (mut hb, mut wb) = (round(h), round(w));
    if hb * wb > max_pixels as f64 {
        let beta = (h * w / max_pixels as f64).sqrt();
        hb = floor(h / beta);
        wb = floor(w / beta);
    } else if hb * wb < min_pixels as f64 {
        let beta = (min_pixels as f64 / (h * w)).sqrt();
        hb = ceil(h * beta);
        wb = ceil(w * beta);
    }
    (hb as u32, wb as u32)
}

/// Map a box in the model's coordinates back to pixels of a `width` × `height` image and clamp
/// it to the image. Errors when the box is not finite or empty after clamping.
///
/// ```
/// use rgmp::gss::vlm::{map_box, BoxConvention};
/// let b = map_box([500.0, 0.0, 1000.0, 500.0], BoxConvention::Relative1000, 640, 480).unwrap();
/// assert_eq!(b, [320.0, 0.0, 640.0, 240.0]);
/// let q = map_box([0.0, 0.0, 644.0, 476.0], BoxConvention::QWEN25_DEFAULT, 640, 480).unwrap();
/// assert_eq!(q, [0.0, 0.0, 640.0, 480.0]);
/// ```
pub fn map_box(
    raw: [f64; 4],
    conv: BoxConvention,
    width: u32,
    height: u32,
) -> Result<BoxPx, VlmError> {
    let (w, h) = (width as f64, height as f64);
    let (sx, sy) = match conv {
        BoxConvention::Absolute => (1.0, 1.0),
        BoxConvention::Relative1000 => (w / 1000.0, h / 1000.0),
        BoxConvention::Qwen25 {
            min_pixels,
            max_pixels,
        } => {
            let (rh, rw) = smart_resize(height, width, 28, min_pixels, max_pixels);
            (w / rw as f64, h / rh as f64)
        }
    };
    if raw.iter().any(|v| !v.is_finite()) {
        return Err(VlmError::Degenerate {
            bbox: raw,
            reason: "a coordinate is not a finite number".into(),
        });
    }
    let (x1, x2) = (raw[0].min(raw[2]), raw[0].max(raw[2]));
    let (y1, y2) = (raw[1].min(raw[3]), raw[1].max(raw[3]));
    let b = [
        (x1 * sx).clamp(0.0, w),
        (y1 * sy).clamp(0.0, h),
        (x2 * sx).clamp(0.0, w),
        (y2 * sy).clamp(0.0, h),
    ];
    if b[2] - b[0] < 1.0 || b[3] - b[1] < 1.0 {
        return Err(VlmError::Degenerate {
            bbox: raw,
            reason: format!("less than a pixel wide or tall inside the {width}x{height} image"),
        });
    }
    Ok(b)
}

/// One box as the model wrote it, before mapping.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RawBox {
    pub coords: [f64; 4],
    pub label: Option<String>,
}

/// The JSON inside a ```json … ``` (or bare ``` … ```) fence, or the whole text.
fn unfence(text: &str) -> &str {
    let t = text.trim();
    if let Some(start) = t.find("```") {
        let rest = &t[start + 3..];
        let rest = rest.strip_prefix("json").unwrap_or(rest);
        let rest = rest.strip_prefix("JSON").unwrap_or(rest);
        if let Some(end) = rest.find("```") {
            return rest[..end].trim();
        }
        return rest.trim();
    }
    t
}

fn four_numbers(v: &Value) -> Option<[f64; 4]> {
    let a = v.as_array()?;
    if a.len() != 4 {
        return None;
    }
    let mut out = [0.0; 4];
    for (o, x) in out.iter_mut().zip(a) {
        *o = x
            .as_f64()
            .or_else(|| x.as_str().and_then(|s| s.trim().parse().ok()))?;
    }
    Some(out)
}

fn boxes_from_json(v: &Value) -> Vec<RawBox> {
    if let Some(coords) = four_numbers(v) {
        return vec![RawBox {
            coords,
            label: None,
        }];
    }
    match v {
        Value::Array(items) => items.iter().flat_map(boxes_from_json).collect(),
        Value::Object(map) => {
            let label = ["label", "name", "object"]
                .iter()
                .find_map(|k| map.get(*k).and_then(Value::as_str))
                .map(str::to_string);
            for key in ["bbox_2d", "bbox", "box", "box_2d", "bounding_box"] {
                if let Some(coords) = map.get(key).and_then(four_numbers) {
                    return vec![RawBox { coords, label }];
                }
            }
            map.values().flat_map(boxes_from_json).collect()
        }
        _ => Vec::new(),
    }
}

/// The first `[a, b, c, d]` of four numbers in free text.
fn boxes_in_prose(text: &str) -> Vec<RawBox> {
    let mut out = Vec::new();
    let bytes = text.as_bytes();
    let mut i = 0;
    while let Some(off) = text[i..].find('[') {
        let start = i + off;
        let Some(len) = text[start..].find(']') else {
            break;
        };
        let inner = &text[start + 1..start + len];
        let nums: Vec<f64> = inner
            .split(',')
            .filter_map(|s| s.trim().parse::<f64>().ok())
            .collect();
        if nums.len() == 4 && inner.split(',').count() == 4 {
            out.push(RawBox {
                coords: [nums[0], nums[1], nums[2], nums[3]],
                label: None,
            });
        }
        i = start + 1;
        if i >= bytes.len() {
            break;
        }
    }
    out
}

/// Every box in a model reply (see the module doc), in order. Errors with the raw text when
/// there is none.
///
/// ```
/// use rgmp::gss::vlm::parse_boxes;
/// let r = "```json\n[{\"bbox_2d\": [10, 20, 110, 220], \"label\": \"fanta\"}]\n```";
/// let b = parse_boxes(r).unwrap();
/// assert_eq!(b[0].coords, [10.0, 20.0, 110.0, 220.0]);
/// assert_eq!(b[0].label.as_deref(), Some("fanta"));
/// assert_eq!(parse_boxes("The box is [1, 2, 3, 4].").unwrap()[0].coords, [1.0, 2.0, 3.0, 4.0]);
/// assert!(parse_boxes("I cannot see a Fanta.").is_err());
/// ```
pub fn parse_boxes(reply: &str) -> Result<Vec<RawBox>, VlmError> {
    let body = unfence(reply);
    let from_json = serde_json::from_str::<Value>(body)
        .map(|v| boxes_from_json(&v))
        .unwrap_or_default();
    let boxes = if from_json.is_empty() {
        boxes_in_prose(reply)
    } else {
        from_json
    };
    if boxes.is_empty() {
        return Err(VlmError::Unparsable {
            what: "a box [x1, y1, x2, y2]",
            raw: reply.to_string(),
        });
    }
    Ok(boxes)
}

/// The skill named in a model reply: JSON `{"skill": ".."}` (fenced or not) or exactly one
/// skill name in the text (`side_grasp`, `lift up`, …). Anything else is an error carrying the
/// raw text.
///
/// ```
/// use rgmp::gss::vlm::parse_skill_reply;
/// use rgmp::Skill;
/// assert_eq!(parse_skill_reply("{\"skill\": \"lift_up\"}").unwrap().0, Skill::LiftUp);
/// assert_eq!(parse_skill_reply("Use a top pinch.").unwrap().0, Skill::TopPinch);
/// assert!(parse_skill_reply("side_grasp or lift_up").is_err());
/// ```
pub fn parse_skill_reply(reply: &str) -> Result<(Skill, Option<String>), VlmError> {
    let body = unfence(reply);
    if let Ok(v) = serde_json::from_str::<Value>(body) {
        if let Some(s) = v.get("skill").and_then(Value::as_str) {
            let skill = skill_from_text(s).ok_or_else(|| VlmError::Unparsable {
                what: "a skill (side_grasp, lift_up or top_pinch)",
                raw: reply.to_string(),
            })?;
            let reason = v.get("reason").and_then(Value::as_str).map(str::to_string);
            return Ok((skill, reason));
        }
    }
    let norm = reply.to_lowercase().replace(['_', '-'], " ");
    let found: Vec<Skill> = Skill::ALL
        .into_iter()
        .filter(|s| norm.contains(&s.as_str().replace('_', " ")))
        .collect();
    match found.as_slice() {
        [one] => Ok((*one, None)),
        _ => Err(VlmError::Unparsable {
            what: "exactly one skill (side_grasp, lift_up or top_pinch)",
            raw: reply.to_string(),
        }),
    }
}

fn skill_from_text(s: &str) -> Option<Skill> {
    s.trim()
        .to_lowercase()
        .replace([' ', '-'], "_")
        .parse::<Skill>()
        .ok()
}

/// Why a VLM call failed. None of these carries the API key.
#[derive(Debug, thiserror::Error)]
pub enum VlmError {
    #[error("VLM config: {message}")]
    Config { message: String },
    #[error("the API key variable {var} is not set in the environment")]
    MissingKey { var: String },
    #[error("VLM request to {url} timed out after {timeout_ms} ms ({attempts} attempts)")]
    Timeout {
        url: String,
        timeout_ms: u128,
        attempts: u32,
    },
    #[error("VLM request to {url} failed with HTTP {status} after {attempts} attempts: {body}")]
    Http {
        url: String,
        status: u16,
        body: String,
        attempts: u32,
    },
    #[error("VLM request to {url} failed after {attempts} attempts: {message}")]
    Transport {
        url: String,
        message: String,
        attempts: u32,
    },
    #[error("VLM response is not an OpenAI chat completion ({reason}): {raw}")]
    BadResponse { reason: String, raw: String },
    #[error("VLM reply has no {what}; raw reply: {raw:?}")]
    Unparsable { what: &'static str, raw: String },
    #[error("VLM box {bbox:?} is unusable: {reason}")]
    Degenerate { bbox: [f64; 4], reason: String },
    #[error("encoding the image as PNG: {0}")]
    Image(String),
}

/// Where and how to reach the VLM.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VlmConfig {
    /// Server root, e.g. `http://127.0.0.1:8000` or `https://dashscope.aliyuncs.com/compatible-mode`;
    /// `/v1/chat/completions` is appended unless the URL already ends with it (or with `/v1`).
    pub base_url: String,
    pub model: String,
    /// Name of the environment variable holding the API key; `None` sends no key.
    pub api_key_env: Option<String>,
    /// Per-attempt timeout for the whole request.
    pub timeout: Duration,
    /// Extra attempts after a transient failure.
    pub retries: u32,
    /// First backoff; doubled each retry.
    pub backoff: Duration,
    pub boxes: BoxConvention,
    pub max_tokens: u32,
}

impl VlmConfig {
    /// Defaults: key from `RGMP_VLM_API_KEY` when set, 30 s timeout, 2 retries, Qwen2.5-VL boxes.
    pub fn new(base_url: &str, model: &str) -> Self {
        VlmConfig {
            base_url: base_url.to_string(),
            model: model.to_string(),
            api_key_env: Some("RGMP_VLM_API_KEY".into()),
            timeout: Duration::from_secs(30),
            retries: 2,
            backoff: Duration::from_millis(250),
            boxes: BoxConvention::QWEN25_DEFAULT,
            max_tokens: 256,
        }
    }

    /// The chat-completions endpoint.
    pub fn endpoint(&self) -> String {
        let b = self.base_url.trim_end_matches('/');
        if b.ends_with("/chat/completions") {
            b.to_string()
        } else if b.ends_with("/v1") {
            format!("{b}/chat/completions")
        } else {
            format!("{b}/v1/chat/completions")
        }
    }
}

/// The API key; never printed.
#[derive(Clone)]
struct Secret(String);

impl std::fmt::Debug for Secret {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("<redacted>")
    }
}

/// One HTTP attempt, as recorded in traces.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Attempt {
    pub status: Option<u16>,
    pub error: Option<String>,
    pub ms: f64,
}

/// A successful chat call.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChatReply {
    /// The assistant message's text, verbatim.
    pub content: String,
    pub attempts: Vec<Attempt>,
}

/// An OpenAI-compatible chat-completions client.
#[derive(Debug, Clone)]
pub struct VlmClient {
    cfg: VlmConfig,
    key: Option<Secret>,
    agent: ureq::Agent,
}

impl VlmClient {
    /// A client; reads the API key from `cfg.api_key_env` when that variable is set (a named
    /// but unset variable is sent no key only if it is the default `RGMP_VLM_API_KEY`;
    /// otherwise it is an error).
    pub fn new(cfg: VlmConfig) -> Result<Self, VlmError> {
        let url = cfg.endpoint();
        if !(url.starts_with("http://") || url.starts_with("https://")) {
            return Err(VlmError::Config {
                message: format!(
                    "base URL {:?} must start with http:// or https://",
                    cfg.base_url
                ),
            });
        }
        if cfg.model.trim().is_empty() {
            return Err(VlmError::Config {
                message: "model name is empty".into(),
            });
        }
        let key = match &cfg.api_key_env {
            None => None,
            Some(var) => match std::env::var(var) {
                Ok(v) if !v.is_empty() => Some(Secret(v)),
                _ if var == "RGMP_VLM_API_KEY" => None,
                _ => return Err(VlmError::MissingKey { var: var.clone() }),
            },
        };
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .timeout_global(Some(cfg.timeout))
            .http_status_as_error(false)
            .build()
            .into();
        Ok(VlmClient { cfg, key, agent })
    }

    pub fn config(&self) -> &VlmConfig {
        &self.cfg
    }

    /// POST one chat request (`messages` as OpenAI JSON) and return the assistant's text.
    pub fn chat(&self, messages: Value) -> Result<ChatReply, VlmError> {
        let url = self.cfg.endpoint();
        let body = json!({
            "model": self.cfg.model,
            "messages": messages,
            "max_tokens": self.cfg.max_tokens,
            "temperature": 0.0,
        })
        .to_string();
        let mut attempts: Vec<Attempt> = Vec::new();
        let total = self.cfg.retries + 1;
        for k in 0..total {
            if k > 0 {
                std::thread::sleep(self.cfg.backoff * 2u32.pow(k - 1));
            }
            let t0 = Instant::now();
            let mut req = self
                .agent
                .post(&url)
                .header("Content-Type", "application/json");
            if let Some(key) = &self.key {
                req = req.header("Authorization", &format!("Bearer {}", key.0));
            }
            let result = req.send(body.as_str());
            let ms = t0.elapsed().as_secs_f64() * 1e3;
            let n = k + 1;
            match result {
                Ok(resp) => {
                    let status = resp.status().as_u16();
                    let text = resp.into_body().read_to_string();
                    attempts.push(Attempt {
                        status: Some(status),
                        error: text.as_ref().err().map(|e| e.to_string()),
                        ms,
                    });
                    let text = match text {
                        Ok(t) => t,
                        Err(e) => {
                            if is_timeout(&e) && n < total {
                                continue;
                            }
                            return Err(transport_error(&url, e, n, &self.cfg));
                        }
                    };
                    if status == 429 || status >= 500 {
                        if n < total {
                            continue;
                        }
                        return Err(VlmError::Http {
                            url,
                            status,
                            body: truncate(&text, 400),
                            attempts: n,
                        });
                    }
                    if !(200..300).contains(&status) {
                        return Err(VlmError::Http {
                            url,
                            status,
                            body: truncate(&text, 400),
                            attempts: n,
                        });
                    }
                    let content = extract_content(&text)?;
                    return Ok(ChatReply { content, attempts });
                }
                Err(e) => {
                    attempts.push(Attempt {
                        status: None,
                        error: Some(e.to_string()),
                        ms,
                    });
                    if n < total {
                        continue;
                    }
                    return Err(transport_error(&url, e, n, &self.cfg));
                }
            }
        }
        unreachable!("the loop returns on its last attempt")
    }

    /// Ask for the target's box: the paper's first VLM call.
    pub fn ground(&self, instruction: &str, image: &RgbImage) -> Result<VlmBoxes, VlmError> {
        let url = png_data_url(image)?;
        let prompt = format!(
            "Please box the target object in the instruction: \"{instruction}\". Reply with \
             JSON only: [{{\"bbox_2d\": [x1, y1, x2, y2], \"label\": \"<object name>\"}}]."
        );
        let messages = json!([{
            "role": "user",
            "content": [
                {"type": "image_url", "image_url": {"url": url}},
                {"type": "text", "text": prompt},
            ]
        }]);
        let reply = self.chat(messages)?;
        let raw = parse_boxes(&reply.content)?;
        let boxes = raw
            .iter()
            .map(|b| map_box(b.coords, self.cfg.boxes, image.width(), image.height()))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(VlmBoxes { raw, boxes, reply })
    }
}

/// The boxes of a grounding reply, mapped to image pixels.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VlmBoxes {
    pub raw: Vec<RawBox>,
    pub boxes: Vec<BoxPx>,
    pub reply: ChatReply,
}

fn is_timeout(e: &ureq::Error) -> bool {
    match e {
        ureq::Error::Timeout(_) => true,
        ureq::Error::Io(io) => matches!(
            io.kind(),
            std::io::ErrorKind::TimedOut | std::io::ErrorKind::WouldBlock
        ),
        _ => false,
    }
}

fn transport_error(url: &str, e: ureq::Error, attempts: u32, cfg: &VlmConfig) -> VlmError {
    if is_timeout(&e) {
        VlmError::Timeout {
            url: url.to_string(),
            timeout_ms: cfg.timeout.as_millis(),
            attempts,
        }
    } else {
        VlmError::Transport {
            url: url.to_string(),
            message: e.to_string(),
            attempts,
        }
    }
}

fn truncate(s: &str, n: usize) -> String {
    if s.chars().count() <= n {
        s.to_string()
    } else {
        format!("{}…", s.chars().take(n).collect::<String>())
    }
}

/// The assistant text of an OpenAI chat-completions response body.
pub fn extract_content(body: &str) -> Result<String, VlmError> {
    let bad = |reason: &str| VlmError::BadResponse {
        reason: reason.to_string(),
        raw: truncate(body, 400),
    };
    let v: Value = serde_json::from_str(body).map_err(|_| bad("not JSON"))?;
    let content = v
        .get("choices")
        .and_then(|c| c.get(0))
        .and_then(|c| c.get("message"))
        .and_then(|m| m.get("content"))
        .ok_or_else(|| bad("no choices[0].message.content"))?;
    match content {
        Value::String(s) => Ok(s.clone()),
        Value::Array(parts) => Ok(parts
            .iter()
            .filter_map(|p| p.get("text").and_then(Value::as_str))
            .collect::<Vec<_>>()
            .join("")),
        _ => Err(bad("content is neither text nor a list of parts")),
    }
}

/// The image as a `data:image/png;base64,…` URL.
pub fn png_data_url(image: &RgbImage) -> Result<String, VlmError> {
    let mut png = std::io::Cursor::new(Vec::new());
    image
        .write_to(&mut png, image::ImageFormat::Png)
        .map_err(|e| VlmError::Image(e.to_string()))?;
    Ok(format!(
        "data:image/png;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(png.into_inner())
    ))
}

/// Grounding by the VLM (the paper's first call). Several boxes that do not overlap are
/// reported as ambiguous rather than picking one.
#[derive(Debug, Clone)]
pub struct VlmGrounder {
    pub client: VlmClient,
}

impl Grounder for VlmGrounder {
    fn name(&self) -> &str {
        "vlm"
    }

    fn ground(&self, instruction: &str, ctx: &GroundingContext) -> Result<Grounding, GroundError> {
        let r = self.client.ground(instruction, ctx.image)?;
        let label = |i: usize| {
            r.raw[i]
                .label
                .clone()
                .unwrap_or_else(|| "target".to_string())
        };
        let first = r.boxes[0];
        if r.boxes.iter().skip(1).any(|b| box_iou(b, &first) < 0.7) {
            return Ok(Grounding::Ambiguous {
                candidates: r
                    .boxes
                    .iter()
                    .enumerate()
                    .map(|(i, b)| Candidate {
                        instance: None,
                        bbox_px: *b,
                        label: label(i),
                        score: 1.0,
                    })
                    .collect(),
            });
        }
        Ok(Grounding::Found(Target {
            bbox_px: first,
            label: label(0),
            score: 1.0,
            raw_reply: Some(r.reply.content.clone()),
            instance: None,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smart_resize_matches_the_processor() {
        // Values from Qwen2.5-VL's smart_resize (factor 28, default budget).
        assert_eq!(smart_resize(480, 640, 28, 3136, 1003520), (476, 644));
        assert_eq!(smart_resize(1080, 1920, 28, 3136, 1003520), (728, 1316));
        assert_eq!(smart_resize(10, 10, 28, 3136, 1003520), (56, 56));
        // 42 / 28 = 1.5 rounds to even (2), 70 / 28 = 2.5 rounds to even (2).
        assert_eq!(smart_resize(42, 70, 28, 1, u64::MAX), (56, 56));
    }

    #[test]
    fn box_replies_in_every_format() {
        let qwen = r#"[{"bbox_2d": [100, 50, 200, 150], "label": "coke"}, {"bbox_2d": [1,2,3,4], "label": "x"}]"#;
        let b = parse_boxes(qwen).unwrap();
        assert_eq!(b.len(), 2);
        assert_eq!(b[0].label.as_deref(), Some("coke"));
        let single = r#"{"bbox_2d": ["10", "20", "30", "40"]}"#;
        assert_eq!(
            parse_boxes(single).unwrap()[0].coords,
            [10.0, 20.0, 30.0, 40.0]
        );
        assert_eq!(
            parse_boxes("[5, 6, 7, 8]").unwrap()[0].coords,
            [5.0, 6.0, 7.0, 8.0]
        );
        let fenced = "Sure!\n```json\n[{\"bbox_2d\": [1, 2, 30, 40], \"label\": \"a\"}]\n```";
        assert_eq!(
            parse_boxes(fenced).unwrap()[0].coords,
            [1.0, 2.0, 30.0, 40.0]
        );
        match parse_boxes("[1, 2, 3]") {
            Err(VlmError::Unparsable { raw, .. }) => assert_eq!(raw, "[1, 2, 3]"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn boxes_are_mapped_and_clamped() {
        let b = map_box(
            [-10.0, 10.0, 700.0, 500.0],
            BoxConvention::Absolute,
            640,
            480,
        )
        .unwrap();
        assert_eq!(b, [0.0, 10.0, 640.0, 480.0]);
        // swapped corners are put in order
        let b = map_box(
            [100.0, 200.0, 50.0, 20.0],
            BoxConvention::Absolute,
            640,
            480,
        )
        .unwrap();
        assert_eq!(b, [50.0, 20.0, 100.0, 200.0]);
        let q = map_box(
            [322.0, 238.0, 644.0, 476.0],
            BoxConvention::QWEN25_DEFAULT,
            640,
            480,
        )
        .unwrap();
        assert!((q[0] - 320.0).abs() < 1e-9 && (q[1] - 240.0).abs() < 1e-9);
        assert!(map_box([700.0, 0.0, 800.0, 10.0], BoxConvention::Absolute, 640, 480).is_err());
        assert!(map_box([f64::NAN, 0.0, 1.0, 1.0], BoxConvention::Absolute, 640, 480).is_err());
    }

    #[test]
    fn chat_content_extraction() {
        let body = r#"{"choices":[{"message":{"role":"assistant","content":"hi"}}]}"#;
        assert_eq!(extract_content(body).unwrap(), "hi");
        let parts = r#"{"choices":[{"message":{"content":[{"type":"text","text":"a"},{"type":"text","text":"b"}]}}]}"#;
        assert_eq!(extract_content(parts).unwrap(), "ab");
        assert!(matches!(
            extract_content("<html>"),
            Err(VlmError::BadResponse { .. })
        ));
        let endpoint = |u: &str| VlmConfig::new(u, "m").endpoint();
        assert_eq!(endpoint("http://h:1/"), "http://h:1/v1/chat/completions");
        assert_eq!(endpoint("http://h:1/v1"), "http://h:1/v1/chat/completions");
        assert_eq!(
            endpoint("http://h/compatible-mode/v1/chat/completions"),
            "http://h/compatible-mode/v1/chat/completions"
        );
    }
}
