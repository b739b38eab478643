//! The pose server under load, in process: a tracker on a cheap scripted source (a 160x120
//! frame with the world marker and robot 1, every 20 ms, so every client also receives 50
//! state updates per second), then at once:
//!
//! - [`CLIENTS`] clients each pipelining [`REQUESTS`] odometry requests (all written before
//!   any reply is read, from a writer thread, while a reader thread reads): every request must
//!   be answered exactly once, in order (counted by `request_id`), with an `odom` reply;
//! - one stalled client that sends requests and never reads;
//! - [`DISCONNECTS`] clients that disconnect in the middle of a request line.
//!
//! Bounds, functional deadlines rather than benchmarks (the real numbers are printed):
//! - [`DEADLINE`] = 30 s for all 50 000 replies while the stalled client is stalled (about
//!   a second on an idle 2-core machine);
//! - [`RSS_GROWTH_MAX_BYTES`] = 256 MiB: growth of this process's resident memory
//!   (`VmRSS`, `/proc/self/status`) from before the clients connect to after the last reply,
//!   while the stalled client still holds its connection. Unbounded queues would hold every
//!   update line (~500 bytes, 50 per second) and every reply of the stalled client forever;
//!   bounded, the growth is thread stacks and socket buffers.
//!
//! After the load: no server thread panicked (a panic hook counts panics), the server still
//! answers a new client, the stalled client's updates were dropped rather than queued, and
//! once it reads, its replies arrive in order from its first request (held back, not dropped).

use crate::common;

use image::GrayImage;
use overcam::aruco::{marker_image, Dictionary};
use overcam::localize::server::{Server, ServerConfig};
use overcam::localize::{Frame, FrameSource, Localizer, SourceError, Tracker, TrackerConfig};
use serde_json::Value;
use std::io::{BufRead, BufReader, Write};
use std::net::{SocketAddr, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Barrier};
use std::time::{Duration, Instant};

/// Simultaneous well-behaved clients.
const CLIENTS: usize = 50;
/// Requests each of them sends.
const REQUESTS: usize = 1000;
/// Clients that hang up in the middle of a line during the load.
const DISCONNECTS: usize = 20;
/// All replies must arrive within this, while the stalled client is stalled.
const DEADLINE: Duration = Duration::from_secs(30);
/// Largest growth of the process's resident memory over the load, bytes.
const RSS_GROWTH_MAX_BYTES: u64 = 256 << 20;

/// Replies the stalled client reads at the end, checked to be its first requests in order.
const STALLED_CHECKED: usize = 2 * overcam::localize::server::DEFAULT_CLIENT_QUEUE + 100;

static PANICS: AtomicUsize = AtomicUsize::new(0);

fn localizer() -> Localizer {
    common::small_localizer()
}

/// World marker 0 and robot marker 1 on a white 160x120 frame.
fn scene() -> GrayImage {
    let dict = Dictionary::predefined("4x4_50").unwrap();
    let mut img = GrayImage::from_pixel(160, 120, image::Luma([255]));
    let m0 = marker_image(dict, 0, 40, 1).unwrap();
    image::imageops::replace(&mut img, &m0, 20, 40);
    let m1 = marker_image(dict, 1, 40, 1).unwrap();
    image::imageops::replace(&mut img, &m1, 90, 40);
    img
}

/// The scene every `period`, until `stop`.
struct Endless {
    image: GrayImage,
    period: Duration,
    index: u64,
    stop: Arc<AtomicBool>,
}

impl FrameSource for Endless {
    fn next_frame(&mut self) -> Result<Option<Frame>, SourceError> {
        if self.stop.load(Ordering::SeqCst) {
            return Ok(None);
        }
        std::thread::sleep(self.period);
        let index = self.index;
        self.index += 1;
        Ok(Some(Frame {
            index,
            captured_at: Instant::now(),
            t_s: index as f64 * self.period.as_secs_f64(),
            image: self.image.clone(),
            path: None,
            truth: None,
        }))
    }
}

