//! The pose server in process: a tracker on a scripted source (a small frame with the world
//! marker and robot 1, or tiny blank frames to flood the clients), several TCP clients.
//!
//! Checked: broadcast reaches every client; odometry replies against the conversion computed
//! here independently (`r = θw − θc`, `Vd = Vw − R(r)·Vc`) and against
//! `OdometryConversion`; malformed, absurd-odometry, unknown-robot and over-long lines get error lines and the
//! connection stays up; a client that never reads does not stall a fast one (its queue drops
//! instead); a client leaving mid-line does no harm; non-loopback addresses are refused.
//!
//! Tolerance: `EXACT_TOL` = 1e-12, float rounding of a handful of operations (the reply's
//! numbers are printed with round-trip precision).

use crate::common;

use image::GrayImage;
use overcam::aruco::{marker_image, Dictionary};
use overcam::localize::odometry::wrap_angle;
use overcam::localize::server::{Server, ServerConfig, ServerError};
use overcam::localize::{
    Frame, FrameSource, Localizer, OdometryConversion, Pose2, SourceError, Tracker, TrackerConfig,
};
use serde_json::{json, Value};
use std::io::{BufRead, BufReader, Write};
use std::net::{Shutdown, SocketAddr, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

const EXACT_TOL: f64 = 1e-12;
/// A static scene's pose between two frames: only the world fusion's rounding moves it (metres
/// and radians).
const STATIC_SCENE_TOL: f64 = 1e-9;

fn localizer() -> Localizer {
    common::small_localizer()
}

/// World marker 0 and robot marker 1 (turned by 90°) on a white 160x120 frame.
fn scene() -> GrayImage {
    let dict = Dictionary::predefined("4x4_50").unwrap();
    let mut img = GrayImage::from_pixel(160, 120, image::Luma([255]));
    let m0 = marker_image(dict, 0, 40, 1).unwrap();
    image::imageops::replace(&mut img, &m0, 20, 40);
    let m1 = image::imageops::rotate90(&marker_image(dict, 1, 40, 1).unwrap());
    image::imageops::replace(&mut img, &m1, 90, 40);
    img
}

/// An endless source: `first` once, then `rest` forever, one frame every `period`.
struct Endless {
    first: Option<GrayImage>,
    rest: GrayImage,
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
        let image = self.first.take().unwrap_or_else(|| self.rest.clone());
        let index = self.index;
        self.index += 1;
        Ok(Some(Frame {
            index,
            captured_at: Instant::now(),
            t_s: index as f64 * self.period.as_secs_f64(),
            image,
            path: None,
            truth: None,
        }))
    }
}

struct Rig {
    server: Server,
    tracker: Tracker,
    stop: Arc<AtomicBool>,
}

impl Drop for Rig {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        self.server.stop();
        self.tracker.stop();
    }
}

/// The scene every 20 ms (robot 1 always seen).
fn scene_rig() -> Rig {
    rig(
        None,
        scene(),
        Duration::from_millis(20),
        ServerConfig::new("127.0.0.1:0"),
    )
}

fn rig(first: Option<GrayImage>, rest: GrayImage, period: Duration, config: ServerConfig) -> Rig {
    let stop = Arc::new(AtomicBool::new(false));
    let source = Endless {
        first,
        rest,
        period,
        index: 0,
        stop: stop.clone(),
    };
    let tracker = Tracker::start(source, localizer(), TrackerConfig::default()).unwrap();
    let server = Server::start(tracker.handle(), config).unwrap();
    Rig {
        server,
        tracker,
        stop,
    }
}

struct Conn {
    reader: BufReader<TcpStream>,
    writer: TcpStream,
}

impl Conn {
    fn open(addr: SocketAddr) -> Self {
        let s = TcpStream::connect(addr).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
        Self {
            writer: s.try_clone().unwrap(),
            reader: BufReader::new(s),
        }
    }

