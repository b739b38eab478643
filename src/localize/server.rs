//! The pose server: newline-delimited JSON over TCP (std::net and threads, no async runtime).
//!
//! Every state the tracker publishes goes to every client as one line, the object
//! [`State::to_json`] builds (the line `overcam localize` prints). A client may send requests,
//! one JSON object per line:
//!
//! - `{"robot": ID, "odom": {"x": .., "y": .., "yaw": ..}}` (metres, radians; an optional
//!   `"request_id"` is echoed) → `{"reply": "odom", "robot", "frame", "t", "age_ms",
//!   "world": {x, y, yaw}, "odom": {..}, "r", "vd": [x, y], "odom_in_world": {..},
//!   "truth"?}`: the robot's current world pose, the odometry ↔ world conversion computed from
//!   that pair ([`OdometryConversion::from_pair`]) and the odometry pose converted back to the
//!   world with it.
//!   Odometry that is NaN, infinite or out of bounds (|x|, |y| over 10⁶ m, |yaw| over
//!   10⁶ rad: see [`super::odometry`]) → `{"error": "bad odometry: odometry pose x = 1e308 is
//!   not usable: ...", "robot"}`.
//! - anything else → `{"error": "..."}`; a robot that is not currently seen (never, or stale)
//!   → `{"error": "robot 7 is not currently seen ...", "robot": 7}`. The connection stays up.
//!
//! Replies come in request order, and every request is answered, also when the client
//! half-closes (`shutdown(SHUT_WR)` after its last request, newline or not): the replies are
//! sent, then the server closes. Each client has a bounded outgoing queue, in lines
//! ([`ServerConfig::client_queue`]) and in bytes ([`ServerConfig::client_output_bytes`]): when
//! a client does not read, the oldest queued update lines are dropped (and counted), and once
//! the queue is full of replies the server stops reading that client's requests until it reads
//! its replies (TCP then holds back its sender). A slow client never stalls the others or the
//! tracker, and its memory stays bounded. A client that neither sends nor accepts a byte for
//! [`ServerConfig::idle_timeout`] is closed; when [`ServerConfig::max_clients`] are connected,
//! a newcomer takes the place of the client idle the longest if it has been idle for
//! [`ServerConfig::evict_idle_after`]. A request line longer than
//! [`ServerConfig::max_line_bytes`] is answered with an error and skipped up to its newline
//! without being buffered. Only loopback addresses are served unless `allow_remote` is set.

use super::tracker::{State, TrackerHandle};
use super::{OdometryConversion, Pose2};
use serde_json::{json, Value};
use std::collections::VecDeque;
use std::io::{ErrorKind, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream, ToSocketAddrs};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use thiserror::Error;

/// Default request line limit, bytes.
pub const DEFAULT_MAX_LINE_BYTES: usize = 64 * 1024;
/// Default outgoing queue per client, lines.
pub const DEFAULT_CLIENT_QUEUE: usize = 64;
/// Default limit on simultaneous clients.
pub const DEFAULT_MAX_CLIENTS: usize = 64;
/// Default outgoing budget per client, bytes (about 1000 update lines of a few robots).
pub const DEFAULT_CLIENT_OUTPUT_BYTES: usize = 1 << 20;
/// Default idle timeout: a client silent both ways this long is closed.
pub const DEFAULT_IDLE_TIMEOUT: Duration = Duration::from_secs(60);
/// Default idle time after which a client gives its place to a newcomer when the server is
/// full.
pub const DEFAULT_EVICT_IDLE_AFTER: Duration = Duration::from_secs(5);
/// How often the accept loop looks for idle clients.
const IDLE_CHECK_EVERY: Duration = Duration::from_millis(100);

/// How the server runs.
#[derive(Debug, Clone, PartialEq)]
pub struct ServerConfig {
    /// Address to listen on (`host:port`; port 0 picks a free one).
    pub addr: String,
    /// Allow an address that is not loopback (every host on the network can then connect).
    pub allow_remote: bool,
    /// Outgoing queue per client, lines.
    pub client_queue: usize,
    /// Longest accepted request line, bytes.
    pub max_line_bytes: usize,
    /// Most simultaneous clients; further connections get an error line and are closed
    /// (unless one of the connected clients is idle, see `evict_idle_after`).
    pub max_clients: usize,
    /// Outgoing budget per client, bytes of queued lines (at least one line is always
    /// queued): bounds the memory a client that does not read can hold, whatever the length
    /// of its request ids.
    pub client_output_bytes: usize,
    /// A client that has neither sent a byte nor accepted one for this long is closed
    /// (`None`: never). A client reading a live stream is never idle.
    pub idle_timeout: Option<Duration>,
    /// When `max_clients` are connected, a new connection replaces the client idle the
    /// longest if it has been idle at least this long; otherwise the newcomer is refused.
    pub evict_idle_after: Duration,
}

