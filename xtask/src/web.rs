//! `cargo xtask web`: the MazeBase page (`harness/web/`) built into `target/web/`, served on
//! localhost, and tested in headless Chromium through chromedriver's WebDriver protocol.
//!
//! - `cargo xtask web`: build the site (index.html, app.js, hgr_web.wasm, agent.hgrb).
//! - `cargo xtask web --serve [--port N]`: build, then serve it until interrupted.
//! - `cargo xtask web --check`: build, serve on a free port, and drive Chromium: the page's
//!   trajectories for seeds 1–3 of the committed agent equal the golden traces (both
//!   decodings), the arrow keys move the agent, a corrupt or truncated blob shows the
//!   runtime's error and leaves the page working, and a screenshot goes to
//!   `target/web/screenshot.png`.
//!
//! The HTTP server and the WebDriver client are a few dozen lines over `std::net`: the
//! server only answers GETs for the site's files, the client only talks to a chromedriver
//! this process started on loopback.
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use serde_json::{Value, json};

use crate::{root, run_in, target_dir};

/// The committed agent the page loads by default, and whose golden traces the test replays.
const FIXTURE: &str = "maze9-task3-hgr";
/// The most bytes the page's module may have (issue 29's goal, 100 KB).
const WASM_BUDGET: u64 = 100_000;
/// The page's seeds the browser test plays.
const SEEDS: [u64; 3] = [1, 2, 3];

/// The site's folder.
pub(crate) fn site_dir() -> PathBuf {
    target_dir().join("web")
}

/// `cargo xtask web [--serve [--port N] | --check]`.
pub(crate) fn web(args: &[String]) -> Result<()> {
    let usage = "usage: cargo xtask web [--serve [--port N] | --check]";
    let (mut serve_it, mut check_it, mut port) = (false, false, 8080u16);
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--serve" => serve_it = true,
            "--check" => check_it = true,
            "--port" => {
                let v = it
                    .next()
                    .with_context(|| format!("--port needs a value; {usage}"))?;
                port = v
                    .parse()
                    .with_context(|| format!("--port `{v}`: not a port number; {usage}"))?;
            }
            _ => bail!("{usage}"),
        }
    }
    if serve_it && check_it {
        bail!("--serve and --check do not go together; {usage}");
    }
    let dir = build()?;
    if check_it {
        let Checked { passed, failed, .. } = check(&dir, None)?;
        if failed > 0 {
            bail!("web: {failed} browser check(s) failed ({passed} passed)");
        }
        return Ok(());
    }
    if serve_it {
        let listener = TcpListener::bind(("127.0.0.1", port))
            .with_context(|| format!("could not listen on 127.0.0.1:{port} (try --port N)"))?;
        eprintln!(
            "serving {} on http://127.0.0.1:{port}/ (Ctrl-C stops)",
            dir.display()
        );
        serve(listener, dir);
    }
    Ok(())
}

/// Builds the module and puts the site together in `target/web/`; returns the folder.
pub(crate) fn build() -> Result<PathBuf> {
    let harness = root().join("harness");
    run_in(
        &harness,
        "cargo",
        &[
            "build",
            "--profile",
            "web",
            "-p",
            "hgr-web",
            "--target",
            "wasm32-unknown-unknown",
        ],
    )?;
    let dir = site_dir();
    std::fs::create_dir_all(&dir).with_context(|| format!("could not create {}", dir.display()))?;
    let wasm = target_dir().join("harness/wasm32-unknown-unknown/web/hgr_web.wasm");
    let site = harness.join("web/site");
    let files = [
        (site.join("index.html"), "index.html"),
        (site.join("app.js"), "app.js"),
        (wasm, "hgr_web.wasm"),
        (
            root().join("fixtures").join(FIXTURE).join("agent.hgrb"),
            "agent.hgrb",
        ),
    ];
    for (from, name) in files {
        std::fs::copy(&from, dir.join(name))
            .with_context(|| format!("could not copy {} into {}", from.display(), dir.display()))?;
    }
    eprintln!(
        "web: built {} (hgr_web.wasm {} bytes)",
        dir.display(),
        wasm_bytes(&dir)?
    );
    Ok(dir)
}

