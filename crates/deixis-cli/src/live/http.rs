//! The live view, served by deixis itself over plain HTTP: a phone-sized
//! page with the annotated video (MJPEG, which any browser shows in an
//! `<img>`), the state and what to do, the decided window, the
//! share of frames that agree, and Confirm / Cancel buttons.
//!
//! | path | method | what |
//! |---|---|---|
//! | `/` | GET | the page |
//! | `/stream.mjpg` | GET | the annotated frames, `multipart/x-mixed-replace` |
//! | `/frame.jpg` | GET | the latest annotated frame |
//! | `/state` | GET | the state as JSON |
//! | `/confirm`, `/cancel` | POST | the buttons |

use super::{Events, Ui};
use serde_json::json;
use std::io::Read;
use std::sync::mpsc;
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;
use tiny_http::{Header, Method, Request, Response, Server, StatusCode};

/// Video viewers at once (each has a thread of its own).
pub const MAX_VIEWERS: usize = 8;

/// What the page shows, shared between the pipeline and the server.
#[derive(Default)]
pub struct View {
    inner: Mutex<Inner>,
    cv: Condvar,
}

#[derive(Default)]
struct Inner {
    jpeg: Arc<Vec<u8>>,
    seq: u64,
    state: String,
    closed: bool,
    /// MJPEG clients connected.
    viewers: usize,
    /// When `/frame.jpg` was last asked for.
    asked: Option<std::time::Instant>,
}

impl View {
    /// A new annotated frame and the state with it.
    pub fn publish(&self, jpeg: Vec<u8>, state: String) {
        if let Ok(mut g) = self.inner.lock() {
            g.jpeg = Arc::new(jpeg);
            g.seq += 1;
            g.state = state;
        }
        self.cv.notify_all();
    }

    /// Whether anybody looks at the frames (a video client, or a still
    /// asked for in the last 2 s): if not, no frame need be encoded.
    pub fn watched(&self) -> bool {
        self.inner
            .lock()
            .map(|g| g.viewers > 0 || g.seq == 0 || g.asked.is_some_and(|t| t.elapsed() < Duration::from_secs(2)))
            .unwrap_or(false)
    }

    fn viewers(&self) -> usize {
        self.inner.lock().map(|g| g.viewers).unwrap_or(0)
    }

    fn viewer(&self, delta: isize) {
        if let Ok(mut g) = self.inner.lock() {
            g.viewers = g.viewers.saturating_add_signed(delta);
        }
    }

    /// The state alone (no new frame).
    pub fn set_state(&self, state: String) {
        if let Ok(mut g) = self.inner.lock() {
            g.state = state;
        }
    }

    /// The stream is over: MJPEG clients are let go.
    pub fn close(&self) {
        if let Ok(mut g) = self.inner.lock() {
            g.closed = true;
        }
        self.cv.notify_all();
    }

    fn state(&self) -> String {
        self.inner.lock().map(|g| g.state.clone()).unwrap_or_default()
    }

    fn latest(&self) -> Option<Arc<Vec<u8>>> {
        let mut g = self.inner.lock().ok()?;
        g.asked = Some(std::time::Instant::now());
        (g.seq > 0).then(|| g.jpeg.clone())
    }

    /// The next frame after `seq` (waiting up to 2 s), or `None` once closed.
    fn next_after(&self, seq: u64) -> Option<(u64, Arc<Vec<u8>>)> {
        let mut g = self.inner.lock().ok()?;
        loop {
            if g.closed {
                return None;
            }
            if g.seq > seq {
                return Some((g.seq, g.jpeg.clone()));
            }
            let (ng, timeout) = self.cv.wait_timeout(g, Duration::from_secs(2)).ok()?;
            g = ng;
            if timeout.timed_out() && g.seq > 0 {
                // Nothing new: send the last frame again (keeps proxies and
                // phones from giving up on a still scene).
                return Some((g.seq, g.jpeg.clone()));
            }
        }
    }
}

/// MJPEG as a `Read`: one multipart part per new frame.
struct Mjpeg {
    view: Arc<View>,
    seq: u64,
    buf: Vec<u8>,
    at: usize,
}

impl Mjpeg {
    fn new(view: Arc<View>) -> Mjpeg {
        view.viewer(1);
        Mjpeg {
            view,
            seq: 0,
            buf: Vec::new(),
            at: 0,
        }
    }
}

