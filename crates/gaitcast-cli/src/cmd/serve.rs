//! `gaitcast serve`: a read-only web page over the checkout's registry and reports, on
//! loopback by default.
//!
//! - `/`: every experiment with its runs' states (done, failed, running, pending), a progress
//!   bar, a link to its rendered report, and the comparison pages;
//! - `/experiments/<name>`: its runs, each with its state, wall and CPU time, peak memory, and a
//!   running run's worker and progress;
//! - `/reports/<path>`: the rendered pages under `reports/` as they are on disk.
//!
//! The states come from the registry's files (`gaitcast_runner::live`), never from the catalog,
//! so the page is live while `gaitcast run` writes. Only `GET` and `HEAD` are answered; a path
//! that leaves `reports/` (`..`, a link out of it) is not found. One request at a time: it is a
//! lab's own browser, not a public site.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::Path;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::Args;
use gaitcast_layout::Checkout;
use gaitcast_report::{BrowseData, BrowseExperiment, BrowseLink, BrowseRun};

#[derive(Args, Debug)]
pub struct ServeArgs {
    /// The address to listen on; port 0 picks a free one (the address is printed). An address
    /// off loopback needs --allow-remote.
    #[arg(long, default_value = "127.0.0.1:8765")]
    pub listen: SocketAddr,
    /// Listen on an address that is not loopback (the pages are then readable by anyone who can
    /// reach it; they show runs, errors and paths, and nothing is authenticated).
    #[arg(long)]
    pub allow_remote: bool,
    /// Seconds after which a page reloads itself.
    #[arg(long, default_value_t = 5)]
    pub refresh: u32,
    /// Answer this many requests, then stop (for scripts and tests); without it, serve until
    /// interrupted.
    #[arg(long)]
    pub requests: Option<usize>,
}

pub fn run(a: &ServeArgs) -> Result<()> {
    if !a.listen.ip().is_loopback() && !a.allow_remote {
        bail!(
            "serve: {} is not a loopback address; pass --allow-remote to serve it off this machine",
            a.listen
        );
    }
    let checkout = Checkout::new(std::env::current_dir().context("the current folder")?);
    let listener =
        TcpListener::bind(a.listen).with_context(|| format!("serve: listen on {}", a.listen))?;
    let addr = listener.local_addr().context("serve: the bound address")?;
    println!(
        "serving {} at http://{addr}/",
        checkout.registry().display()
    );
    std::io::stdout().flush().ok();
    let mut answered = 0usize;
    for stream in listener.incoming() {
        let Ok(stream) = stream else { continue };
        if let Err(e) = answer(&checkout, a.refresh, stream) {
            eprintln!("serve: {e:#}");
        }
        answered += 1;
        if a.requests.is_some_and(|n| answered >= n) {
            break;
        }
    }
    Ok(())
}

/// Reads one request and writes its answer.
fn answer(checkout: &Checkout, refresh: u32, mut stream: TcpStream) -> Result<()> {
    stream.set_read_timeout(Some(Duration::from_secs(10))).ok();
    let mut reader = BufReader::new(stream.try_clone().context("clone the connection")?);
    let mut line = String::new();
    reader
        .by_ref()
        .take(8 * 1024)
        .read_line(&mut line)
        .context("read the request line")?;
    // Headers are read and ignored, up to the blank line.
    let mut header = String::new();
    loop {
        header.clear();
        let n = reader
            .by_ref()
            .take(8 * 1024)
            .read_line(&mut header)
            .unwrap_or(0);
        if n == 0 || header == "\r\n" || header == "\n" {
            break;
        }
    }
    let mut parts = line.split_whitespace();
    let (method, target) = (parts.next().unwrap_or(""), parts.next().unwrap_or(""));
    let head = method == "HEAD";
    let response = if method != "GET" && !head {
        Response::text(405, "only GET and HEAD: this server only reads\n")
    } else {
        route(checkout, refresh, target)
    };
    response.write(&mut stream, head)
}

struct Response {
    status: u16,
    content_type: &'static str,
    body: Vec<u8>,
}

impl Response {
    fn text(status: u16, body: &str) -> Self {
        Self {
            status,
            content_type: "text/plain; charset=utf-8",
            body: body.as_bytes().to_vec(),
        }
    }

    fn html(body: String) -> Self {
        Self {
            status: 200,
            content_type: "text/html; charset=utf-8",
            body: body.into_bytes(),
        }
    }

    fn write(&self, stream: &mut TcpStream, head: bool) -> Result<()> {
        let reason = match self.status {
            200 => "OK",
            404 => "Not Found",
            405 => "Method Not Allowed",
            _ => "Internal Server Error",
        };
        let allow = if self.status == 405 {
            "Allow: GET, HEAD\r\n"
        } else {
            ""
        };
        write!(
            stream,
            "HTTP/1.1 {} {reason}\r\nContent-Type: {}\r\nContent-Length: {}\r\n{allow}\
             Cache-Control: no-store\r\nX-Content-Type-Options: nosniff\r\nConnection: close\r\n\r\n",
            self.status,
            self.content_type,
            self.body.len()
        )?;
        if !head {
            stream.write_all(&self.body)?;
        }
        stream.flush()?;
        Ok(())
    }
}

