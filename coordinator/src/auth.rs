//! Who may call a job's gRPC services.
//!
//! - The job token: every call to the coordinator's services (Coordinator, Checkpoints)
//!   carries `authorization: Bearer TOKEN` when the job has one. A job whose gRPC address
//!   is not a loopback address must have one (`RunConfig::validate`); it comes from the
//!   environment variable [`TOKEN_ENV`] or from `grpc.token_file`, and is never printed.
//! - The learner token: `coordinator up` makes a fresh one per run and hands it to its
//!   learner alone (environment variable [`LEARNER_TOKEN_ENV`]); only a call carrying it
//!   may publish a checkpoint, so an actor — which holds the job token — can fetch
//!   policies and send transitions but never publish one.
//! - Curricula change only inside the coordinator: no RPC sets them.
//! - TLS (rustls): with `[grpc.tls]` the coordinator serves its certificate, and every
//!   client — its learner and actors, actors on other hosts (`--tls-ca`), `coordinator
//!   status` — verifies it against the job's certificate authority ([`Tls`]), so the
//!   token and the policies cannot be read or altered on the way (deploy/tls.md).

use std::fmt;
use std::path::{Path, PathBuf};

use rand::Rng;
use tonic::metadata::MetadataMap;
use tonic::transport::{Certificate, ClientTlsConfig, Endpoint, Identity, ServerTlsConfig};
use tonic::{Request, Status};

/// Where actors and tools read the job token from (before `grpc.token_file`).
pub const TOKEN_ENV: &str = "GLIDEPATH_TOKEN";
/// Where `coordinator up` hands its learner the publishing token.
pub const LEARNER_TOKEN_ENV: &str = "GLIDEPATH_LEARNER_TOKEN";
const LEARNER_HEADER: &str = "x-glidepath-learner";

#[derive(Debug, thiserror::Error)]
pub enum AuthError {
    #[error("cannot read the token file {path}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("the token {origin} is empty")]
    Empty { origin: String },
    #[error("the token {origin} holds characters that cannot travel in a gRPC header (use printable ASCII)")]
    NotPrintable { origin: String },
    #[error("cannot read the TLS {what} {path}")]
    TlsFile { what: &'static str, path: PathBuf, source: std::io::Error },
    #[error("the TLS {what} {path} holds no PEM block (-----BEGIN …)")]
    NotPem { what: &'static str, path: PathBuf },
    #[error("{url} names no host to check the coordinator's certificate against: give the name it carries (--tls-server-name)")]
    NoServerName { url: String },
}

/// The TLS material of a job, from PEM files (deploy/tls.md says how to make them).
pub struct Tls;

fn read_pem(what: &'static str, path: &Path) -> Result<Vec<u8>, AuthError> {
    let bytes = std::fs::read(path).map_err(|source| AuthError::TlsFile { what, path: path.to_path_buf(), source })?;
    // rustls would refuse it later, less clearly, at the first connection.
    if !bytes.windows(11).any(|w| w == b"-----BEGIN ") {
        return Err(AuthError::NotPem { what, path: path.to_path_buf() });
    }
    Ok(bytes)
}

impl Tls {
    /// What the coordinator serves: its certificate (chain) and private key.
    pub fn server(cert_file: &Path, key_file: &Path) -> Result<ServerTlsConfig, AuthError> {
        let cert = read_pem("certificate", cert_file)?;
        let key = read_pem("private key", key_file)?;
        Ok(ServerTlsConfig::new().identity(Identity::from_pem(cert, key)))
    }

    /// What a client trusts: the certificate authority that signed the coordinator's
    /// certificate, and the name that certificate must carry.
    pub fn client(ca_file: &Path, server_name: &str) -> Result<ClientTlsConfig, AuthError> {
        let ca = read_pem("certificate authority", ca_file)?;
        Ok(ClientTlsConfig::new().ca_certificate(Certificate::from_pem(ca)).domain_name(server_name))
    }

    /// [`Tls::client`] for a coordinator URL: the name checked is `server_name` if given,
    /// else the URL's host.
    pub fn client_for(url: &str, ca_file: &Path, server_name: Option<&str>) -> Result<ClientTlsConfig, AuthError> {
        let host = url.parse::<tonic::transport::Uri>().ok().and_then(|u| u.host().map(|h| h.trim_matches(['[', ']']).to_owned()));
        let name = server_name.map(str::to_owned).or(host).ok_or_else(|| AuthError::NoServerName { url: url.to_owned() })?;
        Self::client(ca_file, &name)
    }
}

/// A shared secret. Its `Debug` and `Display` never show it.
#[derive(Clone, PartialEq, Eq)]
pub struct Secret(String);

impl fmt::Debug for Secret {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("Secret(redacted)")
    }
}

impl Secret {
    /// A token of 32 random bytes, hex.
    pub fn generate() -> Self {
        let bytes: [u8; 32] = rand::rng().random();
        Self(bytes.iter().map(|b| format!("{b:02x}")).collect())
    }

