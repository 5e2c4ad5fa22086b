//! The checkpoint service (gRPC `glidepath.v1.Checkpoints`) and its client.
//!
//! - `Latest`: the newest version's info (version, SHA-256 of its bundle, size, step).
//! - `Fetch`: a version's bundle in 64 KiB chunks, the first carrying its info; gRPC's
//!   default 4 MiB message limit never applies, whatever the policy's size.
//! - `Watch`: a stream that announces every version published after the one given, so
//!   actors switch as soon as a policy exists instead of polling.
//!
//! The client refuses a bundle whose size or SHA-256 differs from the announced info,
//! then `Policy::from_bundle` checks the weights hash and shapes: a corrupted transfer
//! never replaces the policy an actor has.

use std::pin::Pin;
use std::time::Duration;
use std::sync::{Arc, Mutex, PoisonError};

use glidepath_learner::Policy;
use glidepath_learner::checkpoint::{CheckpointError, content_hash};
use glidepath_proto::v1::checkpoints_client::CheckpointsClient;
use glidepath_proto::v1::checkpoints_server::{Checkpoints, CheckpointsServer};
use glidepath_proto::v1::{CheckpointChunk, CheckpointInfo, FetchRequest, LatestRequest, WatchRequest};
use tokio::sync::watch;
use tokio_stream::Stream;
use tokio_stream::StreamExt;
use tokio_stream::wrappers::WatchStream;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::Channel;
use tonic::{Request, Response, Status};

use crate::auth::{Credentials, Secret, is_learner};
use crate::store::{CheckpointStore, StoreError};

pub const CHUNK_BYTES: usize = 64 << 10;

/// The store behind the service, and the announcements of new versions. Cloned handles
/// share both; the learner's side publishes through [`CheckpointHub::publish`].
/// Adds what the job knows to a policy's metadata before it is stored (the curriculum).
pub type Stamp = Arc<dyn Fn(&mut Policy) + Send + Sync>;

#[derive(Clone)]
pub struct CheckpointHub {
    store: Arc<Mutex<CheckpointStore>>,
    announce: watch::Sender<Option<CheckpointInfo>>,
    stamp: Option<Stamp>,
    /// Why the last upload could not be stored (a full disk, an unwritable directory);
    /// cleared by the next stored one.
    failure: Arc<Mutex<Option<String>>>,
    /// Only a call carrying this token may publish (none: any caller may — tests that
    /// serve a hub without `coordinator up`).
    publisher: Option<Secret>,
}

impl CheckpointHub {
    pub fn new(store: CheckpointStore) -> Self {
        let latest = store.latest().cloned();
        Self { store: Arc::new(Mutex::new(store)), announce: watch::channel(latest).0, stamp: None, failure: Arc::new(Mutex::new(None)), publisher: None }
    }

    /// Stamp every uploaded policy before storing it.
    pub fn with_stamp(mut self, stamp: Stamp) -> Self {
        self.stamp = Some(stamp);
        self
    }

    /// Store `policy` and announce it to every watcher.
    pub fn publish(&self, policy: &Policy) -> Result<CheckpointInfo, StoreError> {
        let stored = self.store.lock().unwrap_or_else(PoisonError::into_inner).publish(policy);
        // A repeated version is the uploader's mistake, not the store's.
        let failure = match &stored {
            Ok(_) | Err(StoreError::VersionNotIncreasing { .. }) => None,
            Err(e) => Some(error_chain(e)),
        };
        *self.failure.lock().unwrap_or_else(PoisonError::into_inner) = failure;
        let info = stored?;
        self.announce.send_replace(Some(info.clone()));
        Ok(info)
    }

    /// Why the last upload could not be written to the store, if it could not.
    pub fn store_failure(&self) -> Option<String> {
        self.failure.lock().unwrap_or_else(PoisonError::into_inner).clone()
    }

    pub fn latest(&self) -> Option<CheckpointInfo> {
        self.announce.borrow().clone()
    }

    /// Score a stored version (see `CheckpointStore::record_score`); a version already
    /// pruned is not an error — there is nothing left to keep.
    pub fn record_score(&self, version: u64, score: f64) -> Result<(), StoreError> {
        match self.store.lock().unwrap_or_else(PoisonError::into_inner).record_score(version, score) {
            Err(StoreError::NotFound(_)) => Ok(()),
            other => other,
        }
    }

