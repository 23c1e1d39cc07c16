//! What the tests of the real `twill` binary share: starting it, raw HTTP,
//! killing it.

#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};

use anyhow::{Context, Result};

pub struct Server {
    pub child: Child,
    pub addr: String,
}

/// The flags of the demo: 16², tokens `ed` and `vi`.
pub const DEMO_ARGS: [&str; 6] = [
    "--demo-size",
    "16",
    "--editor-token",
    "ed",
    "--viewer-token",
    "vi",
];

pub fn serve(state: &Path) -> Result<Server> {
    serve_with(state, &DEMO_ARGS)
}

pub fn serve_with(state: &Path, args: &[&str]) -> Result<Server> {
    let mut c = Command::new(env!("CARGO_BIN_EXE_twill"));
    c.args(["serve", "--addr", "127.0.0.1:0"])
        .args(args)
        .arg("--state-dir")
        .arg(state)
        .env("TWILL_LOG", "warn");
    spawn(&mut c)
}

/// Starts `command` (a `twill serve`) and waits for its first line, the
/// address it listens on.
pub fn spawn(command: &mut Command) -> Result<Server> {
    let mut child = command.stdout(Stdio::piped()).spawn()?;
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let first = lines.next().context("no output")??;
    let addr = first
        .strip_prefix("twill listening on http://")
        .context("first line")?
        .to_owned();
    std::thread::spawn(move || for _ in lines {});
    Ok(Server { child, addr })
}

pub fn state_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("twill-persist-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// One HTTP/1.0 request of `head` (its lines, without the blank line)
/// and `body`: the status and the response's body.
pub fn request(addr: &str, head: &str, body: &[u8]) -> Result<(u16, Vec<u8>)> {
    let mut raw = format!("{head}\r\n\r\n").into_bytes();
    raw.extend_from_slice(body);
    exchange(addr, &raw)
}

/// A whole raw request sent, the status and body of the answer read.
fn exchange(addr: &str, raw: &[u8]) -> Result<(u16, Vec<u8>)> {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(addr)?;
    // The server may answer (and close) before reading all of it.
    let _ = s.write_all(raw);
    let mut out = Vec::new();
    s.read_to_end(&mut out)?;
    let at = out
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .context("no end of headers")?;
    let status = std::str::from_utf8(&out[..at])?
        .split_whitespace()
        .nth(1)
        .context("status")?
        .parse()?;
    Ok((status, out[at + 4..].to_vec()))
}

/// A raw request as text; the answer's status and body as text.
pub fn http(addr: &str, request: &str) -> Result<(u16, String)> {
    let (status, body) = exchange(addr, request.as_bytes())?;
    Ok((status, String::from_utf8_lossy(&body).into_owned()))
}

pub fn kill(mut s: Server) -> Result<()> {
    s.child.kill()?;
    s.child.wait()?;
    Ok(())
}
