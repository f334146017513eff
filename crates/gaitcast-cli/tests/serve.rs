//! `gaitcast serve` end to end: a real registry (a finished experiment, a run a live worker
//! holds, a pending one), the server process on loopback, raw HTTP requests, and the page as
//! a real headless browser (Chromium) renders it when one is installed
//! (`GAITCAST_REQUIRE_CHROMIUM=1` makes its absence a failure, as CI sets it).

mod common;

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::Path;
use std::process::{Command, Stdio};

use common::{Background, fails, ok};

/// One raw HTTP/1.1 request: the status code and the body.
fn request(addr: &str, method: &str, path: &str) -> (u16, String) {
    let mut stream = TcpStream::connect(addr).expect("connect");
    write!(
        stream,
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
    )
    .expect("send");
    let mut answer = String::new();
    stream.read_to_string(&mut answer).expect("read");
    let status = answer
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .expect("a status line");
    let body = answer
        .split_once("\r\n\r\n")
        .map(|(_, b)| b.to_owned())
        .unwrap_or_default();
    (status, body)
}

/// The runs the experiment's side file lists, with two more appended: one claimed by this
/// (live) process with a checkpoint, one not claimed at all.
fn add_running_and_pending(d: &Path, name: &str) -> (String, String) {
    let side = d.join(format!("registry/experiments/{name}.json"));
    let mut json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&side).expect("side file")).expect("json");
    let (running, pending) = ("feedfacefeed0001".to_owned(), "feedfacefeed0002".to_owned());
    let runs = json["runs"].as_array_mut().expect("runs");
    runs.push(running.clone().into());
    runs.push(pending.clone().into());
    std::fs::write(&side, serde_json::to_string(&json).expect("json")).expect("write");
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_owned())
        .unwrap_or_else(|_| "unknown-host".into());
    let claims = d.join("registry/claims");
    std::fs::create_dir_all(&claims).expect("claims");
    let claim = serde_json::json!({
        "host": host, "pid": std::process::id(), "token": "t", "since": "2026-12-25T00:00:00Z"
    });
    std::fs::write(claims.join(&running), claim.to_string()).expect("claim");
    let ckpt = d.join("registry/checkpoints").join(&running);
    std::fs::create_dir_all(&ckpt).expect("checkpoints");
    std::fs::write(ckpt.join("a.ckpt"), b"x").expect("checkpoint");
    (running, pending)
}

#[test]
fn serve_lists_live_states_serves_reports_and_refuses_writes_and_escapes() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    common::run_tiny(d, "serve-tiny");
    ok(&["report", "serve-tiny"], d);
    let (running, pending) = add_running_and_pending(d, "serve-tiny");

    // Off loopback only when asked: refused before anything is bound.
    assert!(fails(&["serve", "--listen", "0.0.0.0:0"], d).contains("not a loopback address"));

    let mut child = Command::new(common::bin())
        .args(["serve", "--listen", "127.0.0.1:0", "--refresh", "7"])
        .current_dir(d)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("serve");
    let stdout = child.stdout.take().expect("stdout");
    let server = Background(child);
    let mut line = String::new();
    BufReader::new(stdout).read_line(&mut line).expect("a line");
    let addr = line
        .split("http://")
        .nth(1)
        .and_then(|rest| rest.split('/').next())
        .unwrap_or_else(|| panic!("no address in {line:?}"))
        .to_owned();

    let (status, index) = request(&addr, "GET", "/");
    assert_eq!(status, 200);
    let index = index.replace("&#x2f;", "/");
    let row = &index[index
        .find("data-experiment=\"serve-tiny\"")
        .expect("the experiment")..];
    let row = &row[..row.find("</tr>").expect("row end")];
    for (stat, n) in [("done", 3), ("running", 1), ("pending", 1)] {
        assert!(
            row.contains(&format!("data-stat=\"{stat}\">{n}<")),
            "{stat} {n}: {row}"
        );
    }
    assert!(row.contains("href=\"/reports/serve-tiny/\""), "{row}");
    assert!(index.contains("content=\"7\""), "refresh");

    let (status, page) = request(&addr, "GET", "/experiments/serve-tiny");
    assert_eq!(status, 200);
    assert_eq!(page.matches("data-state=\"done\"").count(), 3);
    let at = page
        .find(&format!("data-run=\"{running}\" data-state=\"running\""))
        .expect("the claimed run is running");
    assert!(
        page[at..].contains(&format!("pid {}", std::process::id())),
        "the worker is named"
    );
    assert!(page[at..].contains("1 training(s) checkpointed"));
    assert!(page.contains(&format!("data-run=\"{pending}\" data-state=\"pending\"")));

    let (status, report) = request(&addr, "GET", "/reports/serve-tiny/");
    assert_eq!(status, 200);
    assert!(report.contains("data-section="), "the rendered report");
    // Nothing outside reports/, nothing written, nothing unknown.
    for path in [
        "/reports/../registry/gaitcast.duckdb",
        "/reports/%2e%2e/registry/gaitcast.duckdb",
        "/reports/serve-tiny/../../registry/experiments/serve-tiny.json",
        "/experiments/no-such",
        "/registry/gaitcast.duckdb",
    ] {
        assert_eq!(request(&addr, "GET", path).0, 404, "{path}");
    }
    assert_eq!(request(&addr, "POST", "/").0, 405);
    assert_eq!(request(&addr, "DELETE", "/experiments/serve-tiny").0, 405);
    let (status, body) = request(&addr, "HEAD", "/");
    assert_eq!((status, body.as_str()), (200, ""));

    // A real browser: the page it renders from the server lists the experiment, and (when
    // GAITCAST_SERVE_SCREENSHOT names a file) a screenshot of it.
    let chromium =
        std::env::var("GAITCAST_CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
    if !Path::new(&chromium).is_file() {
        assert!(
            std::env::var("GAITCAST_REQUIRE_CHROMIUM").is_err(),
            "GAITCAST_REQUIRE_CHROMIUM is set and {chromium} is missing"
        );
        eprintln!("serve: no headless browser at {chromium}; the browser check did not run");
        drop(server);
        return;
    }
    let browser = |extra: &[&str]| {
        Command::new(&chromium)
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--hide-scrollbars",
            ])
            .args(extra)
            .arg(format!("http://{addr}/"))
            .output()
            .expect("chromium runs")
    };
    let dom = String::from_utf8_lossy(&browser(&["--dump-dom"]).stdout).into_owned();
    assert!(
        dom.contains("data-experiment=\"serve-tiny\"") && dom.contains("<progress"),
        "the browser's DOM: {dom}"
    );
    if let Ok(shot) = std::env::var("GAITCAST_SERVE_SCREENSHOT") {
        browser(&["--window-size=1300,700", &format!("--screenshot={shot}")]);
        let bytes = std::fs::read(&shot).expect("the screenshot");
        assert!(bytes.starts_with(b"\x89PNG"), "a PNG");
        eprintln!("serve: screenshot at {shot} ({} bytes)", bytes.len());
    }
    drop(server);
}