    /// Hold the latest stored version for an evaluation (see
    /// `CheckpointStore::hold_latest`): its version and directory.
    pub fn hold_latest(&self) -> Option<(u64, std::path::PathBuf)> {
        self.store.lock().unwrap_or_else(PoisonError::into_inner).hold_latest()
    }

    /// Let a held version go unscored (its evaluation failed).
    pub fn release(&self, version: u64) -> Result<(), StoreError> {
        self.store.lock().unwrap_or_else(PoisonError::into_inner).release(version)
    }

    /// The stored version with the best score, if any is scored.
    pub fn best(&self) -> Option<u64> {
        self.store.lock().unwrap_or_else(PoisonError::into_inner).best()
    }

    fn bundle(&self, version: u64) -> Result<(CheckpointInfo, Vec<u8>), StoreError> {
        self.store.lock().unwrap_or_else(PoisonError::into_inner).bundle(version)
    }

    /// Accept uploads only from a caller holding `token` (the learner's).
    pub fn with_publisher(mut self, token: Secret) -> Self {
        self.publisher = Some(token);
        self
    }

    /// The gRPC service over this hub, for a `tonic` server.
    pub fn service(&self) -> CheckpointsServer<CheckpointService> {
        CheckpointsServer::new(CheckpointService { hub: self.clone() })
    }
}

pub struct CheckpointService {
    hub: CheckpointHub,
}

type Streamed<T> = Pin<Box<dyn Stream<Item = Result<T, Status>> + Send>>;

/// Largest checkpoint a learner may upload: far above any policy Glidepath trains, low
/// enough that a bad client cannot exhaust memory.
pub const MAX_UPLOAD_BYTES: u64 = 1 << 30;

/// Assemble an upload, checking offsets, size and SHA-256 as the client's fetch does.
async fn receive_upload(mut stream: tonic::Streaming<CheckpointChunk>) -> Result<Vec<u8>, Status> {
    let mut info: Option<CheckpointInfo> = None;
    let mut bytes = Vec::new();
    while let Some(chunk) = stream.message().await? {
        if chunk.offset != bytes.len() as u64 {
            return Err(Status::invalid_argument(format!("chunk at offset {} arrived where {} was due", chunk.offset, bytes.len())));
        }
        if info.is_none() {
            info = chunk.info;
        }
        let Some(i) = &info else { return Err(Status::invalid_argument("the first chunk carries no info")) };
        if i.size_bytes > MAX_UPLOAD_BYTES || bytes.len() as u64 + chunk.data.len() as u64 > i.size_bytes {
            return Err(Status::invalid_argument(format!("upload exceeds its announced size {} (limit {MAX_UPLOAD_BYTES})", i.size_bytes)));
        }
        bytes.extend_from_slice(&chunk.data);
    }
    let info = info.ok_or_else(|| Status::invalid_argument("empty upload"))?;
    if bytes.len() as u64 != info.size_bytes {
        return Err(Status::invalid_argument(format!("received {} bytes, the announced size is {}", bytes.len(), info.size_bytes)));
    }
    let found = content_hash(&bytes);
    if found != info.sha256 {
        return Err(Status::invalid_argument(format!("SHA-256 {found} differs from the announced {}", info.sha256)));
    }
    Ok(bytes)
}

#[tonic::async_trait]
impl Checkpoints for CheckpointService {
    async fn publish(&self, request: Request<tonic::Streaming<CheckpointChunk>>) -> Result<Response<CheckpointInfo>, Status> {
        if let Some(token) = &self.hub.publisher {
            if !is_learner(request.metadata(), token) {
                return Err(Status::permission_denied("only the job's learner publishes checkpoints"));
            }
        }
        let bytes = receive_upload(request.into_inner()).await?;
        let mut policy = Policy::from_bundle(&bytes).map_err(|e| Status::invalid_argument(format!("the uploaded checkpoint does not load: {e}")))?;
        if let Some(stamp) = &self.hub.stamp {
            stamp(&mut policy);
        }
        let hub = self.hub.clone();
        let info = tokio::task::spawn_blocking(move || hub.publish(&policy))
            .await
            .map_err(|e| Status::internal(format!("storing the checkpoint: {e}")))?
            .map_err(|e| match e {
                StoreError::VersionNotIncreasing { .. } => Status::failed_precondition(e.to_string()),
                other => Status::internal(format!("storing the checkpoint failed: {}", error_chain(&other))),
            })?;
        Ok(Response::new(info))
    }

