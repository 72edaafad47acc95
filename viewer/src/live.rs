//! Live streaming: the same messages the trace file gets, also sent to a
//! Rerun viewer (or gRPC server) over gRPC while the run goes on.
//!
//! The file comes first. [`LiveSink`] is the second sink of the trace's
//! `RecordingStream` (beside its `FileSink`), so the live view gets exactly
//! the file's entities, timelines and blueprint. It never waits: a message
//! goes into a bounded queue with `try_send`, and a full queue (a viewer
//! that is slow, not there yet, or gone) drops the message and counts it. A
//! forwarder thread hands the queue to Rerun's own `GrpcSink`, whose client
//! connects (and reconnects until it first succeeds) in its own thread.
//! Flushing the trace never flushes the live sink, so a stalled viewer cannot
//! hold up the file either.
//!
//! [`LiveStats`] (in `viewer.json` as `live`) says what reached the gRPC
//! client and what did not.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use crossbeam_channel::{Receiver, RecvTimeoutError, Sender, TrySendError};
use rerun::external::re_uri::{ProxyUri, RedapUri};
use rerun::log::LogMsg;
use rerun::sink::{GrpcSink, GrpcSinkConnectionState, LogSink, SinkFlushError};

/// Rerun messages (each one block of rows, a static or a blueprint part)
/// the queue holds; at the logger's 1000-row blocks about 30 s of a 1 kHz run.
pub const QUEUE_MESSAGES: usize = 1024;

/// How long the end of a run waits for the viewer to take what is queued.
pub const FINISH_TIMEOUT: Duration = Duration::from_secs(3);

/// The forwarder's last flush: shorter than [`FINISH_TIMEOUT`], so that a
/// viewer that never came is told apart from one still taking data.
const FLUSH_TIMEOUT: Duration = Duration::from_secs(2);

/// The default port of a Rerun viewer's gRPC server (`rerun --port`).
pub const DEFAULT_PORT: u16 = rerun::DEFAULT_SERVER_PORT;

/// Parses a live target: a Rerun proxy URL (`rerun+http://HOST:PORT/proxy`)
/// or the shorthand `HOST:PORT`. The error says what was expected.
pub fn parse_url(url: &str) -> Result<ProxyUri, String> {
    let full = if url.contains("://") {
        url.to_owned()
    } else {
        format!("rerun+http://{url}/proxy")
    };
    match full.parse::<RedapUri>() {
        Ok(RedapUri::Proxy(uri)) => Ok(uri),
        Ok(_) => Err(format!(
            "\"{url}\" is not a viewer's gRPC endpoint (expected rerun+http://HOST:PORT/proxy or HOST:PORT)"
        )),
        Err(e) => Err(format!(
            "\"{url}\": {e} (expected rerun+http://HOST:PORT/proxy or HOST:PORT)"
        )),
    }
}

/// What the live stream delivered, for `viewer.json`.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct LiveStats {
    /// The viewer's gRPC endpoint.
    pub url: String,
    /// The gRPC client was connected at some point.
    pub connected: bool,
    /// Messages handed to the gRPC client while it was not disconnected.
    pub sent: u64,
    /// Messages dropped because the queue was full (viewer slow or absent).
    pub dropped: u64,
    /// Messages that came after the connection was lost (not sent).
    pub undelivered: u64,
    /// Everything sent was acknowledged as written to the connection at the end.
    pub flushed: bool,
    /// How the stream ended: `connected`, `never connected`, `disconnected`,
    /// or `still sending` (the end did not wait longer than [`FINISH_TIMEOUT`]).
    pub end: String,
}

impl LiveStats {
    /// Messages the viewer did not get: dropped plus undelivered.
    pub fn not_sent(&self) -> u64 {
        self.dropped + self.undelivered
    }
}

#[derive(Default)]
struct Counters {
    connected: AtomicBool,
    sent: AtomicU64,
    dropped: AtomicU64,
    undelivered: AtomicU64,
    flushed: AtomicBool,
    disconnected: AtomicBool,
}

/// The trace's second sink: a non-blocking queue in front of Rerun's
/// gRPC sink (module docs).
pub struct LiveSink {
    tx: Sender<LogMsg>,
    counters: Arc<Counters>,
}

