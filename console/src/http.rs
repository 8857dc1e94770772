//! The console in a browser (`--http ADDR`): one embedded page at `/`, the newest snapshot as Server-Sent Events
//! on `/events` (five a second at most, only when it changed) and as JSON on `/snapshot`, and the actions as
//! `POST /episode` (the recorder's command as JSON: `{"action":"start","task":"pick"}`), `POST /mode`
//! (`{"to":"teleop"}`) and `POST /stop` (the emergency stop).
//!
//! Every client reads the shared snapshot when its connection can take more: a slow or stalled browser gets the
//! newest snapshot when it drains and loses the ones in between; nothing queues for it and nothing waits for it.
//! There is no authentication: it binds to loopback unless told otherwise, and is reached from another machine
//! through SSH (`ssh -L 8080:127.0.0.1:8080 rig-laptop`).

use std::convert::Infallible;
use std::net::SocketAddr;
use std::time::Duration;

use axum::Json;
use axum::Router;
use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use dexmouse_net::Shutdown;
use dexmouse_recorder::control::Command;
use futures_util::Stream;
use serde::Deserialize;

use crate::live::{Action, Control, SnapshotCell};

/// The page.
pub const PAGE: &str = include_str!("page.html");

/// The send buffer of each connection, bytes (the kernel doubles it for its own bookkeeping): about ten snapshots.
pub const SEND_BUFFER: u32 = 32 * 1024;

/// How often an event stream looks for a new snapshot.
pub const EVENT_EVERY: Duration = Duration::from_millis(200);

#[derive(Clone)]
struct App {
    rig: String,
    cell: SnapshotCell,
    control: Control,
}

/// The web front end's errors.
#[derive(Debug, thiserror::Error)]
pub enum HttpError {
    /// The address could not be bound.
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// Why.
        source: std::io::Error,
    },
    /// The server failed.
    #[error("the console's web server failed: {0}")]
    Serve(std::io::Error),
}

/// A server bound to its address, not yet serving.
pub struct Bound {
    listener: tokio::net::TcpListener,
    runtime: tokio::runtime::Runtime,
}

impl Bound {
    /// The address it listens on (with the port the system chose for port 0).
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.listener.local_addr()
    }
}

/// Binds `addr` (on a runtime of its own: one thread, for the web server only).
pub fn bind(addr: SocketAddr) -> Result<Bound, HttpError> {
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().map_err(HttpError::Serve)?;
    let listener = runtime.block_on(async {
        let socket = if addr.is_ipv4() { tokio::net::TcpSocket::new_v4()? } else { tokio::net::TcpSocket::new_v6()? };
        socket.set_reuseaddr(true)?;
        // Every connection accepted takes this send buffer (instead of the kernel's, which grows to megabytes): a
        // client that stops reading holds at most this much of the past, then its stream waits for it and it
        // gets the newest snapshot when it reads again.
        socket.set_send_buffer_size(SEND_BUFFER)?;
        socket.bind(addr)?;
        socket.listen(64)
    });
    let listener = listener.map_err(|source| HttpError::Bind { addr, source })?;
    Ok(Bound { listener, runtime })
}

/// Serves the page for `rig` from `cell` until `shutdown`.
pub fn serve(
    bound: Bound,
    rig: &str,
    cell: SnapshotCell,
    control: Control,
    shutdown: &Shutdown,
) -> Result<(), HttpError> {
    let app = App { rig: rig.to_owned(), cell, control };
    let router = Router::new()
        .route("/", get(page))
        .route("/snapshot", get(snapshot))
        .route("/events", get(events))
        .route("/episode", post(episode))
        .route("/mode", post(mode))
        .route("/stop", post(stop))
        .with_state(app);
    let Bound { listener, runtime } = bound;
    let stop = shutdown.clone();
    // Not a graceful shutdown: that waits for every connection to end, and event streams never do. On shutdown
    // the server stops and the runtime drops every connection with it.
    runtime.block_on(async move {
        let server = std::pin::pin!(std::future::IntoFuture::into_future(axum::serve(listener, router)));
        let stopped = std::pin::pin!(async move {
            while !stop.is_triggered() {
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
        });
        match futures_util::future::select(server, stopped).await {
            futures_util::future::Either::Left((served, _)) => served.map_err(HttpError::Serve),
            futures_util::future::Either::Right(((), _)) => Ok(()),
        }
    })?;
    runtime.shutdown_background();
    Ok(())
}

async fn page(State(app): State<App>) -> Response {
    let html = PAGE.replace("{{rig}}", &app.rig);
    ([(header::CONTENT_TYPE, "text/html; charset=utf-8"), (header::CACHE_CONTROL, "no-store")], html).into_response()
}

async fn snapshot(State(app): State<App>) -> Response {
    let (_, s) = app.cell.latest();
    Json(&*s).into_response()
}

async fn events(State(app): State<App>) -> Sse<impl Stream<Item = Result<Event, Infallible>>> {
    let stream = futures_util::stream::unfold((app, 0u64), |(app, sent)| async move {
        loop {
            let (number, s) = app.cell.latest();
            if number != sent {
                let json = serde_json::to_string(&*s).unwrap_or_default();
                // The id is the snapshot's number: a client that falls behind sees which it skipped.
                return Some((Ok(Event::default().id(number.to_string()).data(json)), (app, number)));
            }
            tokio::time::sleep(EVENT_EVERY).await;
        }
    });
    Sse::new(stream).keep_alive(KeepAlive::default())
}

async fn act(app: App, action: Action) -> Response {
    let control = app.control.clone();
    match tokio::task::spawn_blocking(move || control.act(&action)).await {
        Ok(Ok(reply)) => ([(header::CONTENT_TYPE, "application/json")], reply).into_response(),
        Ok(Err(e)) => (StatusCode::BAD_GATEWAY, e.to_string()).into_response(),
        Err(e) => (StatusCode::INTERNAL_SERVER_ERROR, e.to_string()).into_response(),
    }
}

async fn episode(State(app): State<App>, Json(command): Json<Command>) -> Response {
    act(app, Action::Episode(command)).await
}

#[derive(Deserialize)]
struct ModeRequest {
    to: String,
}

async fn mode(State(app): State<App>, Json(m): Json<ModeRequest>) -> Response {
    if !["attached", "teleop", "hold"].contains(&m.to.as_str()) {
        return (StatusCode::BAD_REQUEST, format!("mode {:?}: expected attached, teleop or hold", m.to))
            .into_response();
    }
    act(app, Action::Mode(m.to)).await
}

async fn stop(State(app): State<App>) -> Response {
    act(app, Action::Stop).await
}
