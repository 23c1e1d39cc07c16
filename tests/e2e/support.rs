//! Support for the end-to-end tests: the real server, in process, on
//! `127.0.0.1:0`, and clients that connect to it over real WebSockets.

use anyhow::Result;
use twill_client::{Client, session_url};
use twill_server::config::Config;
use twill_server::demo;
use twill_server::serve::{self, Running};

pub const VIEWER: &str = "viewer-token";
pub const EDITOR: &str = "editor-token";

/// A test configuration: the demo session with known tokens and a small
/// fabric, on a free port.
pub fn config() -> Config {
    let mut c = Config {
        addr: "127.0.0.1:0".parse().unwrap(),
        ..Config::default()
    };
    c.demo.size = 16;
    c.demo.viewer_token = Some(VIEWER.into());
    c.demo.editor_token = Some(EDITOR.into());
    c
}

pub async fn start(config: Config) -> Result<Running> {
    serve::start(config).await
}

pub fn url(server: &Running, token: &str, name: &str) -> String {
    session_url(&server.addr.to_string(), demo::DEMO_SESSION, token, name)
}

pub async fn editor(server: &Running, name: &str) -> Result<Client> {
    Client::connect(&url(server, EDITOR, name)).await
}

pub async fn viewer(server: &Running, name: &str) -> Result<Client> {
    Client::connect(&url(server, VIEWER, name)).await
}

pub fn dist(a: [f32; 3], b: [f32; 3]) -> f32 {
    (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f32>().sqrt()
}