impl ServerConfig {
    /// A configuration for `addr` with the defaults.
    pub fn new(addr: impl Into<String>) -> Self {
        Self {
            addr: addr.into(),
            allow_remote: false,
            client_queue: DEFAULT_CLIENT_QUEUE,
            max_line_bytes: DEFAULT_MAX_LINE_BYTES,
            max_clients: DEFAULT_MAX_CLIENTS,
            client_output_bytes: DEFAULT_CLIENT_OUTPUT_BYTES,
            idle_timeout: Some(DEFAULT_IDLE_TIMEOUT),
            evict_idle_after: DEFAULT_EVICT_IDLE_AFTER,
        }
    }

    /// The address to bind: the first one `addr` resolves to, checked to be loopback unless
    /// `allow_remote`.
    ///
    /// # Errors
    /// [`ServerError::BadAddress`] or [`ServerError::NotLoopback`].
    pub fn resolve(&self) -> Result<SocketAddr, ServerError> {
        let config = self;
        let addrs: Vec<SocketAddr> = config
            .addr
            .to_socket_addrs()
            .map_err(|e| ServerError::BadAddress {
                addr: config.addr.clone(),
                reason: e.to_string(),
            })?
            .collect();
        let Some(&addr) = addrs.first() else {
            return Err(ServerError::BadAddress {
                addr: config.addr.clone(),
                reason: "it resolves to no address".into(),
            });
        };
        if !config.allow_remote {
            if let Some(&bad) = addrs.iter().find(|a| !a.ip().is_loopback()) {
                return Err(ServerError::NotLoopback { addr: bad });
            }
        }
        Ok(addr)
    }
}

/// Why the server could not start.
#[derive(Debug, Error)]
pub enum ServerError {
    /// The address does not parse or resolve.
    #[error("cannot use address '{addr}': {reason}")]
    BadAddress {
        /// The address given.
        addr: String,
        /// Why.
        reason: String,
    },
    /// The address is not loopback and remote clients were not allowed.
    #[error("refusing to serve on {addr}, which is not a loopback address (pass --allow-remote to accept connections from the network)")]
    NotLoopback {
        /// The resolved address.
        addr: SocketAddr,
    },
    /// Binding failed (port in use, permission).
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// A thread could not be started.
    #[error("cannot start a server thread: {0}")]
    Thread(std::io::Error),
}

/// Counters since the server started.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ServerStats {
    /// Clients connected now.
    pub clients: usize,
    /// Connections accepted so far.
    pub accepted: u64,
    /// Lines dropped from slow clients' queues.
    pub dropped_lines: u64,
    /// Requests answered (replies and errors).
    pub requests: u64,
    /// Clients closed for being idle (timed out or replaced by a newcomer).
    pub idle_closed: u64,
    /// Bytes queued for the connected clients now.
    pub queued_bytes: usize,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

struct Outgoing {
    /// (is a reply, line with its newline)
    lines: VecDeque<(bool, String)>,
    /// Bytes of `lines`, and of its replies.
    bytes: usize,
    reply_bytes: usize,
    /// The client half-closed: send the queued replies, then close; no more updates.
    finishing: bool,
    closed: bool,
}

impl Outgoing {
    fn remove(&mut self, i: usize) {
        if let Some((reply, line)) = self.lines.remove(i) {
            self.bytes -= line.len();
            if reply {
                self.reply_bytes -= line.len();
            }
        }
    }
}

struct Client {
    // Kept a Mutex+Condvar: the queue drops its oldest update lines from among replies it
    // never drops and counts bytes, neither of which a channel can do.
    outgoing: Mutex<Outgoing>,
    cond: Condvar,
    stream: TcpStream,
    capacity: usize,
    budget: usize,
    /// Milliseconds since the server's epoch of the last byte received or sent.
    last_activity_ms: AtomicU64,
}