    async fn latest(&self, _: Request<LatestRequest>) -> Result<Response<CheckpointInfo>, Status> {
        self.hub.latest().map(Response::new).ok_or_else(|| Status::not_found("no checkpoint has been published yet"))
    }

    type FetchStream = Streamed<CheckpointChunk>;

    async fn fetch(&self, request: Request<FetchRequest>) -> Result<Response<Self::FetchStream>, Status> {
        let version = request.into_inner().version;
        let hub = self.hub.clone();
        let (info, bytes) = tokio::task::spawn_blocking(move || hub.bundle(version))
            .await
            .map_err(|e| Status::internal(format!("reading checkpoint {version}: {e}")))?
            .map_err(|e| match e {
                StoreError::NotFound(_) => Status::not_found(e.to_string()),
                other => Status::internal(other.to_string()),
            })?;
        let chunks: Vec<Result<CheckpointChunk, Status>> = bytes
            .chunks(CHUNK_BYTES)
            .enumerate()
            .map(|(i, data)| Ok(CheckpointChunk { info: (i == 0).then(|| info.clone()), offset: (i * CHUNK_BYTES) as u64, data: data.to_vec() }))
            .collect();
        Ok(Response::new(Box::pin(tokio_stream::iter(chunks))))
    }

    type WatchStream = Streamed<CheckpointInfo>;

    async fn watch(&self, request: Request<WatchRequest>) -> Result<Response<Self::WatchStream>, Status> {
        let after = request.into_inner().after_version;
        let stream = WatchStream::new(self.hub.announce.subscribe()).filter_map(move |info| info.filter(|i| i.version > after).map(Ok));
        Ok(Response::new(Box::pin(stream)))
    }
}

/// How long in-flight calls get to finish once shutdown begins.
pub const SHUTDOWN_GRACE: Duration = Duration::from_secs(2);

/// A bound listener's connections with TCP_NODELAY, as `Server::serve` sets it (tonic
/// ignores its own setting for an incoming stream): small replies would otherwise wait
/// out the peer's delayed acknowledgement, about 40 ms each.
pub fn no_delay(listener: tokio::net::TcpListener) -> tonic::transport::server::TcpIncoming {
    tonic::transport::server::TcpIncoming::from(listener).with_nodelay(Some(true))
}

/// Serve the checkpoint service on a bound listener (over TLS where given) until
/// `shutdown` resolves. Watch streams never end on their own, so after
/// [`SHUTDOWN_GRACE`] the remaining connections are closed rather than waited for.
pub async fn serve(hub: CheckpointHub, gate: crate::auth::Gate, tls: Option<tonic::transport::ServerTlsConfig>, listener: tokio::net::TcpListener, shutdown: impl std::future::Future<Output = ()> + Send) -> Result<(), tonic::transport::Error> {
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let mut builder = tonic::transport::Server::builder();
    if let Some(tls) = tls {
        builder = builder.tls_config(tls)?;
    }
    let server = builder.add_service(InterceptedService::new(hub.service(), gate)).serve_with_incoming_shutdown(no_delay(listener), async {
        let _ = stopped.await;
    });
    tokio::pin!(server);
    tokio::select! {
        result = &mut server => return result,
        () = shutdown => {}
    }
    let _ = stop.send(());
    tokio::time::timeout(SHUTDOWN_GRACE, server).await.unwrap_or(Ok(()))
}

#[derive(Debug, thiserror::Error)]
pub enum FetchError {
    #[error("cannot reach the checkpoint service at {endpoint}")]
    Connect { endpoint: String, source: tonic::transport::Error },
    #[error("checkpoint service: {0}")]
    Rpc(#[from] Status),
    #[error("checkpoint {version}: the stream ended without its info")]
    NoInfo { version: u64 },
    #[error("checkpoint {version}: chunk at offset {offset} arrived where {expected} was due")]
    OutOfOrder { version: u64, offset: u64, expected: u64 },
    #[error("checkpoint {version}: received {got} bytes, the announced size is {expected}")]
    Size { version: u64, expected: u64, got: u64 },
    #[error("checkpoint {version}: SHA-256 {found} differs from the announced {expected}; the current policy is kept")]
    Hash { version: u64, expected: String, found: String },
    #[error("checkpoint {version} does not load")]
    Checkpoint { version: u64, source: CheckpointError },
}

/// What actors (and `coordinator eval`) use to pull policies.
#[derive(Clone)]
pub struct CheckpointClient {
    inner: CheckpointsClient<InterceptedService<Channel, Credentials>>,
}

impl CheckpointClient {
    /// Connect to `endpoint` (e.g. `http://127.0.0.1:50051`), presenting `credentials`
    /// on every call; keep the client, the first call pays the connection.
    pub async fn connect(endpoint: &str, credentials: Credentials) -> Result<Self, FetchError> {
        let connect = |source| FetchError::Connect { endpoint: endpoint.to_owned(), source };
        let channel = credentials.endpoint(endpoint).map_err(connect)?.connect().await.map_err(connect)?;
        Ok(Self { inner: CheckpointsClient::with_interceptor(channel, credentials) })
    }

