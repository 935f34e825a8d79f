//! The checks of an enclave's credentials before its participant is built, each failure
//! naming the file: RustDDS 0.15.1 verifies the identity certificate against the identity
//! CA and the documents' signatures, but not a certificate's validity dates, and its
//! messages do not name files.

use openssl::asn1::Asn1Time;
use openssl::pkcs7::{Pkcs7, Pkcs7Flags};
use openssl::pkey::PKey;
use openssl::stack::Stack;
use openssl::x509::store::X509StoreBuilder;
use openssl::x509::X509;
use std::path::Path;
use wncs::params::InputError;

fn bad(file: &Path, message: impl std::fmt::Display) -> InputError {
    InputError::new(file, "(file)", message)
}

fn read(file: &Path) -> Result<Vec<u8>, InputError> {
    std::fs::read(file).map_err(|e| bad(file, format!("cannot read it: {e}")))
}

fn certificate(file: &Path) -> Result<X509, InputError> {
    X509::from_pem(&read(file)?).map_err(|e| bad(file, format!("not a PEM certificate: {e}")))
}

fn subject(cert: &X509) -> String {
    let entry = |e: &openssl::x509::X509NameEntryRef| {
        let key = e.object().nid().short_name().unwrap_or("?");
        format!("{key}={}", e.data().to_string().unwrap_or_default())
    };
    cert.subject_name().entries().map(entry).collect::<Vec<_>>().join(",")
}

/// Checks the enclave at `dir`: `cert.pem` is signed by `identity_ca.cert.pem`'s CA and
/// valid now, `key.pem` is its key, and `governance.p7s` and `permissions.p7s` are signed
/// by `permissions_ca.cert.pem`'s CA.
///
/// # Errors
/// The first check that fails, naming its file.
pub fn enclave(dir: &Path) -> Result<(), InputError> {
    let cert_file = dir.join("cert.pem");
    let cert = certificate(&cert_file)?;
    let identity_ca = certificate(&dir.join("identity_ca.cert.pem"))?;
    let ca_key = identity_ca.public_key().map_err(|e| bad(&dir.join("identity_ca.cert.pem"), e))?;
    if !cert.verify(&ca_key).unwrap_or(false) {
        return Err(bad(
            &cert_file,
            format!(
                "the certificate of {} is not signed by the identity CA {} (identity_ca.cert.pem): it is from another CA",
                subject(&cert),
                subject(&identity_ca)
            ),
        ));
    }
    let now = Asn1Time::days_from_now(0).map_err(|e| bad(&cert_file, e))?;
    if cert.not_after() < now {
        return Err(bad(&cert_file, format!("the certificate of {} expired on {}", subject(&cert), cert.not_after())));
    }
    if cert.not_before() > now {
        return Err(bad(
            &cert_file,
            format!("the certificate of {} is not valid before {}", subject(&cert), cert.not_before()),
        ));
    }
    let key_file = dir.join("key.pem");
    let key =
        PKey::private_key_from_pem(&read(&key_file)?).map_err(|e| bad(&key_file, format!("not a PEM key: {e}")))?;
    if !cert.public_key().is_ok_and(|p| p.public_eq(&key)) {
        return Err(bad(&key_file, "not the key of cert.pem"));
    }
    let permissions_ca = certificate(&dir.join("permissions_ca.cert.pem"))?;
    for document in ["governance.p7s", "permissions.p7s"] {
        signed_by(&dir.join(document), &permissions_ca)?;
    }
    Ok(())
}

/// Checks that the S/MIME document at `file` is signed by `ca`.
fn signed_by(file: &Path, ca: &X509) -> Result<(), InputError> {
    let (p7, content) =
        Pkcs7::from_smime(&read(file)?).map_err(|e| bad(file, format!("not an S/MIME document: {e}")))?;
    let no_certs: Stack<X509> = Stack::new().map_err(|e| bad(file, e))?;
    let store = X509StoreBuilder::new().map_err(|e| bad(file, e))?.build();
    // The signature with the signer's certificate included in the document (NOVERIFY: no
    // chain to check, the signer must be the CA itself, compared below).
    p7.verify(&no_certs, &store, content.as_deref(), None, Pkcs7Flags::NOVERIFY)
        .map_err(|e| bad(file, format!("its signature does not verify: {e}")))?;
    let signers = p7.signers(&no_certs, Pkcs7Flags::empty()).map_err(|e| bad(file, e))?;
    let ca_der = ca.to_der().map_err(|e| bad(file, e))?;
    if !signers.iter().any(|s| s.to_der().is_ok_and(|d| d == ca_der)) {
        return Err(bad(file, format!("not signed by the permissions CA {} (permissions_ca.cert.pem)", subject(ca))));
    }
    Ok(())
}