fn route(checkout: &Checkout, refresh: u32, target: &str) -> Response {
    let path = target.split(['?', '#']).next().unwrap_or("");
    let page = |result: Result<Option<String>>| match result {
        Ok(Some(html)) => Response::html(html),
        Ok(None) => Response::text(404, "no such experiment\n"),
        Err(e) => Response::text(500, &format!("{e:#}\n")),
    };
    if path == "/" || path == "/index.html" {
        return page(browse_data(checkout, refresh).and_then(|d| {
            gaitcast_report::render_browse_index(&d)
                .map(Some)
                .map_err(Into::into)
        }));
    }
    if let Some(name) = path.strip_prefix("/experiments/") {
        let Some(name) = percent_decode(name) else {
            return Response::text(404, "not found\n");
        };
        return page(browse_data(checkout, refresh).and_then(|d| {
            gaitcast_report::render_browse_experiment(&d, &name).map_err(Into::into)
        }));
    }
    if let Some(rest) = path.strip_prefix("/reports/") {
        return match percent_decode(rest).and_then(|rest| report_file(checkout, &rest)) {
            Some((body, content_type)) => Response {
                status: 200,
                content_type,
                body,
            },
            None => Response::text(404, "not found\n"),
        };
    }
    Response::text(404, "not found\n")
}

/// A file under `reports/`, when `rest` names one inside it (after resolving links and `..`).
fn report_file(checkout: &Checkout, rest: &str) -> Option<(Vec<u8>, &'static str)> {
    let base = checkout.reports().canonicalize().ok()?;
    let mut path = base.join(rest);
    if path.is_dir() {
        path = path.join(gaitcast_report::INDEX_HTML);
    }
    let path = path.canonicalize().ok()?;
    if !path.starts_with(&base) || !path.is_file() {
        return None;
    }
    let content_type = match path.extension().and_then(|e| e.to_str()) {
        Some("html") => "text/html; charset=utf-8",
        Some("css") => "text/css; charset=utf-8",
        Some("svg") => "image/svg+xml",
        Some("png") => "image/png",
        Some("json") => "application/json",
        Some("csv") => "text/csv; charset=utf-8",
        _ => "application/octet-stream",
    };
    Some((std::fs::read(&path).ok()?, content_type))
}

/// `%XX` decoded; `None` for a malformed escape or a result that is not UTF-8.
fn percent_decode(s: &str) -> Option<String> {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = std::str::from_utf8(bytes.get(i + 1..i + 3)?).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

/// The registry's experiments and runs as the pages show them, with links to what is rendered.
fn browse_data(checkout: &Checkout, refresh: u32) -> Result<BrowseData> {
    let registry = checkout.registry();
    let live = gaitcast_runner::live::experiments(&registry)?;
    let reports = checkout.reports();
    let href = |dir: &Path| -> Option<String> {
        let rel = dir.strip_prefix(&reports).ok()?;
        dir.join(gaitcast_report::INDEX_HTML)
            .is_file()
            .then(|| format!("/reports/{}/", rel.display()))
    };
    let experiments = live
        .into_iter()
        .map(|e| BrowseExperiment {
            report_href: href(&checkout.experiment_reports(&e.name)),
            runs: e.runs.iter().map(browse_run).collect(),
            name: e.name,
            spec_path: e.spec_path,
            added_at: e.added_at,
        })
        .collect();
    let mut compare_pages: Vec<BrowseLink> = std::fs::read_dir(&reports)
        .map(|entries| {
            entries
                .flatten()
                .map(|e| e.path())
                .filter(|p| {
                    p.file_name()
                        .and_then(|n| n.to_str())
                        .is_some_and(|n| n.starts_with(Checkout::COMPARE_PREFIX))
                })
                .filter_map(|p| {
                    Some(BrowseLink {
                        label: p.file_name()?.to_str()?.to_owned(),
                        href: href(&p)?,
                    })
                })
                .collect()
        })
        .unwrap_or_default();
    compare_pages.sort_by(|a, b| a.label.cmp(&b.label));
    Ok(BrowseData {
        registry: registry.display().to_string(),
        generated_at: gaitcast_layout::now_rfc3339(),
        refresh_s: refresh,
        experiments,
        compare_pages,
        index_href: reports
            .join(gaitcast_report::INDEX_HTML)
            .is_file()
            .then(|| "/reports/index.html".to_owned()),
    })
}

fn browse_run(r: &gaitcast_runner::live::LiveRun) -> BrowseRun {
    let record = r.record.as_ref();
    let system = record.and_then(|r| r.system.as_ref());
    BrowseRun {
        run_id: r.run_id.clone(),
        state: r.state.to_owned(),
        model: record.map(|r| r.model.clone()),
        user: record.and_then(|r| r.user.clone()),
        seed: record.and_then(|r| r.seed),
        wall_s: record.and_then(|r| r.wall_s),
        cpu_s: system.and_then(|s| s.cpu_s),
        peak_rss_mb: system.and_then(|s| s.peak_rss_mb),
        // A failed run's error, or why halving stopped it.
        error: record.and_then(|r| r.error.clone().or_else(|| r.note.clone())),
        worker: r
            .worker
            .as_ref()
            .map(|w| format!("{} pid {} since {}", w.host, w.pid, w.since)),
        checkpoint_age_s: r.checkpoint_age_s,
        checkpoints: r.checkpoints,
    }
}