/// Resident and peak resident memory of this process, bytes.
fn rss() -> (u64, u64) {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let kb = |key: &str| -> u64 {
        status
            .lines()
            .find_map(|l| l.strip_prefix(key))
            .and_then(|v| v.split_whitespace().next())
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("no {key} in /proc/self/status"))
    };
    (kb("VmRSS:") * 1024, kb("VmHWM:") * 1024)
}

fn request(id: usize) -> String {
    format!(
        "{{\"robot\": 1, \"odom\": {{\"x\": {:.3}, \"y\": 0.25, \"yaw\": 0.5}}, \"request_id\": {id}}}\n",
        id as f64 * 1e-3
    )
}

/// Sends one request and waits for its reply: the server answers and robot 1 is seen.
fn ask(addr: SocketAddr) -> Value {
    let s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    (&s).write_all(request(7).as_bytes()).unwrap();
    let mut reader = BufReader::new(s);
    loop {
        let mut l = String::new();
        assert!(reader.read_line(&mut l).unwrap() > 0, "server closed");
        let v: Value = serde_json::from_str(&l).unwrap();
        if v.get("request_id").is_some() {
            return v;
        }
    }
}

/// One well-behaved client: pipelines its requests from a writer thread, reads every line,
/// returns the request ids of the replies in arrival order and the time of the last one.
fn client(addr: SocketAddr, k: usize, start: &Barrier) -> (Vec<usize>, Duration, usize) {
    let s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(DEADLINE)).unwrap();
    let mut writer = s.try_clone().unwrap();
    let text: String = (0..REQUESTS).map(|i| request(k * REQUESTS + i)).collect();
    start.wait();
    let t0 = Instant::now();
    let w = std::thread::spawn(move || writer.write_all(text.as_bytes()).unwrap());
    let mut reader = BufReader::new(s);
    let (mut ids, mut updates) = (Vec::new(), 0);
    while ids.len() < REQUESTS && t0.elapsed() < DEADLINE {
        let mut l = String::new();
        let n = reader
            .read_line(&mut l)
            .unwrap_or_else(|e| panic!("client {k}: {} replies, then {e}", ids.len()));
        assert!(n > 0, "client {k}: closed after {} replies", ids.len());
        let v: Value = serde_json::from_str(&l).unwrap_or_else(|e| panic!("{l}: {e}"));
        match v.get("request_id").and_then(Value::as_u64) {
            Some(id) => {
                assert_eq!(v["reply"], "odom", "client {k}: {v}");
                ids.push(id as usize);
            }
            None => {
                assert!(v.get("frame").is_some(), "client {k}: not an update: {v}");
                updates += 1;
            }
        }
    }
    let elapsed = t0.elapsed();
    w.join().unwrap();
    (ids, elapsed, updates)
}

