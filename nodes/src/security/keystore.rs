//! The SROS2 keystore layout (what `ros2 security create_keystore` and `create_enclave`
//! write), signed with the system OpenSSL through the `openssl` crate:
//!
//! ```text
//! DIR/public/ca.cert.pem            the keystore's CA (identity and permissions CA alike)
//! DIR/public/{identity,permissions}_ca.cert.pem -> ca.cert.pem
//! DIR/private/ca.key.pem            its key (and the two links)
//! DIR/enclaves/governance.{xml,p7s} the governance (policy::governance_xml), signed
//! DIR/enclaves/<path>/              per enclave: cert.pem and key.pem (EC P-256, subject
//!                                   CN=<path>), identity_ca.cert.pem,
//!                                   permissions_ca.cert.pem, governance.p7s,
//!                                   permissions.{xml,p7s}
//! ```
//!
//! Documents are signed as `openssl smime -sign -text` signs them (S/MIME
//! multipart/signed, SHA-256, the signer's certificate included), which is the form DDS
//! Security 1.1 (section 9.4.1.2) asks for and RustDDS reads.

use super::policy::{governance_xml, Grant};
use anyhow::{bail, Context as _, Result};
use openssl::asn1::{Asn1Integer, Asn1Time};
use openssl::bn::{BigNum, MsbOption};
use openssl::ec::{EcGroup, EcKey};
use openssl::hash::MessageDigest;
use openssl::nid::Nid;
use openssl::pkcs7::{Pkcs7, Pkcs7Flags};
use openssl::pkey::{PKey, Private};
use openssl::stack::Stack;
use openssl::x509::extension::{BasicConstraints, KeyUsage};
use openssl::x509::{X509Name, X509};
use std::path::{Path, PathBuf};

/// How long a CA created by [`create_keystore`] is valid.
pub const CA_DAYS: u32 = 3650;
/// How long an enclave's certificate and permissions are valid by default.
pub const ENCLAVE_DAYS: u32 = 365;

/// A validity window in Unix seconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Validity {
    /// From.
    pub not_before: i64,
    /// Until.
    pub not_after: i64,
}

impl Validity {
    /// From now, for `days`.
    pub fn days(days: u32) -> Validity {
        let now = chrono::Utc::now().timestamp();
        Validity { not_before: now, not_after: now + i64::from(days) * 86_400 }
    }

    fn iso(t: i64) -> String {
        chrono::DateTime::from_timestamp(t, 0).unwrap_or_default().format("%Y-%m-%dT%H:%M:%S").to_string()
    }
}

/// The keystore at `dir`: its CA certificate and key.
pub struct Keystore {
    dir: PathBuf,
    ca: X509,
    ca_key: PKey<Private>,
}

fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    std::fs::write(path, bytes).with_context(|| format!("writing {}", path.display()))
}

/// Writes a private key, readable by its owner only (mode 0600).
fn write_key(path: &Path, key: &PKey<Private>) -> Result<()> {
    use std::io::Write as _;
    use std::os::unix::fs::OpenOptionsExt as _;
    let pem = key.private_key_to_pem_pkcs8()?;
    std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(0o600)
        .open(path)
        .and_then(|mut f| f.write_all(&pem))
        .with_context(|| format!("writing {}", path.display()))
}

fn read(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).with_context(|| format!("reading {}", path.display()))
}

fn link(target: &str, at: &Path) -> Result<()> {
    std::os::unix::fs::symlink(target, at).with_context(|| format!("linking {} to {target}", at.display()))
}

/// A new EC P-256 key (prime256v1, the curve SROS2 uses).
fn new_key() -> Result<PKey<Private>> {
    let group = EcGroup::from_curve_name(Nid::X9_62_PRIME256V1)?;
    Ok(PKey::from_ec_key(EcKey::generate(&group)?)?)
}

/// A certificate for `key` with subject `CN=<common_name>`, signed by `issuer` (itself
/// when `None`: a CA).
fn certificate(
    common_name: &str,
    key: &PKey<Private>,
    issuer: Option<(&X509, &PKey<Private>)>,
    validity: Validity,
) -> Result<X509> {
    let mut name = X509Name::builder()?;
    name.append_entry_by_nid(Nid::COMMONNAME, common_name)?;
    let name = name.build();
    let mut b = X509::builder()?;
    b.set_version(2)?;
    let mut serial = BigNum::new()?;
    serial.rand(127, MsbOption::MAYBE_ZERO, false)?;
    b.set_serial_number(Asn1Integer::from_bn(&serial)?.as_ref())?;
    b.set_subject_name(&name)?;
    b.set_pubkey(key)?;
    b.set_not_before(Asn1Time::from_unix(validity.not_before)?.as_ref())?;
    b.set_not_after(Asn1Time::from_unix(validity.not_after)?.as_ref())?;
    match issuer {
        None => {
            b.set_issuer_name(&name)?;
            b.append_extension(BasicConstraints::new().critical().ca().build()?)?;
            b.append_extension(KeyUsage::new().critical().digital_signature().key_cert_sign().crl_sign().build()?)?;
            b.sign(key, MessageDigest::sha256())?;
        }
        Some((ca, ca_key)) => {
            b.set_issuer_name(ca.subject_name())?;
            b.append_extension(BasicConstraints::new().critical().build()?)?;
            b.append_extension(KeyUsage::new().critical().digital_signature().key_agreement().build()?)?;
            b.sign(ca_key, MessageDigest::sha256())?;
        }
    }
    Ok(b.build())
}