impl LogSink for LiveSink {
    fn send(&self, msg: LogMsg) {
        match self.tx.try_send(msg) {
            Ok(()) => {}
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                self.counters.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Never waits for the viewer: the file's flush must not depend on it.
    fn flush_blocking(&self, _timeout: Duration) -> Result<(), SinkFlushError> {
        Ok(())
    }
}

/// The forwarder's end: [`LiveHandle::finish`] closes the stream.
pub struct LiveHandle {
    url: String,
    counters: Arc<Counters>,
    closing: Arc<AtomicBool>,
    done: Receiver<()>,
}

/// Starts the forwarder towards `uri` and returns the sink for the trace's
/// stream and the handle that ends it.
pub fn connect(uri: ProxyUri) -> (LiveSink, LiveHandle) {
    let (tx, rx) = crossbeam_channel::bounded(QUEUE_MESSAGES);
    let (done_tx, done_rx) = crossbeam_channel::bounded(1);
    let counters = Arc::new(Counters::default());
    let closing = Arc::new(AtomicBool::new(false));
    let url = uri.to_string();
    {
        let counters = counters.clone();
        let closing = closing.clone();
        std::thread::Builder::new()
            .name("live-forwarder".into())
            .spawn(move || {
                forward(GrpcSink::new(uri), &rx, &counters, &closing);
                let _ = done_tx.send(());
            })
            .expect("spawning the live forwarder thread");
    }
    (
        LiveSink {
            tx,
            counters: counters.clone(),
        },
        LiveHandle {
            url,
            counters,
            closing,
            done: done_rx,
        },
    )
}

/// Messages handed to the gRPC client before it connected: fewer than its
/// own queue holds (100), so that a send never blocks on a viewer that is not
/// there. They carry the recording's start (store info, blueprint, series
/// names), so a viewer that comes later still gets a named recording.
pub const BEFORE_CONNECT_MESSAGES: u64 = 64;

fn forward(grpc: GrpcSink, rx: &Receiver<LogMsg>, c: &Counters, closing: &AtomicBool) {
    let mut before_connect = 0_u64;
    loop {
        match grpc.status() {
            GrpcSinkConnectionState::Connected => c.connected.store(true, Ordering::Relaxed),
            GrpcSinkConnectionState::Disconnected(_) => {
                c.disconnected.store(true, Ordering::Relaxed);
            }
            GrpcSinkConnectionState::Connecting { .. } => {}
        }
        match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(msg) => {
                let connected = c.connected.load(Ordering::Relaxed);
                if c.disconnected.load(Ordering::Relaxed) {
                    c.undelivered.fetch_add(1, Ordering::Relaxed);
                } else if !connected && before_connect >= BEFORE_CONNECT_MESSAGES {
                    c.dropped.fetch_add(1, Ordering::Relaxed);
                } else {
                    before_connect += u64::from(!connected);
                    // Blocks only on a connected viewer's backpressure.
                    grpc.send(msg);
                    c.sent.fetch_add(1, Ordering::Relaxed);
                }
            }
            Err(RecvTimeoutError::Timeout) if !closing.load(Ordering::Acquire) => {}
            Err(RecvTimeoutError::Timeout | RecvTimeoutError::Disconnected) => break,
        }
        if closing.load(Ordering::Acquire) && rx.is_empty() {
            break;
        }
    }
    if c.disconnected.load(Ordering::Relaxed) {
        return;
    }
    // Bounded: the client gives up after its 5 s connect timeout, or at ours.
    let flushed = grpc.flush_blocking(FLUSH_TIMEOUT).is_ok();
    c.flushed.store(flushed, Ordering::Relaxed);
    match grpc.status() {
        GrpcSinkConnectionState::Connected => c.connected.store(true, Ordering::Relaxed),
        GrpcSinkConnectionState::Disconnected(_) => c.disconnected.store(true, Ordering::Relaxed),
        GrpcSinkConnectionState::Connecting { .. } => {}
    }
    if !flushed {
        // Dropping the client would wait for the viewer without a bound
        // (its `Drop` flushes with no timeout); its thread ends with the process.
        std::mem::forget(grpc);
    }
}

impl LiveHandle {
    /// Closes the stream once the queue is empty and waits at most
    /// `timeout` for the viewer to take it; returns what was delivered.
    pub fn finish(self, timeout: Duration) -> LiveStats {
        self.closing.store(true, Ordering::Release);
        let finished = self.done.recv_timeout(timeout).is_ok();
        let c = &self.counters;
        let connected = c.connected.load(Ordering::Relaxed);
        let end = if !finished {
            "still sending"
        } else if !connected {
            "never connected"
        } else if c.disconnected.load(Ordering::Relaxed) {
            "disconnected"
        } else {
            "connected"
        };
        LiveStats {
            url: self.url,
            connected,
            sent: c.sent.load(Ordering::Relaxed),
            dropped: c.dropped.load(Ordering::Relaxed),
            undelivered: c.undelivered.load(Ordering::Relaxed),
            flushed: finished && c.flushed.load(Ordering::Relaxed),
            end: end.to_owned(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    #[test]
    fn urls_take_the_full_form_and_the_host_port_shorthand() {
        let full = parse_url("rerun+http://127.0.0.1:9876/proxy").unwrap();
        assert_eq!(full.to_string(), "rerun+http://127.0.0.1:9876/proxy");
        let short = parse_url("10.0.0.2:9877").unwrap();
        assert_eq!(short.to_string(), "rerun+http://10.0.0.2:9877/proxy");
        let err = parse_url("http://").unwrap_err();
        assert!(
            err.contains("expected rerun+http://HOST:PORT/proxy"),
            "{err}"
        );
    }

    #[test]
    fn no_viewer_costs_nothing_and_everything_is_counted() {
        // A port nothing listens on: the client keeps trying to connect.
        let port = {
            let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
            l.local_addr().unwrap().port()
        };
        let (sink, handle) = connect(parse_url(&format!("127.0.0.1:{port}")).unwrap());
        let rec = rerun::RecordingStreamBuilder::new("live-test")
            .enabled(true)
            .buffered()
            .unwrap();
        rec.set_sink(Box::new(sink));
        let t0 = Instant::now();
        for i in 0..(3 * QUEUE_MESSAGES) {
            rec.log_static(format!("e{i}"), &rerun::TextLog::new("x"))
                .unwrap();
            rec.flush_blocking().unwrap();
        }
        let logging = t0.elapsed();
        drop(rec);
        let t1 = Instant::now();
        let stats = handle.finish(Duration::from_secs(10));
        // The flush gives up after the client's 5 s connect timeout.
        assert!(t1.elapsed() < Duration::from_secs(8), "{:?}", t1.elapsed());
        assert!(logging < Duration::from_secs(5), "logging took {logging:?}");
        assert!(!stats.connected);
        assert!(!stats.flushed);
        assert_eq!(stats.end, "never connected");
        assert!(stats.dropped > 0, "{stats:?}");
        // Every message is either sent (queued in the client) or dropped.
        assert!(
            stats.sent + stats.not_sent() >= 3 * QUEUE_MESSAGES as u64,
            "{stats:?}"
        );
    }
}