    fn line(&mut self) -> Value {
        let mut l = String::new();
        let n = self.reader.read_line(&mut l).expect("read a line in time");
        assert!(n > 0, "the server closed the connection");
        serde_json::from_str(&l).unwrap_or_else(|e| panic!("not JSON: {l}: {e}"))
    }

    /// The next line that is not a state update (a reply or an error).
    fn reply(&mut self) -> Value {
        loop {
            let v = self.line();
            if v.get("reply").is_some() || v.get("error").is_some() {
                return v;
            }
            assert!(v.get("frame").is_some(), "neither update nor reply: {v}");
        }
    }

    fn send(&mut self, text: &str) {
        self.writer.write_all(text.as_bytes()).unwrap();
    }
}

fn f(v: &Value, k: &str) -> f64 {
    v[k].as_f64()
        .unwrap_or_else(|| panic!("no number {k} in {v}"))
}

#[test]
fn every_client_receives_the_updates() {
    let rig = scene_rig();
    let addr = rig.server.local_addr();
    let mut conns: Vec<Conn> = (0..4).map(|_| Conn::open(addr)).collect();
    let mut firsts = Vec::new();
    for c in &mut conns {
        let mut last = None;
        for _ in 0..5 {
            let v = c.line();
            let frame = v["frame"].as_u64().unwrap();
            assert!(last.is_none_or(|l| frame > l), "frames increase: {v}");
            last = Some(frame);
            assert_eq!(v["world_visible"], true, "{v}");
            assert_eq!(v["robots"][0]["id"], 1);
        }
        firsts.push(last.unwrap());
    }
    // All connected at once: the same stream (frames overlap in time).
    let (lo, hi) = (firsts.iter().min().unwrap(), firsts.iter().max().unwrap());
    assert!(hi - lo < 50, "{firsts:?}");
    assert_eq!(rig.server.stats().clients, 4);
}

#[test]
fn odometry_replies_match_the_conversion_computed_independently() {
    let rig = scene_rig();
    let mut c = Conn::open(rig.server.local_addr());
    let _ = c.line(); // the robot is seen
    for (x, y, yaw) in [(0.0, 0.0, 0.0), (0.25, -0.4, 2.5), (-3.0, 1.5, -3.1)] {
        c.send(&format!(
            "{}\n",
            json!({"robot": 1, "odom": {"x": x, "y": y, "yaw": yaw}, "request_id": "q"})
        ));
        let v = c.reply();
        assert_eq!(v["reply"], "odom", "{v}");
        assert_eq!(v["robot"], 1);
        assert_eq!(v["request_id"], "q");
        let w = &v["world"];
        let (wx, wy, wyaw) = (f(w, "x"), f(w, "y"), f(w, "yaw"));
        // The world pose is the tracker's. The scene is static, but the localizer fuses the
        // world frame over frames, so a newer frame may differ in the last digits.
        let latest = rig.tracker.latest().unwrap();
        let robot = latest.robot(1).unwrap();
        for (a, b) in [
            (robot.pose.x, wx),
            (robot.pose.y, wy),
            (robot.pose.yaw, wyaw),
        ] {
            assert!(
                (a - b).abs() < STATIC_SCENE_TOL,
                "tracker {a} vs reply {b}: {v}"
            );
        }
        // The marker is turned by 90° in the image: a heading far from 0.
        assert!(wyaw.abs() > 0.5, "{v}");
        // Independently: r = θw − θc, Vd = Vw − R(r)·Vc.
        let r = wrap_angle(wyaw - yaw);
        let (s, co) = r.sin_cos();
        let vd = [wx - (co * x - s * y), wy - (s * x + co * y)];
        assert!((f(&v, "r") - r).abs() < EXACT_TOL, "{v}");
        assert!(
            (v["vd"][0].as_f64().unwrap() - vd[0]).abs() < EXACT_TOL,
            "{v}"
        );
        assert!(
            (v["vd"][1].as_f64().unwrap() - vd[1]).abs() < EXACT_TOL,
            "{v}"
        );
        let conv =
            OdometryConversion::from_pair(Pose2::new(wx, wy, wyaw), Pose2::new(x, y, yaw)).unwrap();
        assert!((conv.r - f(&v, "r")).abs() < EXACT_TOL);
        let back = &v["odom_in_world"];
        assert!((f(back, "x") - wx).abs() < EXACT_TOL, "{v}");
        assert!((f(back, "y") - wy).abs() < EXACT_TOL, "{v}");
        assert!(wrap_angle(f(back, "yaw") - wyaw).abs() < EXACT_TOL, "{v}");
        assert_eq!(v["odom"], json!({"x": x, "y": y, "yaw": yaw}));
    }
}

