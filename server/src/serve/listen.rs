//! The accept loop: a cap on open connections (HTTP and WebSocket alike),
//! a deadline for a request's headers, the peer's address for the rate
//! limits, and a graceful stop. `axum::serve` has neither the cap nor a
//! timer for hyper's header timeout, so this loop drives hyper itself.

use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Duration;

use axum::Router;
use axum::extract::ConnectInfo;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{OwnedSemaphorePermit, Semaphore, oneshot, watch};

use crate::session::ServerCtx;

/// A connection's socket holding its place under the cap: an upgraded
/// WebSocket keeps the socket, so it keeps the place until it closes.
struct Counted {
    tcp: TcpStream,
    _place: OwnedSemaphorePermit,
}

impl AsyncRead for Counted {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.tcp).poll_read(cx, buf)
    }
}

impl AsyncWrite for Counted {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.tcp).poll_write(cx, buf)
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.tcp).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.tcp).poll_shutdown(cx)
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[std::io::IoSlice<'_>],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.tcp).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.tcp.is_write_vectored()
    }
}

/// Serves `router` on `listener` until `stop`, then lets open HTTP
/// requests finish (upgraded WebSockets are the sessions' to close).
pub(super) async fn serve(
    listener: TcpListener,
    router: Router,
    ctx: Arc<ServerCtx>,
    mut stop: oneshot::Receiver<()>,
) -> std::io::Result<()> {
    let limits = &ctx.config.limits;
    let places = Arc::new(Semaphore::new(limits.max_connections as usize));
    let header_timeout = Duration::from_secs_f32(limits.header_read_timeout_s);
    // Every connection task holds a receiver; the sender's `closed` is all
    // of them gone.
    let (draining, drained) = watch::channel(false);
    loop {
        let (tcp, peer) = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok(a) => a,
                Err(e) => {
                    // Out of file descriptors and the like: wait, go on.
                    tracing::warn!(error = %e, "accept failed");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
            _ = &mut stop => break,
        };
        let Ok(place) = places.clone().try_acquire_owned() else {
            // Full: closed at once, so the client learns now rather than
            // waiting in the backlog.
            ctx.metrics.connections_refused.inc();
            tracing::debug!(%peer, "connection refused: limits.max_connections reached");
            drop(tcp);
            continue;
        };
        let _ = tcp.set_nodelay(true);
        let io = TokioIo::new(Counted { tcp, _place: place });
        let service = TowerToHyperService::new(
            router
                .clone()
                .layer(axum::Extension(ConnectInfo::<SocketAddr>(peer))),
        );
        let mut drain = drained.clone();
        tokio::spawn(async move {
            let mut http = hyper::server::conn::http1::Builder::new();
            http.timer(TokioTimer::new())
                .header_read_timeout(header_timeout);
            let conn = http.serve_connection(io, service).with_upgrades();
            let mut conn = std::pin::pin!(conn);
            loop {
                tokio::select! {
                    result = conn.as_mut() => {
                        if let Err(e) = result {
                            tracing::trace!(%peer, error = %e, "connection ended");
                        }
                        break;
                    }
                    _ = drain.changed() => conn.as_mut().graceful_shutdown(),
                }
            }
            drop(drain);
        });
    }
    drop(drained);
    let _ = draining.send(true);
    draining.closed().await;
    Ok(())
}