#[test]
fn fifty_clients_times_a_thousand_requests_with_a_stalled_and_vanishing_clients() {
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        PANICS.fetch_add(1, Ordering::SeqCst);
        default_hook(info);
    }));

    let stop = Arc::new(AtomicBool::new(false));
    let source = Endless {
        image: scene(),
        period: Duration::from_millis(20),
        index: 0,
        stop: stop.clone(),
    };
    let mut tracker = Tracker::start(source, localizer(), TrackerConfig::default()).unwrap();
    let mut server = Server::start(tracker.handle(), ServerConfig::new("127.0.0.1:0")).unwrap();
    let addr = server.local_addr();
    // Until the tracker has seen robot 1 (the first frames are still being processed).
    let waited = Instant::now();
    let mut first = ask(addr);
    while first.get("reply").is_none() && waited.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(20));
        first = ask(addr);
    }
    assert_eq!(first["reply"], "odom", "robot 1 is seen: {first}");

    let (rss_before, _) = rss();

    // The stalled client: requests, and never a read.
    let stalled = TcpStream::connect(addr).unwrap();
    stalled
        .set_write_timeout(Some(Duration::from_millis(500)))
        .unwrap();
    let mut sent_by_stalled = 0;
    let burst: String = (0..REQUESTS).map(request).collect();
    for _ in 0..20 {
        if (&stalled).write_all(burst.as_bytes()).is_err() {
            break; // its buffers are full: the server stopped reading it
        }
        sent_by_stalled += REQUESTS;
    }

    let start = Arc::new(Barrier::new(CLIENTS + 1));
    let clients: Vec<_> = (0..CLIENTS)
        .map(|k| {
            let start = start.clone();
            std::thread::spawn(move || client(addr, k, &start))
        })
        .collect();
    // Clients hanging up mid-line while the others run.
    let vanishing = std::thread::spawn(move || {
        for i in 0..DISCONNECTS {
            let mut s = TcpStream::connect(addr).unwrap();
            let line = request(i);
            s.write_all(&line.as_bytes()[..line.len() / 2]).unwrap();
            if i % 2 == 0 {
                s.write_all(request(i).as_bytes()).unwrap();
                s.write_all(b"{\"robot\": 1, \"od").unwrap();
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    });
    start.wait();
    let t0 = Instant::now();
    let mut slowest = Duration::ZERO;
    let mut updates = 0;
    for (k, c) in clients.into_iter().enumerate() {
        let (ids, elapsed, u) = c.join().unwrap();
        let want: Vec<usize> = (k * REQUESTS..(k + 1) * REQUESTS).collect();
        if ids != want {
            let missing = want.iter().filter(|i| !ids.contains(i)).count();
            panic!(
                "client {k}: {} replies in {:.1} s, {missing} requests unanswered; server {:?}",
                ids.len(),
                elapsed.as_secs_f64(),
                server.stats()
            );
        }
        slowest = slowest.max(elapsed);
        updates += u;
    }
    let all = t0.elapsed();
    vanishing.join().unwrap();
    let (rss_after, hwm) = rss();
    // Every update broadcast since the stalled client's queue filled with replies is dropped.
    let waited = Instant::now();
    while server.stats().dropped_lines == 0 && waited.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let stats = server.stats();
    eprintln!(
        "{CLIENTS} clients x {REQUESTS} requests: all answered in {:.2} s (slowest client \
         {:.2} s), {updates} updates received alongside; stalled client sent {sent_by_stalled} \
         requests; RSS {:.1} MiB before, {:.1} MiB after (+{:.1} MiB), peak {:.1} MiB; \
         server stats {stats:?}",
        all.as_secs_f64(),
        slowest.as_secs_f64(),
        rss_before as f64 / 1048576.0,
        rss_after as f64 / 1048576.0,
        (rss_after as f64 - rss_before as f64) / 1048576.0,
        hwm as f64 / 1048576.0,
    );
    assert!(all < DEADLINE, "{:.1} s", all.as_secs_f64());
    assert!(
        rss_after.saturating_sub(rss_before) < RSS_GROWTH_MAX_BYTES,
        "RSS grew by {} bytes",
        rss_after - rss_before
    );
    assert!(sent_by_stalled > 0);
    assert!(
        stats.dropped_lines > 0,
        "the stalled client's updates are dropped, not queued: {stats:?}"
    );
    assert!(
        stats.accepted as usize >= CLIENTS + DISCONNECTS + 2,
        "{stats:?}"
    );

    // Still serving, with the stalled client still connected.
    let again = ask(addr);
    assert_eq!(again["reply"], "odom", "{again}");
    assert!(server.stats().clients >= 1);
    // The stalled client starts reading: its replies were held back, not dropped.
    stalled
        .set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    let mut reader = BufReader::new(stalled);
    let mut next = 0;
    while next < STALLED_CHECKED {
        let mut l = String::new();
        assert!(
            reader.read_line(&mut l).unwrap() > 0,
            "stalled client closed"
        );
        let v: Value = serde_json::from_str(&l).unwrap();
        if let Some(id) = v.get("request_id") {
            assert_eq!(
                id, next,
                "stalled client's replies in order, none dropped: {v}"
            );
            next += 1;
        }
    }
    drop(reader);
    assert_eq!(PANICS.load(Ordering::SeqCst), 0, "a thread panicked");

    stop.store(true, Ordering::SeqCst);
    server.stop();
    tracker.stop();
}