impl Client {
    /// Queues a line; when full (lines or bytes), drops the oldest update lines, or, with only
    /// replies queued, the new update itself: a reply is never dropped (the reader waits for
    /// room first, see [`Client::wait_for_reply_room`]). Returns whether a line was dropped.
    fn push(&self, reply: bool, line: String) -> bool {
        let mut g = lock(&self.outgoing);
        if g.closed || (g.finishing && !reply) {
            return false;
        }
        let mut dropped = false;
        while !g.lines.is_empty()
            && (g.lines.len() >= self.capacity || g.bytes + line.len() > self.budget)
        {
            match g.lines.iter().position(|(r, _)| !r) {
                Some(i) => g.remove(i),
                None if !reply => return true,
                None => break,
            }
            dropped = true;
        }
        g.bytes += line.len();
        if reply {
            g.reply_bytes += line.len();
        }
        g.lines.push_back((reply, line));
        self.cond.notify_all();
        dropped
    }

    /// Waits until fewer than `capacity` replies, and fewer than `budget` bytes of replies,
    /// are queued (the writer has sent some), so that a client that does not read has a
    /// bounded amount of replies waiting. False when the client is closed or the server stops.
    fn wait_for_reply_room(&self, stop: &AtomicBool) -> bool {
        let mut g = lock(&self.outgoing);
        loop {
            if g.closed || stop.load(Ordering::SeqCst) {
                return false;
            }
            let replies = g.lines.iter().filter(|(r, _)| *r).count();
            if replies == 0 || (replies < self.capacity && g.reply_bytes < self.budget) {
                return true;
            }
            g = match self.cond.wait_timeout(g, Duration::from_millis(100)) {
                Ok((g, _)) => g,
                Err(e) => e.into_inner().0,
            };
        }
    }

    /// The client will send no more: drop the queued updates, let the writer send the
    /// replies and close.
    fn finish(&self) {
        let mut g = lock(&self.outgoing);
        g.finishing = true;
        while let Some(i) = g.lines.iter().position(|(r, _)| !r) {
            g.remove(i);
        }
        self.cond.notify_all();
    }

    fn close(&self) {
        lock(&self.outgoing).closed = true;
        self.cond.notify_all();
        let _ = self.stream.shutdown(Shutdown::Both);
    }

    fn is_closed(&self) -> bool {
        lock(&self.outgoing).closed
    }

    fn queued_bytes(&self) -> usize {
        lock(&self.outgoing).bytes
    }

    fn touch(&self, shared: &Shared) {
        self.last_activity_ms
            .store(shared.now_ms(), Ordering::Relaxed);
    }

    /// Time since the last byte either way, milliseconds.
    fn idle_ms(&self, shared: &Shared) -> u64 {
        shared
            .now_ms()
            .saturating_sub(self.last_activity_ms.load(Ordering::Relaxed))
    }
}

struct Shared {
    config: ServerConfig,
    tracker: TrackerHandle,
    clients: Mutex<Vec<Arc<Client>>>,
    stop: AtomicBool,
    accepted: AtomicU64,
    dropped: AtomicU64,
    requests: AtomicU64,
    idle_closed: AtomicU64,
    threads: Mutex<Vec<JoinHandle<()>>>,
    epoch: Instant,
}

impl Shared {
    fn now_ms(&self) -> u64 {
        u64::try_from(self.epoch.elapsed().as_millis()).unwrap_or(u64::MAX)
    }