impl Drop for Mjpeg {
    fn drop(&mut self) {
        self.view.viewer(-1);
    }
}

impl Read for Mjpeg {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        if self.at >= self.buf.len() {
            let Some((seq, jpeg)) = self.view.next_after(self.seq) else {
                return Ok(0);
            };
            self.seq = seq;
            self.buf.clear();
            self.buf.extend_from_slice(
                format!(
                    "--frame\r\nContent-Type: image/jpeg\r\nContent-Length: {}\r\n\r\n",
                    jpeg.len()
                )
                .as_bytes(),
            );
            self.buf.extend_from_slice(&jpeg);
            self.buf.extend_from_slice(b"\r\n");
            self.at = 0;
        }
        let n = out.len().min(self.buf.len() - self.at);
        out[..n].copy_from_slice(&self.buf[self.at..self.at + n]);
        self.at += n;
        Ok(n)
    }
}

fn header(k: &str, v: &str) -> Option<Header> {
    Header::from_bytes(k.as_bytes(), v.as_bytes()).ok()
}

fn respond_text(r: Request, code: u16, kind: &str, body: String) {
    let mut resp = Response::from_string(body).with_status_code(StatusCode(code));
    if let Some(h) = header("Content-Type", kind) {
        resp.add_header(h);
    }
    if let Some(h) = header("Cache-Control", "no-store") {
        resp.add_header(h);
    }
    // A client gone before the answer is not our error.
    let _ = r.respond(resp);
}