#[test]
fn bad_requests_get_error_lines_and_the_connection_stays_up() {
    let rig = scene_rig();
    let mut c = Conn::open(rig.server.local_addr());
    let _ = c.line();
    for bad in [
        "not json",
        "{\"robot\": 1}",
        "[1, 2]",
        "",
        "{\"robot\": -1, \"odom\": {}}",
    ] {
        c.send(&format!("{bad}\n"));
        let v = c.reply();
        assert!(
            v["error"].as_str().unwrap().contains("malformed"),
            "{bad}: {v}"
        );
    }
    // Absurd odometry: an error naming the field, not a wrong answer.
    for (odom, fragment) in [
        (
            r#"{"x": 1e308, "y": 0, "yaw": 0}"#,
            "odometry pose x = 1e308",
        ),
        (
            r#"{"x": 0, "y": 0, "yaw": 1e300}"#,
            "odometry pose yaw = 1e300",
        ),
    ] {
        c.send(&format!("{{\"robot\": 1, \"odom\": {odom}}}\n"));
        let v = c.reply();
        let e = v["error"].as_str().unwrap_or_else(|| panic!("{odom}: {v}"));
        assert!(e.contains(&format!("bad odometry: {fragment}")), "{e}");
    }
    c.send("{\"robot\": 9, \"odom\": {\"x\": 0, \"y\": 0, \"yaw\": 0}}\n");
    let v = c.reply();
    assert!(v["error"].as_str().unwrap().contains("robot 9"), "{v}");
    assert_eq!(v["robot"], 9);
    // An over-long line: rejected, skipped up to its newline, then service as usual.
    let long = "x".repeat(200_000);
    c.send(&long);
    c.send("\n{\"robot\": 1, \"odom\": {\"x\": 0, \"y\": 0, \"yaw\": 0}}\n");
    let v = c.reply();
    assert!(
        v["error"].as_str().unwrap().contains("longer than 65536"),
        "{v}"
    );
    let v = c.reply();
    assert_eq!(v["reply"], "odom", "{v}");
}

#[test]
fn a_client_leaving_mid_line_does_no_harm() {
    let rig = scene_rig();
    let addr = rig.server.local_addr();
    {
        let mut gone = Conn::open(addr);
        let _ = gone.line();
        gone.send("{\"robot\": 1, \"od");
        gone.writer.shutdown(Shutdown::Both).unwrap();
    }
    let mut c = Conn::open(addr);
    c.send("{\"robot\": 1, \"odom\": {\"x\": 0, \"y\": 0, \"yaw\": 0}}\n");
    assert_eq!(c.reply()["reply"], "odom");
    let deadline = Instant::now() + Duration::from_secs(10);
    while rig.server.stats().clients != 1 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(
        rig.server.stats().clients,
        1,
        "the departed client is cleaned up"
    );
    assert!(rig.server.stats().accepted >= 2);
}

