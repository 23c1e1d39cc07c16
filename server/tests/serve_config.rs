//! `twill serve`'s configuration as a user sets it, through the real
//! binary: flags over environment over the TOML file, `--allowed-origin`
//! in the WebSocket handshake, and `--backend auto` on a machine whose
//! only Vulkan adapter is a software one.

use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

struct Serve {
    child: Child,
    addr: String,
    log: PathBuf,
}

impl Drop for Serve {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("twill-serve-config-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `twill serve` with `args` and `env`, its log (stderr) in a file.
fn serve(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> Result<Serve, String> {
    let log = dir.join("serve.log");
    let mut child = Command::new(env!("CARGO_BIN_EXE_twill"))
        .args(["serve", "--addr", "127.0.0.1:0", "--demo-size", "8"])
        .args(["--editor-token", "ed", "--viewer-token", "vi"])
        .args(args)
        .envs(env.iter().copied())
        .env("TWILL_LOG", "info")
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .expect("start twill serve");
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let Some(Ok(first)) = lines.next() else {
        let _ = child.wait();
        return Err(std::fs::read_to_string(&log).unwrap_or_default());
    };
    let addr = first
        .strip_prefix("twill listening on http://")
        .unwrap_or_else(|| panic!("first line {first:?}"))
        .to_owned();
    std::thread::spawn(move || for _ in lines {});
    Ok(Serve { child, addr, log })
}

/// Each layer overrides the one below: the file's tick rate is replaced by
/// the environment's (an invalid one, so the refusal shows which won), and
/// the flag's replaces both.
#[test]
fn flags_beat_the_environment_which_beats_the_file() {
    let dir = temp("precedence");
    let file = dir.join("twill.toml");
    std::fs::write(
        &file,
        "tick_rate_hz = 30.0\n[limits]\nmax_clients_per_session = 7\n",
    )
    .unwrap();
    let config = file.to_str().unwrap();
    let err = serve(&dir, &["--config", config], &[("TWILL_TICK_RATE", "500")])
        .err()
        .expect("the environment's 500 Hz was not applied over the file's 30");
    assert!(err.contains("tick_rate_hz = 500"), "{err}");
    let s = serve(
        &dir,
        &["--config", config, "--tick-rate", "40"],
        &[("TWILL_TICK_RATE", "500")],
    )
    .expect("the flag's 40 Hz did not win over the environment's 500");
    // The file's other settings still hold: 7 clients, and the 8th is refused.
    let mut sockets = Vec::new();
    for i in 0..8 {
        let mut t = std::net::TcpStream::connect(&s.addr).unwrap();
        write!(
            t,
            "GET /v1/sessions/demo/ws?token=vi&name=c{i} HTTP/1.1\r\nHost: {}\r\nUpgrade: websocket\r\n\
             Connection: Upgrade\r\nSec-WebSocket-Version: 13\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\r\n",
            s.addr
        )
        .unwrap();
        let mut head = [0u8; 12];
        t.read_exact(&mut head).unwrap();
        sockets.push((t, String::from_utf8_lossy(&head).into_owned()));
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let upgraded = sockets.iter().filter(|(_, h)| h.contains("101")).count();
    assert_eq!(
        upgraded,
        7,
        "{:?}",
        sockets.iter().map(|s| &s.1).collect::<Vec<_>>()
    );
    assert!(sockets[7].1.contains("503"), "{}", sockets[7].1);
    drop(s);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The status line of a WebSocket upgrade sent with `origin`.
fn upgrade_with_origin(addr: &str, origin: &str) -> String {
    let mut t = std::net::TcpStream::connect(addr).unwrap();
    write!(
        t,
        "GET /v1/sessions/demo/ws?token=vi&name=o HTTP/1.1\r\nHost: {addr}\r\nOrigin: {origin}\r\n\
         Upgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Version: 13\r\n\
         Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\r\n"
    )
    .unwrap();
    let mut head = [0u8; 12];
    t.read_exact(&mut head).unwrap();
    String::from_utf8_lossy(&head).into_owned()
}

/// `--allowed-origin` (and `TWILL_ALLOWED_ORIGINS`, comma separated) lets
/// a page on another origin connect; any other origin is refused, the
/// server's own allowed.
#[test]
fn allowed_origins_connect_and_others_are_refused() {
    let dir = temp("origin");
    let s = serve(
        &dir,
        &["--allowed-origin", "https://tryon.example"],
        &[("TWILL_ALLOWED_ORIGINS", "http://a.example,http://b.example")],
    )
    .unwrap();
    // The flag and the environment both list origins: clap reads the
    // flag, which replaces the environment's list.
    assert!(upgrade_with_origin(&s.addr, "https://tryon.example").contains("101"));
    assert!(upgrade_with_origin(&s.addr, "http://a.example").contains("403"));
    assert!(upgrade_with_origin(&s.addr, "https://evil.example").contains("403"));
    let own = format!("http://{}", s.addr);
    assert!(upgrade_with_origin(&s.addr, &own).contains("101"));
    drop(s);
    let s = serve(
        &dir,
        &[],
        &[("TWILL_ALLOWED_ORIGINS", "http://a.example,http://b.example")],
    )
    .unwrap();
    assert!(upgrade_with_origin(&s.addr, "http://b.example").contains("101"));
    assert!(upgrade_with_origin(&s.addr, "https://tryon.example").contains("403"));
    drop(s);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--backend auto` takes a hardware adapter only: where Vulkan has only
/// llvmpipe (here, CI), the server runs on the CPU and its log says why;
/// the metrics name the backend either way.
#[test]
fn auto_backend_falls_back_to_the_cpu_without_a_hardware_gpu_and_says_so() {
    let dir = temp("auto");
    let s = serve(&dir, &["--backend", "auto"], &[]).unwrap();
    let mut metrics = String::new();
    let mut t = std::net::TcpStream::connect(&s.addr).unwrap();
    write!(t, "GET /metrics HTTP/1.0\r\nHost: {}\r\n\r\n", s.addr).unwrap();
    t.read_to_string(&mut metrics).unwrap();
    let backend = metrics
        .lines()
        .find(|l| l.starts_with("twill_backend_info"))
        .unwrap_or_else(|| panic!("no backend in the metrics:\n{metrics}"))
        .to_owned();
    let log = std::fs::read_to_string(&s.log).unwrap();
    if backend.contains("backend=\"gpu\"") {
        assert!(
            !backend.contains("llvmpipe"),
            "auto took a software adapter: {backend}"
        );
    } else {
        let line = log
            .lines()
            .find(|l| l.contains("solver backend"))
            .unwrap_or_else(|| panic!("no backend line in the log:\n{log}"));
        eprintln!("{line}");
        assert!(line.contains("cpu") && line.contains("auto:"), "{line}");
        assert!(
            line.contains("llvmpipe")
                || line.contains("reports none")
                || line.contains("no GPU backend"),
            "the reason names what Vulkan has: {line}"
        );
    }
    drop(s);
    let _ = std::fs::remove_dir_all(&dir);
}