    pub async fn latest(&mut self) -> Result<Option<CheckpointInfo>, FetchError> {
        match self.inner.latest(LatestRequest {}).await {
            Ok(r) => Ok(Some(r.into_inner())),
            Err(s) if s.code() == tonic::Code::NotFound => Ok(None),
            Err(s) => Err(s.into()),
        }
    }

    /// A version's bundle, verified against its announced size and SHA-256.
    pub async fn fetch_bundle(&mut self, version: u64) -> Result<(CheckpointInfo, Vec<u8>), FetchError> {
        let mut stream = self.inner.fetch(FetchRequest { version }).await?.into_inner();
        let mut info: Option<CheckpointInfo> = None;
        let mut bytes = Vec::new();
        while let Some(chunk) = stream.message().await? {
            if chunk.offset != bytes.len() as u64 {
                return Err(FetchError::OutOfOrder { version, offset: chunk.offset, expected: bytes.len() as u64 });
            }
            if info.is_none() {
                info = chunk.info;
                if let Some(i) = &info {
                    bytes.reserve(i.size_bytes.min(1 << 30) as usize);
                }
            }
            bytes.extend_from_slice(&chunk.data);
            if let Some(i) = &info {
                if bytes.len() as u64 > i.size_bytes {
                    return Err(FetchError::Size { version, expected: i.size_bytes, got: bytes.len() as u64 });
                }
            }
        }
        let info = info.ok_or(FetchError::NoInfo { version })?;
        if bytes.len() as u64 != info.size_bytes {
            return Err(FetchError::Size { version, expected: info.size_bytes, got: bytes.len() as u64 });
        }
        let found = content_hash(&bytes);
        if found != info.sha256 {
            return Err(FetchError::Hash { version, expected: info.sha256, found });
        }
        Ok((info, bytes))
    }

    /// Upload `policy` as a new version (the learner's side of `Publish`).
    pub async fn publish(&mut self, policy: &Policy) -> Result<CheckpointInfo, FetchError> {
        let version = policy.meta.policy_version;
        let bytes = policy.to_bundle().map_err(|source| FetchError::Checkpoint { version, source })?;
        let info = CheckpointInfo { version, sha256: content_hash(&bytes), size_bytes: bytes.len() as u64, train_step: policy.meta.training_step };
        let chunks: Vec<CheckpointChunk> = bytes
            .chunks(CHUNK_BYTES)
            .enumerate()
            .map(|(i, data)| CheckpointChunk { info: (i == 0).then(|| info.clone()), offset: (i * CHUNK_BYTES) as u64, data: data.to_vec() })
            .collect();
        Ok(self.inner.publish(tokio_stream::iter(chunks)).await?.into_inner())
    }

    /// A version as a loaded policy (bundle verified, then the weights hash and shapes).
    pub async fn fetch(&mut self, version: u64) -> Result<Policy, FetchError> {
        let (_, bytes) = self.fetch_bundle(version).await?;
        Policy::from_bundle(&bytes).map_err(|source| FetchError::Checkpoint { version, source })
    }

    /// Announcements of versions published after `after_version`, starting with the
    /// latest one if it is newer. The call itself may not resolve before the server has
    /// something to announce: run it in the task that waits for policies.
    pub async fn watch(&mut self, after_version: u64) -> Result<tonic::Streaming<CheckpointInfo>, FetchError> {
        Ok(self.inner.watch(WatchRequest { after_version }).await?.into_inner())
    }
}

/// An error with its causes, for a gRPC status message (which carries text only): the
/// learner then reports why — "No space left on device" — not only that storing failed.
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        text += &format!(": {c}");
        cause = c.source();
    }
    text
}