/// Size of the site's module, bytes.
pub(crate) fn wasm_bytes(dir: &Path) -> Result<u64> {
    let path = dir.join("hgr_web.wasm");
    Ok(std::fs::metadata(&path)
        .with_context(|| format!("could not read {}", path.display()))?
        .len())
}

// ---- the static server ---------------------------------------------------------------

/// Answers GETs for the files of `dir` until the process ends.
fn serve(listener: TcpListener, dir: PathBuf) {
    for stream in listener.incoming().flatten() {
        let dir = dir.clone();
        std::thread::spawn(move || {
            let _ = answer(stream, &dir);
        });
    }
}

/// The site file a request target names (`/` is `index.html`), or `None`: only plain
/// names in the site's folder, no subfolders, no dot files, so nothing outside it.
fn site_file(target: &str) -> Option<&str> {
    let path = target.split('?').next().unwrap_or("/");
    let name = if path == "/" {
        "index.html"
    } else {
        path.strip_prefix('/')?
    };
    let plain = !name.is_empty()
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "._-".contains(c));
    plain.then_some(name)
}

fn answer(mut stream: TcpStream, dir: &Path) -> std::io::Result<()> {
    let mut reader = BufReader::new(stream.try_clone()?);
    let mut request = String::new();
    reader.read_line(&mut request)?;
    // The rest of the head, unread.
    loop {
        let mut line = String::new();
        if reader.read_line(&mut line)? == 0 || line == "\r\n" || line == "\n" {
            break;
        }
    }
    let mut parts = request.split_whitespace();
    let (method, target) = (parts.next().unwrap_or(""), parts.next().unwrap_or("/"));
    let name = site_file(target);
    let body = match (method, name) {
        ("GET", Some(name)) => std::fs::read(dir.join(name)).ok(),
        _ => None,
    };
    let name = name.unwrap_or("");
    let kind = match name.rsplit('.').next() {
        Some("html") => "text/html; charset=utf-8",
        Some("js") => "text/javascript; charset=utf-8",
        Some("wasm") => "application/wasm",
        Some("png") => "image/png",
        _ => "application/octet-stream",
    };
    match body {
        Some(body) => {
            write!(
                stream,
                "HTTP/1.1 200 OK\r\nContent-Type: {kind}\r\nContent-Length: {}\r\nCache-Control: no-store\r\nConnection: close\r\n\r\n",
                body.len()
            )?;
            stream.write_all(&body)?;
        }
        None => {
            let msg = b"not found\n";
            write!(
                stream,
                "HTTP/1.1 404 Not Found\r\nContent-Type: text/plain\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
                msg.len()
            )?;
            stream.write_all(msg)?;
        }
    }
    stream.flush()
}

// ---- WebDriver -----------------------------------------------------------------------

/// A free loopback port (bound and released; chromedriver takes it a moment later).
fn free_port() -> Result<u16> {
    Ok(TcpListener::bind(("127.0.0.1", 0))
        .context("could not bind a loopback port")?
        .local_addr()?
        .port())
}

/// One HTTP/1.1 request to loopback `port`; returns the status and the body.
fn http(port: u16, method: &str, path: &str, body: Option<&Value>) -> Result<(u16, Vec<u8>)> {
    let mut stream = TcpStream::connect(("127.0.0.1", port))
        .with_context(|| format!("could not connect to 127.0.0.1:{port}"))?;
    stream.set_read_timeout(Some(Duration::from_secs(120)))?;
    let payload = body.map(|b| b.to_string()).unwrap_or_default();
    write!(
        stream,
        "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: application/json; charset=utf-8\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{payload}",
        payload.len()
    )?;
    // chromedriver keeps the connection open whatever the request says, so the body is
    // read by its length (or its chunks), not to the end of the stream.
    let mut reader = BufReader::new(stream);
    let mut head = String::new();
    loop {
        let mut line = String::new();
        if reader.read_line(&mut line)? == 0 {
            bail!("the connection to 127.0.0.1:{port} closed inside a response head");
        }
        if line == "\r\n" {
            break;
        }
        head.push_str(&line.to_ascii_lowercase());
    }
    let status = head
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .context("an HTTP response without a status")?;
    let header = |name: &str| {
        head.lines()
            .find_map(|l| l.strip_prefix(name))
            .map(|v| v.trim().to_string())
    };
    let body = if header("transfer-encoding:").is_some_and(|v| v.contains("chunked")) {
        let mut body = Vec::new();
        loop {
            let mut line = String::new();
            reader.read_line(&mut line)?;
            let size = usize::from_str_radix(line.split(';').next().unwrap_or("").trim(), 16)
                .context("a bad chunk size")?;
            let mut chunk = vec![0; size + 2];
            reader.read_exact(&mut chunk)?;
            if size == 0 {
                break body;
            }
            body.extend_from_slice(&chunk[..size]);
        }
    } else {
        let len: usize = header("content-length:")
            .and_then(|v| v.parse().ok())
            .context("an HTTP response without a length")?;
        let mut body = vec![0; len];
        reader.read_exact(&mut body)?;
        body
    };
    Ok((status, body))
}

