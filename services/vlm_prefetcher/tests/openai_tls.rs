//! The OpenAI-compatible backend over HTTPS (`tls` feature): a local TLS server (Python's `ssl`,
//! certificates from the `openssl` command, a private CA) answers a candidate query when the CA is
//! trusted through `ca_file`, and the handshake is refused — a clear connection error, no answer
//! — with Mozilla's roots. Without the feature, an `https://` URL is refused naming the feature.
//! Skips with a message where python3 or openssl is missing.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;

use ipc_types::{VlmCandidate, answer_status, candidate_kind};
use seeker_vlm_prefetcher::backend::openai::{OpenAiBackend, OpenAiConfig, check_tls};
use seeker_vlm_prefetcher::latency::RunClock;
use seeker_vlm_prefetcher::prompt::{self, ImageSources};
use seeker_vlm_prefetcher::query::{Kind, Options, Query, Request};
use seeker_vlm_prefetcher::scene::Scene;
use seeker_vlm_prefetcher::service::answer_of;
use seeker_vlm_prefetcher::worker::run_one;

fn candidate_query() -> Query {
    let request = Request {
        request_id: 3,
        kind_wire: Kind::SelectCandidate.wire(),
        target: "toilet".into(),
        candidates: (0..2)
            .map(|id| VlmCandidate {
                id,
                kind: candidate_kind::FRONTIER,
                ..VlmCandidate::default()
            })
            .collect(),
        ..Request::default()
    };
    let scene = Scene::decode(1, 1, &[]);
    let options = Options::of(&request, &scene);
    let prompt = prompt::build(
        Kind::SelectCandidate,
        &scene,
        &request,
        &options,
        0.0,
        ImageSources::default(),
    );
    Query {
        kind: Kind::SelectCandidate,
        request,
        scene: Arc::new(scene),
        options,
        prompt,
        max_time_s: 0.0,
    }
}

#[cfg(not(feature = "tls"))]
#[test]
fn https_without_the_tls_feature_is_refused_naming_the_feature() {
    let cfg = OpenAiConfig {
        base_url: "https://api.example.com/v1".into(),
        ..OpenAiConfig::default()
    };
    let e = check_tls(&cfg).unwrap_err();
    assert!(e.contains("--features tls"), "{e}");
    // A backend built anyway answers every call with that error, never a panic.
    let mut b = OpenAiBackend::new(cfg);
    let a = answer_of(&run_one(&mut b, &candidate_query(), &RunClock::Wall));
    assert_eq!(a.status, answer_status::BACKEND_ERROR, "{a:?}");
}

/// A temporary directory removed on drop.
struct TempDir(PathBuf);

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A TLS chat-completions server that answers `<id_1>`; killed on drop.
struct TlsServer {
    child: Child,
    port: u16,
}

impl Drop for TlsServer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

const SERVER: &str = r#"
import http.server, json, ssl, sys
class H(http.server.BaseHTTPRequestHandler):
    def do_POST(self):
        self.rfile.read(int(self.headers.get("Content-Length", 0)))
        body = json.dumps({"choices": [{"message": {"content": "<id_1>"}}],
                           "usage": {"prompt_tokens": 5, "completion_tokens": 2}}).encode()
        self.send_response(200)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)
    def log_message(self, *args):
        pass
srv = http.server.HTTPServer(("127.0.0.1", 0), H)
ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
ctx.load_cert_chain(sys.argv[1], sys.argv[2])
srv.socket = ctx.wrap_socket(srv.socket, server_side=True)
print(srv.server_address[1], flush=True)
srv.serve_forever()
"#;