    /// Closes the clients idle for longer than the idle timeout.
    fn close_idle(&self) {
        let Some(limit) = self.config.idle_timeout else {
            return;
        };
        let limit_ms = u64::try_from(limit.as_millis()).unwrap_or(u64::MAX);
        for c in lock(&self.clients).iter() {
            if !c.is_closed() && c.idle_ms(self) >= limit_ms {
                c.close();
                self.idle_closed.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

/// A running pose server. Dropping it stops it and closes every connection.
pub struct Server {
    shared: Arc<Shared>,
    local_addr: SocketAddr,
    threads: Vec<JoinHandle<()>>,
}

impl std::fmt::Debug for Server {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Server")
            .field("local_addr", &self.local_addr)
            .field("stats", &self.stats())
            .finish()
    }
}

impl Server {
    /// Listens on `config.addr` and serves the states of `tracker`.
    ///
    /// # Errors
    /// [`ServerError`]: a bad or non-loopback address, a failed bind, no thread.
    pub fn start(tracker: TrackerHandle, config: ServerConfig) -> Result<Self, ServerError> {
        let addr = config.resolve()?;
        let listener =
            TcpListener::bind(addr).map_err(|source| ServerError::Bind { addr, source })?;
        let local_addr = listener
            .local_addr()
            .map_err(|source| ServerError::Bind { addr, source })?;
        listener
            .set_nonblocking(true)
            .map_err(|source| ServerError::Bind { addr, source })?;
        let shared = Arc::new(Shared {
            config,
            tracker,
            clients: Mutex::new(Vec::new()),
            stop: AtomicBool::new(false),
            accepted: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            requests: AtomicU64::new(0),
            idle_closed: AtomicU64::new(0),
            threads: Mutex::new(Vec::new()),
            epoch: Instant::now(),
        });
        // Subscribe before returning so no state published after start is missed.
        let subscription = shared.tracker.subscribe(shared.config.client_queue.max(1));
        let s = shared.clone();
        let broadcast = std::thread::Builder::new()
            .name("overcam-serve-broadcast".into())
            .spawn(move || {
                while !s.stop.load(Ordering::SeqCst) {
                    match subscription.recv_timeout(Duration::from_millis(100)) {
                        Ok(state) => broadcast_state(&s, &state),
                        Err(super::tracker::RecvError::Timeout) => {}
                        Err(super::tracker::RecvError::Ended) => break,
                    }
                }
            })
            .map_err(ServerError::Thread)?;
        let s = shared.clone();
        let accept = std::thread::Builder::new()
            .name("overcam-serve-accept".into())
            .spawn(move || accept_loop(&s, listener));
        let accept = match accept {
            Ok(a) => a,
            Err(e) => {
                shared.stop.store(true, Ordering::SeqCst);
                let _ = broadcast.join();
                return Err(ServerError::Thread(e));
            }
        };
        Ok(Self {
            shared,
            local_addr,
            threads: vec![broadcast, accept],
        })
    }

    /// The address actually listened on (the port chosen for port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.local_addr
    }

    /// Counters so far.
    pub fn stats(&self) -> ServerStats {
        let (clients, queued_bytes) = lock(&self.shared.clients)
            .iter()
            .filter(|c| !c.is_closed())
            .fold((0, 0), |(n, b), c| (n + 1, b + c.queued_bytes()));
        ServerStats {
            clients,
            accepted: self.shared.accepted.load(Ordering::Relaxed),
            dropped_lines: self.shared.dropped.load(Ordering::Relaxed),
            requests: self.shared.requests.load(Ordering::Relaxed),
            idle_closed: self.shared.idle_closed.load(Ordering::Relaxed),
            queued_bytes,
        }
    }

    /// Stops accepting, closes every connection and joins all threads.
    pub fn stop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
        for c in lock(&self.shared.clients).drain(..) {
            c.close();
        }
        let threads: Vec<JoinHandle<()>> = lock(&self.shared.threads).drain(..).collect();
        for t in threads {
            let _ = t.join();
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.stop();
    }
}

fn broadcast_state(shared: &Shared, state: &State) {
    let line = format!("{}\n", state.to_json());
    let mut clients = lock(&shared.clients);
    clients.retain(|c| !c.is_closed());
    for c in clients.iter() {
        if c.push(false, line.clone()) {
            shared.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

fn accept_loop(shared: &Arc<Shared>, listener: TcpListener) {
    let mut last_check = Instant::now();
    while !shared.stop.load(Ordering::SeqCst) {
        if last_check.elapsed() >= IDLE_CHECK_EVERY {
            shared.close_idle();
            last_check = Instant::now();
        }
        match listener.accept() {
            Ok((stream, _peer)) => {
                shared.accepted.fetch_add(1, Ordering::Relaxed);
                if let Err(e) = add_client(shared, stream) {
                    eprintln!("overcam: serve: cannot start a client: {e}");
                }
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock || e.kind() == ErrorKind::Interrupted => {
                std::thread::sleep(Duration::from_millis(10));
            }
            Err(_) => std::thread::sleep(Duration::from_millis(50)),
        }
    }
}

fn add_client(shared: &Arc<Shared>, stream: TcpStream) -> std::io::Result<()> {
    stream.set_nonblocking(false)?;
    let _ = stream.set_nodelay(true);
    let live = {
        let mut clients = lock(&shared.clients);
        clients.retain(|c| !c.is_closed());
        if clients.len() >= shared.config.max_clients {
            // Full: the client idle the longest gives its place, if idle long enough.
            let evict_ms =
                u64::try_from(shared.config.evict_idle_after.as_millis()).unwrap_or(u64::MAX);
            if let Some(c) = clients
                .iter()
                .max_by_key(|c| c.idle_ms(shared))
                .filter(|c| c.idle_ms(shared) >= evict_ms)
            {
                c.close();
                shared.idle_closed.fetch_add(1, Ordering::Relaxed);
            }
            clients.retain(|c| !c.is_closed());
        }
        clients.len()
    };
    if live >= shared.config.max_clients {
        let mut s = stream;
        let line =
            json!({"error": format!("too many clients (at most {})", shared.config.max_clients)});
        let _ = s.write_all(format!("{line}\n").as_bytes());
        let _ = s.shutdown(Shutdown::Both);
        return Ok(());
    }
    stream.set_read_timeout(Some(Duration::from_millis(200)))?;
    // The writer wakes up from a client that does not read, to notice a close.
    stream.set_write_timeout(Some(Duration::from_millis(200)))?;
    let client = Arc::new(Client {
        outgoing: Mutex::new(Outgoing {
            lines: VecDeque::new(),
            bytes: 0,
            reply_bytes: 0,
            finishing: false,
            closed: false,
        }),
        cond: Condvar::new(),
        stream: stream.try_clone()?,
        capacity: shared.config.client_queue.max(1),
        budget: shared.config.client_output_bytes.max(1),
        last_activity_ms: AtomicU64::new(shared.now_ms()),
    });
    let writer_stream = stream.try_clone()?;
    let (c, s) = (client.clone(), shared.clone());
    let reader = std::thread::Builder::new()
        .name("overcam-serve-read".into())
        .spawn(move || read_loop(&s, &c, stream))?;
    let (c, s) = (client.clone(), shared.clone());
    let writer = std::thread::Builder::new()
        .name("overcam-serve-write".into())
        .spawn(move || write_loop(&s, &c, writer_stream));
    let writer = match writer {
        Ok(w) => w,
        Err(e) => {
            client.close();
            let _ = reader.join();
            return Err(e);
        }
    };
    lock(&shared.clients).push(client);
    let mut threads = lock(&shared.threads);
    threads.retain(|t| !t.is_finished());
    threads.push(reader);
    threads.push(writer);
    Ok(())
}

fn write_loop(shared: &Shared, client: &Client, mut stream: TcpStream) {
    loop {
        let line = {
            let mut g = lock(&client.outgoing);
            loop {
                if g.closed {
                    return;
                }
                if let Some((reply, line)) = g.lines.pop_front() {
                    g.bytes -= line.len();
                    if reply {
                        g.reply_bytes -= line.len();
                    }
                    // The reader may be waiting for room for a reply.
                    client.cond.notify_all();
                    break line;
                }
                if g.finishing {
                    // Every reply sent: end the connection cleanly (the client reads EOF).
                    drop(g);
                    let _ = stream.flush();
                    return client.close();
                }
                g = match client.cond.wait(g) {
                    Ok(g) => g,
                    Err(e) => e.into_inner(),
                };
            }
        };
        let mut rest = line.as_bytes();
        while !rest.is_empty() {
            match stream.write(rest) {
                Ok(0) => return client.close(),
                Ok(n) => {
                    rest = &rest[n..];
                    client.touch(shared);
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
                    ) =>
                {
                    if client.is_closed() {
                        return;
                    }
                }
                Err(_) => return client.close(),
            }
        }
    }
}

fn read_loop(shared: &Shared, client: &Client, mut stream: TcpStream) {
    let limit = shared.config.max_line_bytes.max(1);
    let mut pending: Vec<u8> = Vec::new();
    let mut discarding = false;
    let mut buf = [0u8; 4096];
    // Answers one request line (or the over-long line's error); false when the client is gone.
    let respond = |reply: Value| -> bool {
        if !client.wait_for_reply_room(&shared.stop) {
            client.close();
            return false;
        }
        shared.requests.fetch_add(1, Ordering::Relaxed);
        if client.push(true, format!("{reply}\n")) {
            shared.dropped.fetch_add(1, Ordering::Relaxed);
        }
        true
    };
    loop {
        if shared.stop.load(Ordering::SeqCst) || client.is_closed() {
            return client.close();
        }
        let n = match stream.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
                ) =>
            {
                continue
            }
            // A reset: nobody is left to read replies.
            Err(_) => return client.close(),
        };
        client.touch(shared);
        let mut chunk = &buf[..n];
        while !chunk.is_empty() {
            match chunk.iter().position(|&b| b == b'\n') {
                Some(i) => {
                    if discarding {
                        discarding = false;
                    } else {
                        pending.extend_from_slice(&chunk[..i]);
                        if !respond(answer(shared, &pending)) {
                            return;
                        }
                    }
                    pending.clear();
                    chunk = &chunk[i + 1..];
                }
                None => {
                    if !discarding {
                        pending.extend_from_slice(chunk);
                        if pending.len() > limit {
                            pending.clear();
                            discarding = true;
                            let reply = json!({
                                "error": format!("request line longer than {limit} bytes (skipped up to its newline)")
                            });
                            if !respond(reply) {
                                return;
                            }
                        }
                    }
                    chunk = &[];
                }
            }
        }
    }
    // End of the client's input (a half-close, or the whole connection closed): a last line
    // without its newline is a request too; then the replies are sent and the writer closes.
    if !discarding
        && !pending.iter().all(u8::is_ascii_whitespace)
        && !respond(answer(shared, &pending))
    {
        return;
    }
    client.finish();
}

fn answer(shared: &Shared, line: &[u8]) -> Value {
    let Ok(text) = std::str::from_utf8(line) else {
        return json!({"error": "malformed request: not UTF-8"});
    };
    let text = text.trim();
    if text.is_empty() {
        return json!({"error": "malformed request: empty line"});
    }
    handle_request(text, shared.tracker.latest().as_ref())
}

/// The reply to one request line, given the tracker's latest state (ages current).
pub fn handle_request(line: &str, state: Option<&State>) -> Value {
    const USAGE: &str =
        "expected {\"robot\": ID, \"odom\": {\"x\": METRES, \"y\": METRES, \"yaw\": RADIANS}}";
    let request: Value = match serde_json::from_str(line) {
        Ok(v) => v,
        Err(e) => return json!({"error": format!("malformed request: {e}; {USAGE}")}),
    };
    let request_id = request.get("request_id").cloned();
    let with_id = |mut v: Value| {
        if let Some(id) = &request_id {
            v["request_id"] = id.clone();
        }
        v
    };
    let robot = request
        .get("robot")
        .and_then(Value::as_u64)
        .and_then(|r| u32::try_from(r).ok());
    let odom = request.get("odom").and_then(|o| {
        let f = |k: &str| o.get(k).and_then(Value::as_f64);
        Some(Pose2::new(f("x")?, f("y")?, f("yaw")?))
    });
    let (Some(robot), Some(odom)) = (robot, odom) else {
        return with_id(json!({"error": format!("malformed request: {USAGE}")}));
    };
    let seen = state.and_then(|s| s.robot(robot).map(|r| (s, r)));
    let Some((state, r)) = seen.filter(|(_, r)| !r.stale) else {
        let detail = match state.and_then(|s| s.robot(robot)) {
            Some(r) => format!(" (last seen {:.0} ms ago)", r.age_ms),
            None => " (never seen)".into(),
        };
        return with_id(json!({
            "error": format!("robot {robot} is not currently seen{detail}"),
            "robot": robot,
        }));
    };
    let world = r.pose.pose2();
    // Out-of-bounds or non-finite odometry (x = 1e308, yaw = 1e300) is refused by name: the
    // conversion's answer would be meaningless.
    let converted = OdometryConversion::from_pair(world, odom)
        .and_then(|conv| conv.to_world(odom).map(|back| (conv, back)));
    let (conv, back) = match converted {
        Ok(c) => c,
        Err(e) => return with_id(json!({"error": format!("bad odometry: {e}"), "robot": robot})),
    };
    let pose = |p: Pose2| json!({"x": p.x, "y": p.y, "yaw": p.yaw});
    let mut v = json!({
        "reply": "odom",
        "robot": robot,
        "frame": r.last_seen_frame,
        "t": state.t_s,
        "age_ms": (r.age_ms * 10.0).round() / 10.0,
        "world": pose(world),
        "odom": pose(odom),
        "r": conv.r,
        "vd": [conv.vd.x, conv.vd.y],
        "odom_in_world": pose(back),
    });
    if let Some(t) = r.truth.filter(|_| r.seen) {
        v["truth"] = pose(t);
    }
    with_id(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::localize::tracker::{RobotState, Status};
    use crate::localize::WorldPose;
    use std::time::Instant;

    fn state(stale: bool) -> State {
        State {
            seq: 1,
            frame: 7,
            t_s: 0.25,
            captured_at: Instant::now(),
            latency_ms: 1.0,
            image: None,
            world_visible: true,
            world_jump: Default::default(),
            floor_rejected: Vec::new(),
            robots: vec![RobotState {
                id: 1,
                pose: WorldPose {
                    x: 0.3,
                    y: -0.2,
                    z: 0.06,
                    yaw: 1.0,
                    pitch: 0.0,
                    roll: 0.0,
                },
                covariance: None,
                seen: true,
                last_seen_frame: 7,
                last_seen_at: Instant::now(),
                age_ms: 3.0,
                stale,
                truth: None,
            }],
            smoothed: false,
            status: Status::Ok,
        }
    }

    #[test]
    fn odometry_request_gets_the_conversion_from_the_pair() {
        let s = state(false);
        let v = handle_request(
            r#"{"robot": 1, "odom": {"x": 0.1, "y": 0.05, "yaw": 0.4}, "request_id": 9}"#,
            Some(&s),
        );
        assert_eq!(v["reply"], "odom");
        assert_eq!(v["request_id"], 9);
        let r = v["r"].as_f64().unwrap();
        assert!((r - 0.6).abs() < 1e-12);
        // Vd = Vw − R(r)·Vc, independently.
        let (sn, cs) = 0.6f64.sin_cos();
        let vd = [0.3 - (cs * 0.1 - sn * 0.05), -0.2 - (sn * 0.1 + cs * 0.05)];
        assert!((v["vd"][0].as_f64().unwrap() - vd[0]).abs() < 1e-12);
        assert!((v["vd"][1].as_f64().unwrap() - vd[1]).abs() < 1e-12);
        assert!((v["odom_in_world"]["x"].as_f64().unwrap() - 0.3).abs() < 1e-12);
    }

    #[test]
    fn absurd_odometry_gets_an_error_naming_the_field_not_an_answer() {
        let s = state(false);
        for (odom, fragment) in [
            (
                r#"{"x": 1e308, "y": 0, "yaw": 0}"#,
                "odometry pose x = 1e308",
            ),
            (
                r#"{"x": 0, "y": 0, "yaw": 1e300}"#,
                "odometry pose yaw = 1e300",
            ),
            (r#"{"x": 0, "y": -2e6, "yaw": 0}"#, "odometry pose y = -2e6"),
        ] {
            let v = handle_request(&format!(r#"{{"robot": 1, "odom": {odom}}}"#), Some(&s));
            let e = v["error"].as_str().unwrap_or_else(|| panic!("{odom}: {v}"));
            assert!(
                e.starts_with("bad odometry: ") && e.contains(fragment),
                "{e}"
            );
            assert!(v.get("reply").is_none(), "{v}");
            assert_eq!(v["robot"], 1);
        }
    }

    #[test]
    fn unseen_stale_and_malformed_requests_get_errors() {
        let odom = r#"{"x": 0, "y": 0, "yaw": 0}"#;
        let v = handle_request(
            &format!(r#"{{"robot": 5, "odom": {odom}}}"#),
            Some(&state(false)),
        );
        assert!(v["error"].as_str().unwrap().contains("robot 5"), "{v}");
        let v = handle_request(
            &format!(r#"{{"robot": 1, "odom": {odom}}}"#),
            Some(&state(true)),
        );
        assert!(
            v["error"].as_str().unwrap().contains("not currently seen"),
            "{v}"
        );
        let v = handle_request(&format!(r#"{{"robot": 1, "odom": {odom}}}"#), None);
        assert!(v["error"].as_str().unwrap().contains("robot 1"), "{v}");
        for bad in [
            "{",
            "[1]",
            r#"{"robot": "a"}"#,
            r#"{"robot": 1, "odom": {"x": 1}}"#,
        ] {
            let v = handle_request(bad, Some(&state(false)));
            assert!(
                v["error"].as_str().unwrap().starts_with("malformed"),
                "{bad}: {v}"
            );
        }
    }
}