    fn parse(text: &str, origin: String) -> Result<Self, AuthError> {
        let token = text.trim();
        if token.is_empty() {
            return Err(AuthError::Empty { origin });
        }
        if !token.bytes().all(|b| b.is_ascii_graphic()) {
            return Err(AuthError::NotPrintable { origin });
        }
        Ok(Self(token.to_owned()))
    }

    /// The job token: [`TOKEN_ENV`] if set, else the file, else none.
    pub fn job_token(file: Option<&Path>) -> Result<Option<Self>, AuthError> {
        if let Ok(value) = std::env::var(TOKEN_ENV) {
            return Self::parse(&value, format!("in ${TOKEN_ENV}")).map(Some);
        }
        let Some(path) = file else { return Ok(None) };
        let text = std::fs::read_to_string(path).map_err(|source| AuthError::Read { path: path.to_path_buf(), source })?;
        Self::parse(&text, format!("in {}", path.display())).map(Some)
    }

    /// The learner's publishing token, if this process was given one.
    pub fn learner_token() -> Result<Option<Self>, AuthError> {
        match std::env::var(LEARNER_TOKEN_ENV) {
            Ok(value) => Self::parse(&value, format!("in ${LEARNER_TOKEN_ENV}")).map(Some),
            Err(_) => Ok(None),
        }
    }

    /// For handing to a child process's environment.
    pub fn expose(&self) -> &str {
        &self.0
    }

    /// Compared in time independent of where the first difference lies.
    fn matches(&self, presented: &[u8]) -> bool {
        let expected = self.0.as_bytes();
        expected.len() == presented.len() && expected.iter().zip(presented).fold(0u8, |acc, (a, b)| acc | (a ^ b)) == 0
    }
}

/// What a client presents on every call, and how it checks the coordinator (TLS).
#[derive(Clone, Debug, Default)]
pub struct Credentials {
    pub job: Option<Secret>,
    pub learner: Option<Secret>,
    pub tls: Option<ClientTlsConfig>,
}

impl Credentials {
    /// The job token from the environment or `token_file`, and the learner token if this
    /// process is a learner started by `coordinator up`.
    pub fn from_env(token_file: Option<&Path>) -> Result<Self, AuthError> {
        Ok(Self { job: Secret::job_token(token_file)?, learner: Secret::learner_token()?, tls: None })
    }

    pub fn with_tls(mut self, tls: Option<ClientTlsConfig>) -> Self {
        self.tls = tls;
        self
    }