/// chromedriver and one browser session, ended on drop.
struct Browser {
    driver: Child,
    port: u16,
    session: String,
    _profile: TempDir,
}

/// A folder removed on drop (Chromium's fresh profile).
struct TempDir(PathBuf);

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

impl Browser {
    /// Starts chromedriver on a free port and a headless Chromium session.
    fn start() -> Result<Browser> {
        let port = free_port()?;
        let driver = Command::new("chromedriver")
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .context("could not start chromedriver (`cargo xtask setup` installs it)")?;
        let profile = TempDir(target_dir().join(format!("web-profile-{port}")));
        let mut browser = Browser {
            driver,
            port,
            session: String::new(),
            _profile: profile,
        };
        let t0 = Instant::now();
        loop {
            if let Ok((200, body)) = http(port, "GET", "/status", None) {
                let v: Value = serde_json::from_slice(&body).unwrap_or(Value::Null);
                if v["value"]["ready"].as_bool() == Some(true) {
                    break;
                }
            }
            if t0.elapsed() > Duration::from_secs(20) {
                bail!("chromedriver did not become ready on port {port} within 20 s");
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        let profile = browser._profile.0.display().to_string();
        let caps = json!({"capabilities": {"alwaysMatch": {
            "browserName": "chrome",
            "goog:chromeOptions": {
                "binary": "/usr/bin/chromium",
                // As root in CI: no sandbox; no network beyond loopback, so nothing that
                // phones home.
                "args": ["--headless=new", "--no-sandbox", "--disable-gpu",
                    "--disable-dev-shm-usage", "--disable-quic", "--no-first-run",
                    "--disable-background-networking", "--disable-component-update",
                    "--disable-sync", "--window-size=1200,1000",
                    format!("--user-data-dir={profile}")],
            }
        }}});
        let v = browser.call("POST", "/session", Some(&caps))?;
        browser.session = v["sessionId"]
            .as_str()
            .context("chromedriver's new session has no id")?
            .to_string();
        Ok(browser)
    }

    /// A WebDriver command; returns its `value`, or the driver's error as an error.
    fn call(&self, method: &str, path: &str, body: Option<&Value>) -> Result<Value> {
        let (status, raw) = http(self.port, method, path, body)?;
        let v: Value = serde_json::from_slice(&raw)
            .with_context(|| format!("chromedriver's answer to {method} {path} is not JSON"))?;
        let value = v["value"].clone();
        if status != 200 || value.get("error").is_some() {
            bail!(
                "WebDriver {method} {path}: {} {}",
                value["error"].as_str().unwrap_or("error"),
                value["message"].as_str().unwrap_or("")
            );
        }
        Ok(value)
    }

    fn session_call(&self, method: &str, path: &str, body: Option<&Value>) -> Result<Value> {
        self.call(method, &format!("/session/{}{path}", self.session), body)
    }

    fn go(&self, url: &str) -> Result<()> {
        self.session_call("POST", "/url", Some(&json!({ "url": url })))?;
        Ok(())
    }

    /// Runs `script` (a function body; `arguments` are `args`) in the page.
    fn js(&self, script: &str, args: Value) -> Result<Value> {
        self.session_call(
            "POST",
            "/execute/sync",
            Some(&json!({ "script": script, "args": args })),
        )
    }

    fn element(&self, css: &str) -> Result<String> {
        let v = self.session_call(
            "POST",
            "/element",
            Some(&json!({"using": "css selector", "value": css})),
        )?;
        v.as_object()
            .and_then(|o| o.values().next())
            .and_then(Value::as_str)
            .map(str::to_string)
            .with_context(|| format!("no element `{css}`"))
    }

    /// A real click on the element `css` (through the browser's input, not a script).
    fn click(&self, css: &str) -> Result<()> {
        let id = self.element(css)?;
        self.session_call("POST", &format!("/element/{id}/click"), Some(&json!({})))?;
        Ok(())
    }

    /// Key presses sent to the element `css` (WebDriver's key codes for the arrows).
    fn keys(&self, css: &str, text: &str) -> Result<()> {
        let id = self.element(css)?;
        self.session_call(
            "POST",
            &format!("/element/{id}/value"),
            Some(&json!({ "text": text })),
        )?;
        Ok(())
    }

    /// Polls `script` until it returns `true`.
    fn wait_for(&self, script: &str, what: &str, limit: Duration) -> Result<()> {
        let t0 = Instant::now();
        while self.js(script, json!([]))?.as_bool() != Some(true) {
            if t0.elapsed() > limit {
                bail!("{what} did not happen within {} s", limit.as_secs());
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        Ok(())
    }

    fn screenshot(&self, path: &Path) -> Result<()> {
        let v = self.session_call("GET", "/screenshot", None)?;
        let png = base64_decode(v.as_str().context("the screenshot is not a string")?)?;
        std::fs::write(path, png).with_context(|| format!("could not write {}", path.display()))
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        if !self.session.is_empty() {
            let _ = self.call("DELETE", &format!("/session/{}", self.session), None);
        }
        let _ = self.driver.kill();
        let _ = self.driver.wait();
    }
}

fn base64_decode(s: &str) -> Result<Vec<u8>> {
    let value = |c: u8| -> Result<u32> {
        Ok(match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            _ => bail!("a byte that is not base64: {c:#04x}"),
        }
        .into())
    };
    let clean: Vec<u8> = s
        .bytes()
        .filter(|c| !c.is_ascii_whitespace() && *c != b'=')
        .collect();
    let mut out = Vec::with_capacity(clean.len() * 3 / 4);
    for chunk in clean.chunks(4) {
        let mut n = 0u32;
        for (i, &c) in chunk.iter().enumerate() {
            n |= value(c)? << (18 - 6 * i);
        }
        let bytes = n.to_be_bytes();
        out.extend_from_slice(&bytes[1..chunk.len()]);
    }
    Ok(out)
}

// ---- the browser test ----------------------------------------------------------------

/// Serves `dir` on a free port, starts the browser on the page, and waits until it is up.
fn open_page(dir: &Path) -> Result<Browser> {
    let listener = TcpListener::bind(("127.0.0.1", 0)).context("could not bind a loopback port")?;
    let port = listener.local_addr()?.port();
    let dir = dir.to_path_buf();
    std::thread::spawn(move || serve(listener, dir));
    let browser = Browser::start()?;
    browser.go(&format!("http://127.0.0.1:{port}/"))?;
    browser.wait_for(
        "return !!(window.hgr && window.hgr.ready);",
        "the page's start",
        Duration::from_secs(30),
    )?;
    Ok(browser)
}

/// Plays `seed` with `decoding` (0 deployed, 1 greedy) through the page's controls: the
/// seed and decoding fields set, then real clicks on reset and play, until done. Returns
/// the page's trace.
fn play_seed(b: &Browser, seed: u64, decoding: u32) -> Result<String> {
    b.js(
        "document.getElementById('seed').value = arguments[0];
         document.getElementById('decoding').value = arguments[1];
         document.getElementById('speed').value = document.getElementById('speed').max;",
        json!([seed.to_string(), decoding.to_string()]),
    )?;
    b.click("#reset")?;
    b.click("#play")?;
    b.wait_for(
        "return window.hgr.done();",
        "the episode's end",
        Duration::from_secs(60),
    )?;
    Ok(b.js("return window.hgr.trace();", json!([]))?
        .as_str()
        .unwrap_or("")
        .to_string())
}

/// What [`check`] found.
#[derive(Debug, Default)]
pub(crate) struct Checked {
    /// Checks passed and failed (each printed as `ok`/`FAIL`).
    pub(crate) passed: u64,
    pub(crate) failed: u64,
    /// One agent step in the page, µs (median of the batches asked for).
    pub(crate) step_us: Option<f64>,
}

/// The browser test. With `bench`, also measures one agent step in the page (µs, median of
/// `bench` batches of 2000 steps).
pub(crate) fn check(dir: &Path, bench: Option<usize>) -> Result<Checked> {
    let b = open_page(dir)?;
    let (mut passed, mut failed, mut step_us) = (0u64, 0u64, None);
    let mut report = |ok: bool, what: &str, detail: &str| {
        if ok {
            passed += 1;
            println!("web: ok   {what}");
        } else {
            failed += 1;
            println!("web: FAIL {what}: {detail}");
        }
    };
    let loaded = b.js(
        "return document.getElementById('agent').textContent;",
        json!([]),
    )?;
    let loaded = loaded.as_str().unwrap_or("");
    let page_error = b.js("return window.hgr.error();", json!([]))?;
    report(
        loaded.contains("9×9") && page_error.as_str() == Some(""),
        "the page loads the committed agent",
        &format!("agent: {loaded:?}, error: {page_error}"),
    );
    let bytes = wasm_bytes(dir)?;
    report(
        bytes <= WASM_BUDGET,
        &format!("hgr_web.wasm is {bytes} bytes, within {WASM_BUDGET}"),
        "over the size budget",
    );
    let fixtures = root().join("fixtures").join(FIXTURE);
    let golden = |seed: u64, decoding: u32| -> Result<String> {
        let name = if decoding == 1 {
            format!("seed-{seed}.trace")
        } else {
            format!("seed-{seed}.effective.trace")
        };
        std::fs::read_to_string(fixtures.join(&name))
            .with_context(|| format!("could not read fixtures/{FIXTURE}/{name}"))
    };
    for seed in SEEDS {
        for (decoding, label) in [(1, "greedy"), (0, "deployed")] {
            let trace = play_seed(&b, seed, decoding)?;
            let expected = golden(seed, decoding)?;
            let first_diff = trace
                .lines()
                .zip(expected.lines())
                .position(|(a, e)| a != e)
                .map_or_else(
                    || {
                        format!(
                            "{} lines against {}",
                            trace.lines().count(),
                            expected.lines().count()
                        )
                    },
                    |i| {
                        format!(
                            "line {}: {:?}, expected {:?}",
                            i + 1,
                            trace.lines().nth(i),
                            expected.lines().nth(i)
                        )
                    },
                );
            report(
                trace == expected,
                &format!("seed {seed} {label}: the page's trajectory is the golden trace"),
                &first_diff,
            );
        }
    }
    // A person's move: the right arrow on seed 1's start, then the agent plays on.
    b.js("document.getElementById('seed').value = '1';", json!([]))?;
    b.click("#reset")?;
    b.keys("body", "\u{E014}")?;
    let trace = b.js("return window.hgr.trace();", json!([]))?;
    let trace = trace.as_str().unwrap_or("");
    report(
        trace.lines().nth(1)
            == Some("step=0 action=right pos=6,7 key=8,0 door=closed reward=00000000 done=0"),
        "the right arrow key moves the agent (seed 1)",
        &format!("{:?}", trace.lines().nth(1)),
    );
    // Editing: a real click on the board's centre cell toggles a wall there (seed 1's
    // (4, 4) is floor), and a map with two agents is refused by the runtime's parser.
    b.js(
        "document.getElementById('edit').checked = true;
         document.getElementById('seed').value = '1';",
        json!([]),
    )?;
    b.click("#reset")?;
    b.click("#board")?;
    let centre = b.js(
        "const p = window.hgr.page; return [p.grid[4][4][1], window.hgr.trace()];",
        json!([]),
    )?;
    report(
        centre[0] == "#" && centre[1].as_str().is_some_and(|t| t.contains(" seed=0 ")),
        "a click in edit mode puts a wall on the cell, and the episode starts from the map",
        &centre.to_string(),
    );
    let refused = b.js(
        "const g = window.hgr.page.grid.map((r) => r.map((c) => [...c]));
         g[0][0][0] = '@'; g[8][8][0] = '@';
         window.hgr.applyMap(g);
         return window.hgr.error();",
        json!([]),
    )?;
    let refused = refused.as_str().unwrap_or("");
    report(
        refused.starts_with("That map is not valid:"),
        "a map with two agents is refused with the parser's message",
        refused,
    );
    b.js(
        "document.getElementById('edit').checked = false;",
        json!([]),
    )?;
    // Bad blobs: the runtime's error on the page, and the committed agent still playing.
    for (what, script, expect) in [
        (
            "a corrupt blob",
            "const x = new XMLHttpRequest(); x.open('GET', 'agent.hgrb', false);
             x.overrideMimeType('text/plain; charset=x-user-defined'); x.send();
             const bytes = Uint8Array.from(x.responseText, (c) => c.charCodeAt(0) & 255);
             bytes[bytes.length >> 1] ^= 0x40;
             window.hgr.loadBlobBytes(bytes, 'corrupt.hgrb');
             return window.hgr.error();",
            "checksum",
        ),
        (
            "a truncated blob",
            "const x = new XMLHttpRequest(); x.open('GET', 'agent.hgrb', false);
             x.overrideMimeType('text/plain; charset=x-user-defined'); x.send();
             const bytes = Uint8Array.from(x.responseText, (c) => c.charCodeAt(0) & 255);
             window.hgr.loadBlobBytes(bytes.slice(0, 300), 'truncated.hgrb');
             return window.hgr.error();",
            "truncated",
        ),
    ] {
        let shown = b.js(script, json!([]))?;
        let shown = shown.as_str().unwrap_or("");
        report(
            shown.contains("Could not load") && shown.contains(expect),
            &format!("{what} shows the runtime's error"),
            shown,
        );
    }
    let trace = play_seed(&b, 2, 0)?;
    report(
        trace == golden(2, 0)?,
        "after the bad blobs the page still plays the committed agent (seed 2)",
        "its trace differs from the golden one",
    );
    // The screenshot: seed 1, a dozen steps in, so the path, the teacher's decisions and
    // the probabilities show.
    b.js(
        "document.getElementById('seed').value = '1';
         document.getElementById('decoding').value = '0';",
        json!([]),
    )?;
    b.click("#reset")?;
    for _ in 0..12 {
        b.click("#step")?;
    }
    let shot = dir.join("screenshot.png");
    b.screenshot(&shot)?;
    eprintln!("web: wrote {}", shot.display());
    if let Some(batches) = bench {
        let mut us: Vec<f64> = (0..batches)
            .map(|_| {
                b.js("return window.hgr.bench(2000);", json!([]))
                    .map(|v| v.as_f64().unwrap_or(f64::NAN))
            })
            .collect::<Result<_>>()?;
        us.sort_by(f64::total_cmp);
        let median = us[us.len() / 2];
        println!("web: one agent step in the page: {median:.2} µs (median of {batches} × 2000)");
        step_us = Some(median);
    }
    Ok(Checked {
        passed,
        failed,
        step_us,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_server_serves_plain_names_in_its_folder_only() {
        assert_eq!(site_file("/"), Some("index.html"));
        assert_eq!(site_file("/app.js?v=1"), Some("app.js"));
        assert_eq!(site_file("/hgr_web.wasm"), Some("hgr_web.wasm"));
        for bad in [
            "/../Cargo.toml",
            "/a/b.js",
            "/.hidden",
            "/%2e%2e/x",
            "app.js",
        ] {
            assert_eq!(site_file(bad), None, "{bad}");
        }
    }

    #[test]
    fn base64_decodes_what_chromedriver_sends() {
        assert_eq!(base64_decode("aGdy").unwrap(), b"hgr");
        assert_eq!(base64_decode("aGdyIQ==").unwrap(), b"hgr!");
        assert_eq!(base64_decode("aGdyIQ").unwrap(), b"hgr!");
        assert_eq!(base64_decode("iVBORw0KGgo=").unwrap(), b"\x89PNG\r\n\x1a\n");
        assert!(base64_decode("a*b").is_err());
    }
}