/// The server's thread.
pub struct Http {
    server: Arc<Server>,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl Drop for Http {
    fn drop(&mut self) {
        self.server.unblock();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// Serves the view on `addr` (`HOST:PORT`; port 0 picks a free one).
pub fn serve(addr: &str, view: Arc<View>, ui: mpsc::Sender<Ui>, events: Events) -> anyhow::Result<Http> {
    let server = Server::http(addr).map_err(|e| anyhow::anyhow!("--http {addr}: cannot listen: {e}"))?;
    let bound = server
        .server_addr()
        .to_ip()
        .map_or_else(|| addr.to_string(), |a| a.to_string());
    let server = Arc::new(server);
    let s = server.clone();
    events.emit(json!({"event": "http", "status": "listening", "url": format!("http://{bound}/")}));
    let handle = std::thread::spawn(move || {
        for r in s.incoming_requests() {
            handle(r, &view, &ui, &events);
        }
    });
    Ok(Http {
        server,
        handle: Some(handle),
    })
}

fn handle(r: Request, view: &Arc<View>, ui: &mpsc::Sender<Ui>, events: &Events) {
    let path = r.url().split('?').next().unwrap_or("").to_string();
    match (r.method(), path.as_str()) {
        (Method::Get, "/") | (Method::Get, "/index.html") => {
            respond_text(r, 200, "text/html; charset=utf-8", PAGE.to_string());
        }
        (Method::Get, "/state") => {
            let s = view.state();
            respond_text(r, 200, "application/json", if s.is_empty() { "{}".into() } else { s });
        }
        (Method::Get, "/frame.jpg") => match view.latest() {
            Some(j) => {
                let mut resp = Response::from_data(j.as_slice().to_vec());
                if let Some(h) = header("Content-Type", "image/jpeg") {
                    resp.add_header(h);
                }
                let _ = r.respond(resp);
            }
            None => respond_text(r, 503, "text/plain", "no frame yet\n".into()),
        },
        (Method::Get, "/stream.mjpg") if view.viewers() >= MAX_VIEWERS => {
            respond_text(
                r,
                503,
                "text/plain",
                format!("at most {MAX_VIEWERS} video viewers at once\n"),
            );
        }
        (Method::Get, "/stream.mjpg") => {
            let view = view.clone();
            let events = events.clone();
            let from = r.remote_addr().map_or_else(|| "?".into(), |a| a.to_string());
            // Each viewer in a thread of its own, until it leaves (a page
            // closed mid-stream is a write that fails: reported, nothing
            // else changes).
            std::thread::spawn(move || {
                let reader = Mjpeg::new(view.clone());
                events.emit(json!({"event": "viewer", "status": "joined", "from": from, "viewers": view.viewers()}));
                let mut headers = Vec::new();
                headers.extend(header("Content-Type", "multipart/x-mixed-replace; boundary=frame"));
                headers.extend(header("Cache-Control", "no-store"));
                let resp = Response::new(StatusCode(200), headers, reader, None, None);
                let why = match r.respond(resp) {
                    Ok(()) => "the stream ended".to_string(),
                    Err(e) => e.to_string(),
                };
                // The reader (moved into the response) is dropped by now.
                events.emit(
                    json!({"event": "viewer", "status": "left", "from": from, "why": why, "viewers": view.viewers()}),
                );
            });
        }
        (Method::Post, "/confirm") | (Method::Post, "/cancel") => {
            let cmd = if path == "/confirm" { Ui::Confirm } else { Ui::Cancel };
            let remote = r.remote_addr().map_or("?".to_string(), |a| a.to_string());
            events.emit(json!({"event": "button", "button": path.trim_start_matches('/'), "from": remote}));
            let ok = ui.send(cmd).is_ok();
            respond_text(
                r,
                if ok { 200 } else { 503 },
                "application/json",
                json!({"ok": ok}).to_string(),
            );
        }
        (_, "/" | "/index.html" | "/state" | "/frame.jpg" | "/stream.mjpg" | "/confirm" | "/cancel") => {
            respond_text(r, 405, "text/plain", "method not allowed\n".into());
        }
        _ => respond_text(r, 404, "text/plain", "not found\n".into()),
    }
}

/// The page: the video, the state, the buttons; phone-sized.
const PAGE: &str = r#"<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>deixis live</title>
<style>
  body { margin: 0; font: 16px/1.4 system-ui, sans-serif; background: #111; color: #eee; }
  main { max-width: 860px; margin: 0 auto; padding: 8px; }
  img { width: 100%; height: auto; background: #000; border-radius: 6px; display: block; }
  #state { font-size: 1.4em; font-weight: 600; margin: 8px 0 2px; }
  #advice { color: #bbb; min-height: 2.8em; }
  #decision { font-size: 1.2em; margin: 6px 0; min-height: 1.5em; }
  .buttons { display: flex; gap: 10px; margin: 10px 0; }
  button { flex: 1; font-size: 1.3em; padding: 16px; border: 0; border-radius: 8px; color: #fff; }
  #confirm { background: #1b8a3a; } #cancel { background: #a8322d; }
  button:disabled { opacity: 0.35; }
  #stats { color: #888; font-size: 0.85em; }
  .decided #state { color: #4fd16f; } .pointing #state { color: #ffd34d; }
</style>
</head>
<body>
<main id="main">
  <img id="video" src="/stream.mjpg" alt="what the drone sees">
  <div id="state">connecting…</div>
  <div id="advice"></div>
  <div id="decision"></div>
  <div class="buttons">
    <button id="confirm" disabled>Confirm</button>
    <button id="cancel" disabled>Cancel</button>
  </div>
  <div id="stats"></div>
</main>
<script>
const $ = (id) => document.getElementById(id);
async function press(what) {
  try { await fetch('/' + what, { method: 'POST' }); } catch (e) {}
  poll();
}
$('confirm').onclick = () => press('confirm');
$('cancel').onclick = () => press('cancel');
async function poll() {
  try {
    const s = await (await fetch('/state', { cache: 'no-store' })).json();
    $('main').className = s.state || '';
    $('state').textContent = s.state || '';
    $('advice').textContent = s.advice || '';
    if (s.window) {
      const c = s.agreement != null ? ' (' + Math.round(100 * s.agreement) + '% of frames agree)' : '';
      const m = s.target_body_m ? ', ' + s.target_body_m.map((x) => x.toFixed(1)).join(' / ') + ' m ahead/right/down' : '';
      $('decision').textContent = 'window ' + s.window + c + m;
    } else { $('decision').textContent = ''; }
    $('confirm').disabled = s.state !== 'decided';
    $('cancel').disabled = !(s.state === 'decided' || s.state === 'pointing');
    $('stats').textContent = (s.fps != null ? s.fps.toFixed(1) + ' frames/s, ' : '') + (s.dropped || 0) + ' dropped';
  } catch (e) { $('state').textContent = 'no connection'; }
}
setInterval(poll, 300);
poll();
</script>
</body>
</html>
"#;