    /// The endpoint for a coordinator URL (`https://…` with TLS), TLS applied.
    pub fn endpoint(&self, url: &str) -> Result<Endpoint, tonic::transport::Error> {
        let endpoint = Endpoint::from_shared(url.to_owned())?;
        match &self.tls {
            Some(tls) => endpoint.tls_config(tls.clone()),
            None => Ok(endpoint),
        }
    }
}

/// The flags of a client of a job's coordinator from any host (`coordinator status`,
/// `actor`).
#[derive(Clone, Debug, Default, clap::Args)]
pub struct ClientArgs {
    /// A file holding the job's token, for a coordinator reachable from other hosts
    /// (the environment variable GLIDEPATH_TOKEN takes precedence).
    #[arg(long)]
    pub token_file: Option<PathBuf>,
    /// The certificate authority (PEM) to verify a TLS coordinator (`https://…`) against.
    #[arg(long)]
    pub tls_ca: Option<PathBuf>,
    /// The name the coordinator's certificate carries (default: the URL's host).
    #[arg(long, requires = "tls_ca")]
    pub tls_server_name: Option<String>,
}

impl ClientArgs {
    /// What a client of the coordinator at `url` presents: the job token, and TLS where
    /// a certificate authority is given. Never the learner's token.
    pub fn credentials(&self, url: &str) -> Result<Credentials, AuthError> {
        let tls = self.tls_ca.as_deref().map(|ca| Tls::client_for(url, ca, self.tls_server_name.as_deref())).transpose()?;
        Ok(Credentials { job: Secret::job_token(self.token_file.as_deref())?, learner: None, tls })
    }
}

impl tonic::service::Interceptor for Credentials {
    fn call(&mut self, mut request: Request<()>) -> Result<Request<()>, Status> {
        let header = |value: &str| value.parse().map_err(|_| Status::internal("a token does not fit in a gRPC header"));
        if let Some(t) = &self.job {
            request.metadata_mut().insert("authorization", header(&format!("Bearer {}", t.0))?);
        }
        if let Some(t) = &self.learner {
            request.metadata_mut().insert(LEARNER_HEADER, header(&t.0)?);
        }
        Ok(request)
    }
}

/// The server's check of the job token on every call (open when the job has none).
#[derive(Clone, Debug, Default)]
pub struct Gate {
    job: Option<Secret>,
}

impl Gate {
    pub fn new(job: Option<Secret>) -> Self {
        Self { job }
    }
}

impl tonic::service::Interceptor for Gate {
    fn call(&mut self, request: Request<()>) -> Result<Request<()>, Status> {
        let Some(expected) = &self.job else { return Ok(request) };
        let presented = request.metadata().get("authorization").and_then(|v| v.as_bytes().strip_prefix(b"Bearer "));
        match presented {
            Some(p) if expected.matches(p) => Ok(request),
            Some(_) => Err(Status::unauthenticated("the job token presented is wrong")),
            None => Err(Status::unauthenticated(format!("this job needs its token: set ${TOKEN_ENV} or pass --token-file"))),
        }
    }
}

/// Whether a call carries the learner's publishing token.
pub fn is_learner(metadata: &MetadataMap, expected: &Secret) -> bool {
    metadata.get(LEARNER_HEADER).is_some_and(|v| expected.matches(v.as_bytes()))
}

/// Whether an address only this host can reach (`127.0.0.0/8`, `::1`).
pub fn is_loopback(addr: &std::net::SocketAddr) -> bool {
    addr.ip().is_loopback()
}

#[cfg(test)]
mod tests {
    use super::*;
    use tonic::service::Interceptor;

    #[test]
    fn the_gate_lets_through_only_the_job_token_and_secrets_never_print() {
        let token = Secret::parse(" s3cret-token\n", "test".into()).expect("token");
        assert_eq!(format!("{token:?} {:?}", Credentials { job: Some(token.clone()), ..Default::default() }).matches("s3cret").count(), 0);
        let mut gate = Gate::new(Some(token.clone()));
        let signed = Credentials { job: Some(token.clone()), ..Default::default() }.call(Request::new(())).expect("signed");
        assert!(gate.call(signed).is_ok());
        let wrong = Credentials { job: Some(Secret::generate()), ..Default::default() }.call(Request::new(())).expect("signed");
        assert_eq!(gate.call(wrong).map_err(|s| s.code()).err(), Some(tonic::Code::Unauthenticated));
        let bare = gate.call(Request::new(())).expect_err("no token");
        assert!(bare.code() == tonic::Code::Unauthenticated && bare.message().contains(TOKEN_ENV), "{bare:?}");
        assert!(Gate::new(None).call(Request::new(())).is_ok(), "a job without a token is open (loopback only)");
        // The learner header is a second secret.
        let learner = Secret::generate();
        let call = Credentials { learner: Some(learner.clone()), ..Default::default() }.call(Request::new(())).expect("signed");
        assert!(is_learner(call.metadata(), &learner) && !is_learner(call.metadata(), &token));
        assert!(!is_learner(Request::new(()).metadata(), &learner));
        assert!(matches!(Secret::parse("  \n", "in f".into()), Err(AuthError::Empty { .. })));
        assert!(matches!(Secret::parse("a\u{7f}b", "in f".into()), Err(AuthError::NotPrintable { .. })));
    }
}
