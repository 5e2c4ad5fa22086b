//! Helpers the process tests share (each test crate uses some of them).
#![allow(dead_code)]

use std::path::{Path, PathBuf};

pub mod netns;

/// A port free now and not handed out before in this test process: the kernel may give
/// a just-closed ephemeral port to the next bind, and a job whose coordinator and replay
/// got the same port fails to start.
pub fn free_port() -> u16 {
    static GIVEN: std::sync::Mutex<std::collections::BTreeSet<u16>> = std::sync::Mutex::new(std::collections::BTreeSet::new());
    loop {
        let port = std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map(|a| a.port()).expect("free port");
        if GIVEN.lock().unwrap_or_else(std::sync::PoisonError::into_inner).insert(port) {
            return port;
        }
    }
}

/// A job's TLS files, as deploy/tls.md makes them: a certificate authority, and a
/// coordinator certificate it signed for `names` (DNS names or IP addresses).
pub struct TestPki {
    pub ca: PathBuf,
    pub cert: PathBuf,
    pub key: PathBuf,
}

pub fn test_pki(dir: &Path, names: &[&str]) -> TestPki {
    std::fs::create_dir_all(dir).expect("pki dir");
    let ca_key = rcgen::KeyPair::generate().expect("CA key");
    let mut ca_params = rcgen::CertificateParams::new(Vec::<String>::new()).expect("CA params");
    ca_params.is_ca = rcgen::IsCa::Ca(rcgen::BasicConstraints::Unconstrained);
    ca_params.distinguished_name.push(rcgen::DnType::CommonName, "Glidepath test CA");
    let ca_cert = ca_params.self_signed(&ca_key).expect("CA certificate");
    let issuer = rcgen::Issuer::new(ca_params, ca_key);
    let key = rcgen::KeyPair::generate().expect("key");
    let params = rcgen::CertificateParams::new(names.iter().map(|n| (*n).to_owned()).collect::<Vec<_>>()).expect("params");
    let cert = params.signed_by(&key, &issuer).expect("certificate");
    let pki = TestPki { ca: dir.join("ca.pem"), cert: dir.join("coordinator.pem"), key: dir.join("coordinator.key") };
    std::fs::write(&pki.ca, ca_cert.pem()).expect("write");
    std::fs::write(&pki.cert, cert.pem()).expect("write");
    std::fs::write(&pki.key, key.serialize_pem()).expect("write");
    pki
}