fn run(cmd: &mut Command) -> bool {
    cmd.stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// A private CA and a leaf for localhost signed by it, or `None` without openssl.
fn certificates(dir: &Path) -> Option<()> {
    let d = |f: &str| dir.join(f);
    let ext = d("leaf.ext");
    std::fs::write(
        &ext,
        "subjectAltName=DNS:localhost,IP:127.0.0.1\nbasicConstraints=CA:FALSE\n\
         keyUsage=digitalSignature,keyEncipherment\nextendedKeyUsage=serverAuth\n",
    )
    .ok()?;
    let ok = run(Command::new("openssl")
        .args([
            "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2",
        ])
        .args(["-subj", "/CN=seeker test CA", "-keyout"])
        .args([d("ca.key"), "-out".into(), d("ca.pem")]))
        && run(Command::new("openssl")
            .args([
                "req",
                "-newkey",
                "rsa:2048",
                "-nodes",
                "-subj",
                "/CN=localhost",
            ])
            .arg("-keyout")
            .args([d("leaf.key"), "-out".into(), d("leaf.csr")]))
        && run(Command::new("openssl")
            .args(["x509", "-req", "-days", "2", "-in"])
            .args([
                d("leaf.csr"),
                "-CA".into(),
                d("ca.pem"),
                "-CAkey".into(),
                d("ca.key"),
            ])
            .args(["-CAcreateserial", "-out"])
            .args([d("leaf.pem"), "-extfile".into(), ext]));
    ok.then_some(())
}

fn start_server(dir: &Path) -> Option<TlsServer> {
    let mut child = Command::new("python3")
        .args(["-c", SERVER])
        .args([dir.join("leaf.pem"), dir.join("leaf.key")])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .ok()?;
    let mut line = String::new();
    BufReader::new(child.stdout.take()?)
        .read_line(&mut line)
        .ok()?;
    // Killed on drop also when no port came.
    let mut server = TlsServer { child, port: 0 };
    server.port = line.trim().parse().ok()?;
    Some(server)
}

#[test]
fn https_answers_with_the_private_ca_and_refuses_an_untrusted_certificate() {
    let dir = TempDir(std::env::temp_dir().join(format!("seeker-tls-{}", std::process::id())));
    std::fs::create_dir_all(&dir.0).unwrap();
    if certificates(&dir.0).is_none() {
        eprintln!("skipped: the openssl command is unavailable");
        return;
    }
    let Some(server) = start_server(&dir.0) else {
        eprintln!("skipped: python3 with ssl is unavailable");
        return;
    };
    let base = OpenAiConfig {
        base_url: format!("https://localhost:{}/v1", server.port),
        model: "m".into(),
        api_key_env: String::new(),
        timeout_ms: 5_000,
        retries: 0,
        ..OpenAiConfig::default()
    };
    let q = candidate_query();
    let trusted = OpenAiConfig {
        ca_file: dir.0.join("ca.pem").display().to_string(),
        ..base.clone()
    };
    let result = check_tls(&trusted);
    if cfg!(feature = "tls") {
        result.unwrap();
    } else {
        assert!(result.unwrap_err().contains("--features tls"));
        return;
    }
    let mut b = OpenAiBackend::new(trusted);
    let a = answer_of(&run_one(&mut b, &q, &RunClock::Wall));
    assert_eq!((a.status, a.choice), (answer_status::OK, 1), "{a:?}");
    assert_eq!((a.prompt_tokens, a.completion_tokens), (5, 2));
    // Mozilla's roots do not include the test CA: the handshake fails, the call does not answer.
    let mut untrusted = OpenAiBackend::new(base.clone());
    let a = answer_of(&run_one(&mut untrusted, &q, &RunClock::Wall));
    assert_eq!(a.status, answer_status::BACKEND_ERROR, "{a:?}");
    // A CA file without certificates is refused at start.
    std::fs::write(dir.0.join("empty.pem"), "not a certificate\n").unwrap();
    let e = check_tls(&OpenAiConfig {
        ca_file: dir.0.join("empty.pem").display().to_string(),
        ..base
    })
    .unwrap_err();
    assert!(e.contains("no certificate"), "{e}");
}
