//! A local OpenAI-compatible server for tests and benches: answers `POST /chat/completions` on
//! 127.0.0.1 with a behaviour chosen per request (a valid completion, garbage, an HTTP error, a
//! slow or truncated reply), speaking just enough HTTP/1.1. It fakes one fault at a time so the
//! backend's handling of each is tested on a real socket.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

/// What the server does with one request.
#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    /// 200 with a completion whose message content is this text, and token usage.
    Content(String),
    /// 200 with this raw body (garbage, not a completion).
    Body(String),
    /// This HTTP status with a small JSON error body.
    Status(u16),
    /// Waits, then replies.
    Slow(Duration, Box<Reply>),
    /// Promises a longer body than it sends, then closes.
    Truncated,
    /// Closes the connection without replying.
    Hang,
}

/// A request the server received.
#[derive(Debug, Clone, PartialEq)]
pub struct Received {
    pub path: String,
    /// Header lines as sent (`Name: value`).
    pub headers: Vec<String>,
    pub body: String,
}

type Behaviour = Box<dyn FnMut(&Received) -> Reply + Send>;

/// The running server; stops when dropped.
pub struct FakeVlm {
    addr: SocketAddr,
    received: Arc<Mutex<Vec<Received>>>,
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

impl FakeVlm {
    /// Starts a server whose replies `behaviour` chooses.
    pub fn start(
        behaviour: impl FnMut(&Received) -> Reply + Send + 'static,
    ) -> std::io::Result<Self> {
        let listener = TcpListener::bind("127.0.0.1:0")?;
        listener.set_nonblocking(true)?;
        let addr = listener.local_addr()?;
        let received = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let (r2, s2) = (received.clone(), stop.clone());
        let mut behaviour: Behaviour = Box::new(behaviour);
        let handle = std::thread::spawn(move || {
            while !s2.load(Ordering::Acquire) {
                match listener.accept() {
                    Ok((stream, _)) => {
                        let _ = serve(stream, &mut behaviour, &r2, &s2);
                    }
                    Err(_) => std::thread::sleep(Duration::from_millis(2)),
                }
            }
        });
        Ok(Self {
            addr,
            received,
            stop,
            handle: Some(handle),
        })
    }

    /// `http://127.0.0.1:<port>/v1`.
    pub fn base_url(&self) -> String {
        format!("http://{}/v1", self.addr)
    }

    /// Every request received so far.
    pub fn received(&self) -> Vec<Received> {
        self.received.lock().map(|r| r.clone()).unwrap_or_default()
    }
}

impl Drop for FakeVlm {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// A chat-completions body with `content` and token usage.
pub fn completion(content: &str) -> String {
    serde_json::json!({
        "id": "cmpl-1",
        "object": "chat.completion",
        "choices": [{"index": 0, "message": {"role": "assistant", "content": content}, "finish_reason": "stop"}],
        "usage": {"prompt_tokens": 1200, "completion_tokens": 12, "total_tokens": 1212},
    })
    .to_string()
}

fn serve(
    stream: TcpStream,
    behaviour: &mut Behaviour,
    log: &Mutex<Vec<Received>>,
    stop: &AtomicBool,
) -> std::io::Result<()> {
    stream.set_nonblocking(false)?;
    stream.set_read_timeout(Some(Duration::from_secs(5)))?;
    let mut reader = BufReader::new(stream.try_clone()?);
    let mut line = String::new();
    reader.read_line(&mut line)?;
    let path = line.split_whitespace().nth(1).unwrap_or("").to_owned();
    let mut headers = Vec::new();
    let mut len = 0usize;
    loop {
        line.clear();
        if reader.read_line(&mut line)? == 0 {
            break;
        }
        let h = line.trim_end().to_owned();
        if h.is_empty() {
            break;
        }
        if let Some(v) = h.to_ascii_lowercase().strip_prefix("content-length:") {
            len = v.trim().parse().unwrap_or(0);
        }
        headers.push(h);
    }
    let mut body = vec![0; len];
    reader.read_exact(&mut body)?;
    let req = Received {
        path,
        headers,
        body: String::from_utf8_lossy(&body).into_owned(),
    };
    let reply = behaviour(&req);
    if let Ok(mut l) = log.lock() {
        l.push(req);
    }
    respond(stream, reply, stop)
}

fn respond(mut stream: TcpStream, reply: Reply, stop: &AtomicBool) -> std::io::Result<()> {
    let write = |s: &mut TcpStream, status: u16, body: &str| {
        write!(
            s,
            "HTTP/1.1 {status} X\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
            body.len()
        )
    };
    match reply {
        Reply::Content(c) => write(&mut stream, 200, &completion(&c)),
        Reply::Body(b) => write(&mut stream, 200, &b),
        Reply::Status(s) => write(
            &mut stream,
            s,
            "{\"error\": {\"message\": \"fake failure\"}}",
        ),
        Reply::Slow(d, inner) => {
            let until = std::time::Instant::now() + d;
            while std::time::Instant::now() < until && !stop.load(Ordering::Acquire) {
                std::thread::sleep(Duration::from_millis(5));
            }
            respond(stream, *inner, stop)
        }
        Reply::Truncated => {
            let body = completion("<id_0>");
            write!(
                stream,
                "HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{}",
                body.len() + 100,
                &body[..body.len() / 2]
            )
        }
        Reply::Hang => Ok(()),
    }
}