impl Keystore {
    /// Creates a keystore at `dir` (made if missing, and empty or absent): a new CA
    /// and the governance, signed.
    pub fn create(dir: &Path) -> Result<Keystore> {
        if dir.join("public/ca.cert.pem").exists() {
            bail!("{}: already a keystore (public/ca.cert.pem exists); not overwritten", dir.display());
        }
        for sub in ["public", "private", "enclaves"] {
            std::fs::create_dir_all(dir.join(sub)).with_context(|| format!("creating {}", dir.join(sub).display()))?;
        }
        use std::os::unix::fs::PermissionsExt as _;
        let private = dir.join("private");
        std::fs::set_permissions(&private, std::fs::Permissions::from_mode(0o700))
            .with_context(|| format!("making {} its owner's only", private.display()))?;
        let ca_key = new_key()?;
        let ca = certificate("wncs CA", &ca_key, None, Validity::days(CA_DAYS))?;
        write(&dir.join("public/ca.cert.pem"), &ca.to_pem()?)?;
        write_key(&dir.join("private/ca.key.pem"), &ca_key)?;
        for role in ["identity_ca", "permissions_ca"] {
            link("ca.cert.pem", &dir.join(format!("public/{role}.cert.pem")))?;
            link("ca.key.pem", &dir.join(format!("private/{role}.key.pem")))?;
        }
        let keystore = Keystore { dir: dir.to_path_buf(), ca, ca_key };
        let governance = governance_xml();
        write(&dir.join("enclaves/governance.xml"), governance.as_bytes())?;
        write(&dir.join("enclaves/governance.p7s"), &keystore.sign(governance.as_bytes())?)?;
        Ok(keystore)
    }

    /// The keystore at `dir`, as [`Keystore::create`] wrote it.
    pub fn open(dir: &Path) -> Result<Keystore> {
        let cert = dir.join("public/ca.cert.pem");
        let key = dir.join("private/ca.key.pem");
        let ca = X509::from_pem(&read(&cert)?).with_context(|| format!("{}: not a PEM certificate", cert.display()))?;
        let ca_key =
            PKey::private_key_from_pem(&read(&key)?).with_context(|| format!("{}: not a PEM key", key.display()))?;
        Ok(Keystore { dir: dir.to_path_buf(), ca, ca_key })
    }

    /// `document` signed by the CA as S/MIME (module docs).
    fn sign(&self, document: &[u8]) -> Result<Vec<u8>> {
        let flags = Pkcs7Flags::DETACHED | Pkcs7Flags::TEXT;
        let no_certs: Stack<X509> = Stack::new()?;
        let p7 = Pkcs7::sign(&self.ca, &self.ca_key, &no_certs, document, flags)?;
        Ok(p7.to_smime(document, flags)?)
    }

    /// The directory of enclave `path` (`/tank1` -> `DIR/enclaves/tank1`).
    pub fn enclave_dir(dir: &Path, path: &str) -> PathBuf {
        dir.join("enclaves").join(path.trim_start_matches('/'))
    }

    /// Writes the enclave of `grant`, valid for `validity`: a new key, its certificate,
    /// the CA's certificates, the governance and the signed permissions. An enclave
    /// already there is replaced.
    pub fn create_enclave(&self, grant: &Grant, validity: Validity) -> Result<PathBuf> {
        let at = Self::enclave_dir(&self.dir, &grant.enclave);
        std::fs::create_dir_all(&at).with_context(|| format!("creating {}", at.display()))?;
        let key = new_key()?;
        let cert = certificate(&grant.enclave, &key, Some((&self.ca, &self.ca_key)), validity)?;
        // An enclave made again: the old key goes, so the new one is created with its mode.
        let _ = std::fs::remove_file(at.join("key.pem"));
        write_key(&at.join("key.pem"), &key)?;
        write(&at.join("cert.pem"), &cert.to_pem()?)?;
        let ca = self.ca.to_pem()?;
        write(&at.join("identity_ca.cert.pem"), &ca)?;
        write(&at.join("permissions_ca.cert.pem"), &ca)?;
        write(&at.join("governance.p7s"), &read(&self.dir.join("enclaves/governance.p7s"))?)?;
        let permissions =
            grant.permissions_xml(&Validity::iso(validity.not_before), &Validity::iso(validity.not_after));
        write(&at.join("permissions.xml"), permissions.as_bytes())?;
        write(&at.join("permissions.p7s"), &self.sign(permissions.as_bytes())?)?;
        Ok(at)
    }
}