#[test]
fn a_client_that_never_reads_does_not_stall_a_fast_one() {
    // Robot 1 seen once, then tiny blank frames as fast as possible: a flood of update lines
    // (the robot stays listed), which fills a non-reading client's socket buffers quickly.
    let mut config = ServerConfig::new("127.0.0.1:0");
    config.client_queue = 8;
    let blank = GrayImage::from_pixel(16, 16, image::Luma([200]));
    let rig = rig(Some(scene()), blank, Duration::from_micros(100), config);
    let addr = rig.server.local_addr();
    let slow = TcpStream::connect(addr).unwrap(); // never read
    let mut fast = Conn::open(addr);
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut received = 0u64;
    while rig.server.stats().dropped_lines == 0 {
        assert!(Instant::now() < deadline, "the slow client never backed up");
        let _ = fast.line();
        received += 1;
    }
    // Now the slow client is backed up: the fast one still gets the live stream.
    let t0 = Instant::now();
    let mut last_frame = 0;
    let mut n = 0;
    while t0.elapsed() < Duration::from_millis(500) {
        last_frame = fast.line()["frame"].as_u64().unwrap();
        n += 1;
    }
    let now = rig.tracker.latest().unwrap().frame;
    assert!(n > 100, "only {n} lines in 0.5 s (after {received})");
    assert!(
        now.saturating_sub(last_frame) < 2000,
        "fast client lags: {last_frame} vs {now}"
    );
    assert!(rig.server.stats().dropped_lines > 0);
    drop(slow);
}

#[test]
fn non_loopback_addresses_are_refused_unless_allowed() {
    let config = ServerConfig::new("0.0.0.0:0");
    assert!(matches!(
        config.resolve(),
        Err(ServerError::NotLoopback { .. })
    ));
    let mut allowed = config.clone();
    allowed.allow_remote = true;
    assert!(allowed.resolve().is_ok());
    assert!(matches!(
        ServerConfig::new("no-port").resolve(),
        Err(ServerError::BadAddress { .. })
    ));
    assert!(ServerConfig::new("localhost:0").resolve().is_ok());
}

/// A source that never delivers a frame (the tracker publishes nothing), until stopped.
struct Silent {
    stop: Arc<AtomicBool>,
}

impl FrameSource for Silent {
    fn next_frame(&mut self) -> Result<Option<Frame>, SourceError> {
        while !self.stop.load(Ordering::SeqCst) {
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(None)
    }
}

/// A server on a tracker that publishes nothing: clients are idle unless they talk.
fn silent_rig(config: ServerConfig) -> Rig {
    let stop = Arc::new(AtomicBool::new(false));
    let source = Silent { stop: stop.clone() };
    let tracker = Tracker::start(source, localizer(), TrackerConfig::default()).unwrap();
    let server = Server::start(tracker.handle(), config).unwrap();
    Rig {
        server,
        tracker,
        stop,
    }
}

/// Every line until the server closes the connection.
fn read_to_eof(c: &mut Conn) -> Vec<Value> {
    let mut out = Vec::new();
    loop {
        let mut l = String::new();
        if c.reader.read_line(&mut l).expect("read in time") == 0 {
            return out;
        }
        out.push(serde_json::from_str(&l).unwrap_or_else(|e| panic!("not JSON: {l}: {e}")));
    }
}

#[test]
fn a_half_closed_client_gets_every_reply_then_eof() {
    let rig = scene_rig();
    let mut c = Conn::open(rig.server.local_addr());
    let _ = c.line(); // robot 1 seen
    let mut requests = String::new();
    for k in 0..20 {
        requests.push_str(&format!(
            "{{\"robot\": 1, \"odom\": {{\"x\": 0.1, \"y\": 0, \"yaw\": 0}}, \"request_id\": {k}}}"
        ));
        // The last request has no newline: the end of input ends it.
        if k < 19 {
            requests.push('\n');
        }
    }
    c.send(&requests);
    c.writer.shutdown(Shutdown::Write).unwrap();
    let replies: Vec<Value> = read_to_eof(&mut c)
        .into_iter()
        .filter(|v| v.get("request_id").is_some())
        .collect();
    let ids: Vec<u64> = replies
        .iter()
        .map(|v| v["request_id"].as_u64().unwrap())
        .collect();
    assert_eq!(ids, (0..20).collect::<Vec<u64>>(), "{replies:?}");
    assert!(replies.iter().all(|v| v["reply"] == "odom"), "{replies:?}");
}

#[test]
fn idle_clients_time_out_and_give_their_place_when_the_server_is_full() {
    let mut config = ServerConfig::new("127.0.0.1:0");
    config.max_clients = 3;
    config.idle_timeout = None;
    config.evict_idle_after = Duration::from_millis(300);
    let rig = silent_rig(config);
    let addr = rig.server.local_addr();
    let idle: Vec<TcpStream> = (0..3).map(|_| TcpStream::connect(addr).unwrap()).collect();
    // All three fresh: a newcomer is refused.
    let mut early = Conn::open(addr);
    let refused = early.line();
    assert!(
        refused["error"]
            .as_str()
            .unwrap()
            .contains("too many clients"),
        "{refused}"
    );
    std::thread::sleep(Duration::from_millis(600));
    // Now the longest-idle client gives its place; the newcomer is served.
    let mut late = Conn::open(addr);
    late.send("{\"robot\": 1, \"odom\": {\"x\": 0, \"y\": 0, \"yaw\": 0}}\n");
    let v = late.reply();
    assert!(
        v["error"].as_str().unwrap().contains("not currently seen"),
        "served: {v}"
    );
    assert_eq!(rig.server.stats().idle_closed, 1);
    drop(idle);

    // With a timeout, an idle client is closed; one that talks stays.
    let mut config = ServerConfig::new("127.0.0.1:0");
    config.idle_timeout = Some(Duration::from_millis(300));
    let rig = silent_rig(config);
    let addr = rig.server.local_addr();
    let mut quiet = Conn::open(addr);
    let mut talker = Conn::open(addr);
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_millis(900) {
        talker.send("{\"robot\": 1, \"odom\": {\"x\": 0, \"y\": 0, \"yaw\": 0}}\n");
        let _ = talker.reply();
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(read_to_eof(&mut quiet).is_empty(), "closed without a line");
    assert!(t0.elapsed() < Duration::from_secs(5));
    talker.send("{\"robot\": 1, \"odom\": {\"x\": 0, \"y\": 0, \"yaw\": 0}}\n");
    assert!(talker.reply().get("error").is_some(), "still served");
    assert_eq!(rig.server.stats().idle_closed, 1);
}

#[test]
fn clients_that_send_long_ids_and_never_read_hold_a_bounded_memory() {
    const BUDGET: usize = 64 * 1024;
    const ID_BYTES: usize = 50_000;
    const CLIENTS: usize = 4;
    let mut config = ServerConfig::new("127.0.0.1:0");
    config.client_output_bytes = BUDGET;
    let rig = rig(None, scene(), Duration::from_millis(20), config);
    let addr = rig.server.local_addr();
    let id = "x".repeat(ID_BYTES);
    let line =
        format!("{{\"robot\": 1, \"odom\": {{\"x\": 0, \"y\": 0, \"yaw\": 0}}, \"request_id\": \"{id}\"}}\n");
    let streams: Vec<TcpStream> = (0..CLIENTS)
        .map(|_| {
            let s = TcpStream::connect(addr).unwrap();
            s.set_write_timeout(Some(Duration::from_secs(3))).unwrap();
            s
        })
        .collect();
    let writers: Vec<_> = streams
        .iter()
        .map(|s| {
            let mut s = s.try_clone().unwrap();
            let line = line.clone();
            std::thread::spawn(move || {
                for _ in 0..200 {
                    if s.write_all(line.as_bytes()).is_err() {
                        return;
                    }
                }
            })
        })
        .collect();
    for w in writers {
        w.join().unwrap();
    }
    std::thread::sleep(Duration::from_millis(300));
    let stats = rig.server.stats();
    // Each queue holds at most its budget plus the one line always accepted.
    let bound = CLIENTS * (BUDGET + ID_BYTES + 1024);
    println!("{stats:?}, bound {bound}");
    assert!(
        stats.queued_bytes <= bound,
        "{} bytes queued, bound {bound}",
        stats.queued_bytes
    );
    assert!(stats.requests > CLIENTS as u64, "{stats:?}");
    drop(streams);
}
