//! DDS Security for the suite's participants (issue 22; DESIGN.md section 4, "Security"):
//! RustDDS's builtin plugins (PKI-DH authentication, access control from signed governance
//! and permissions documents, AES-GCM-GMAC cryptography), configured the way ROS 2
//! configures them.
//!
//! A process is secured when its launch file has `security: {keystore: DIR}` (with an
//! optional `strategy: Enforce | Permissive`, default Enforce), or else when
//! `ROS_SECURITY_ENABLE=true`, with `ROS_SECURITY_KEYSTORE` naming the keystore and
//! `ROS_SECURITY_STRATEGY` the strategy (ROS 2's default, Permissive, when unset). Its
//! enclave is `ROS_SECURITY_ENCLAVE_OVERRIDE` if set, else its own: `/<node>` for a node
//! on its own participant, [`COMPOSED`] for a composed suite,
//! [`RECORDER`] for the recorder, [`OPERATOR`] for the player. Under
//! Enforce a missing or invalid credential stops the process (exit 2, the file named);
//! under Permissive a missing enclave runs the process without security, with a warning,
//! as rcl does.
//!
//! The keystore and its enclaves are written by `wncs security create-keystore DIR` and
//! `create-enclaves DIR --launch FILE` ([`keystore`], [`policy`]); docs/security.md is the
//! user's guide.

use serde::Deserialize;
use std::path::{Path, PathBuf};
use wncs::params::InputError;

#[cfg(feature = "security")]
pub mod check;
#[cfg(feature = "security")]
pub mod keystore;
#[cfg(feature = "security")]
pub mod policy;

/// The enclave of the operator's tools (the player by default): injection commands and
/// every service.
pub const OPERATOR: &str = "/operator";
/// The enclave of the recorder: reads everything.
pub const RECORDER: &str = "/recorder";
/// The enclave of a composed suite (every node on one participant).
pub const COMPOSED: &str = "/composed";

/// The enclave of the node called `name` on its own participant.
pub fn node_enclave(name: &str) -> String {
    format!("/{name}")
}

/// What a process does when its enclave's files are missing (`ROS_SECURITY_STRATEGY`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
pub enum Strategy {
    /// Stop (exit 2, naming the file).
    #[default]
    Enforce,
    /// Run without security, with a warning.
    Permissive,
}

/// `security:` of a launch file.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaunchSecurity {
    /// The keystore (relative to the launch file's directory).
    pub keystore: PathBuf,
    /// Enforce (default) or Permissive.
    #[serde(default)]
    pub strategy: Strategy,
}

/// The security of a process, resolved from its launch file and environment.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Security {
    /// The keystore.
    pub keystore: PathBuf,
    /// Enforce or Permissive.
    pub strategy: Strategy,
    /// `ROS_SECURITY_ENCLAVE_OVERRIDE`: the enclave of every participant of the process.
    pub enclave_override: Option<String>,
}

fn env(name: &str) -> Option<String> {
    std::env::var(name).ok().map(|v| v.trim().to_string()).filter(|v| !v.is_empty())
}

fn env_error(name: &str, message: impl std::fmt::Display) -> InputError {
    InputError::new(Path::new("(environment)"), name, message)
}

impl Security {
    /// The security of a process whose launch file says `launch` (module docs), or `None`
    /// when it runs without.
    ///
    /// # Errors
    /// A `ROS_SECURITY_ENABLE` other than `true`/`false`, a `ROS_SECURITY_STRATEGY` other
    /// than `Enforce`/`Permissive`, an enabled security without a keystore.
    pub fn resolve(launch: Option<&LaunchSecurity>) -> Result<Option<Security>, InputError> {
        let enclave_override = env("ROS_SECURITY_ENCLAVE_OVERRIDE");
        if let Some(o) = &enclave_override {
            if !o.starts_with('/') {
                return Err(env_error(
                    "ROS_SECURITY_ENCLAVE_OVERRIDE",
                    format!("`{o}` is not an enclave path (/name)"),
                ));
            }
        }
        let enabled = match env("ROS_SECURITY_ENABLE").as_deref() {
            None | Some("false") => false,
            Some("true") => true,
            Some(v) => return Err(env_error("ROS_SECURITY_ENABLE", format!("`{v}` is not true or false"))),
        };
        if let Some(l) = launch {
            return Ok(Some(Security { keystore: l.keystore.clone(), strategy: l.strategy, enclave_override }));
        }
        if !enabled {
            return Ok(None);
        }
        let strategy = match env("ROS_SECURITY_STRATEGY").as_deref() {
            None | Some("Permissive") => Strategy::Permissive,
            Some("Enforce") => Strategy::Enforce,
            Some(v) => return Err(env_error("ROS_SECURITY_STRATEGY", format!("`{v}` is not Enforce or Permissive"))),
        };
        let keystore = env("ROS_SECURITY_KEYSTORE")
            .ok_or_else(|| env_error("ROS_SECURITY_KEYSTORE", "not set, and ROS_SECURITY_ENABLE is true"))?;
        Ok(Some(Security { keystore: keystore.into(), strategy, enclave_override }))
    }

    /// The enclave of a participant whose own is `default`.
    pub fn enclave<'a>(&'a self, default: &'a str) -> &'a str {
        self.enclave_override.as_deref().unwrap_or(default)
    }

    /// The directory of `enclave` in the keystore (`/tank1` -> `KEYSTORE/enclaves/tank1`).
    pub fn enclave_dir(&self, enclave: &str) -> PathBuf {
        self.keystore.join("enclaves").join(enclave.trim_start_matches('/'))
    }
}

/// Whether a secured suite also publishes the suite topic `name` on an unsecured
/// participant: the monitoring topics its nodes write (`/diagnostics`, `/supervisor/alarm`,
/// `/fe/*/estimate`). The governance leaves them readable by unauthenticated participants,
/// but RustDDS 0.15.1 never matches an unauthenticated reader: it looks the topic's
/// security attributes up under the remote participant's permissions, which an
/// unauthenticated participant has none of ("Could not find a PermissionsHandle"), and
/// denies. The copies reach plain tools such as rclpy; the suite's own readers take only
/// the secured writers (an unauthenticated writer of a write-protected topic is denied).
pub fn mirrored(name: &str) -> bool {
    use crate::suite::topic;
    name == topic::DIAGNOSTICS || name == topic::ALARM || (name.starts_with("/fe/") && name.ends_with("/estimate"))
}

/// The files of an enclave, as RustDDS's `with_ros_default_names` reads them.
pub const ENCLAVE_FILES: [&str; 6] =
    ["cert.pem", "key.pem", "identity_ca.cert.pem", "permissions_ca.cert.pem", "governance.p7s", "permissions.p7s"];

/// `builder` with the builtin security plugins on the credentials of enclave `enclave` of
/// `security` (checked by [`check::enclave`] first), or unchanged under Permissive when
/// the enclave is incomplete.
///
/// # Errors
/// Under Enforce, a missing file; any invalid credential ([`check::enclave`]); security
/// asked of a build without the `security` feature.
pub fn configure(
    builder: ros2_client::dds::rustdds::DomainParticipantBuilder,
    security: &Security,
    enclave: &str,
) -> anyhow::Result<ros2_client::dds::rustdds::DomainParticipantBuilder> {
    let dir = security.enclave_dir(enclave);
    let missing: Vec<PathBuf> = ENCLAVE_FILES.iter().map(|f| dir.join(f)).filter(|f| !f.is_file()).collect();
    if let Some(first) = missing.first() {
        let message =
            format!("enclave {enclave} has no {} (create it with `wncs security create-enclaves`)", first.display());
        if security.strategy == Strategy::Permissive {
            eprintln!("[security] warning: {message}; running without security (ROS_SECURITY_STRATEGY=Permissive)");
            return Ok(builder);
        }
        return Err(InputError::new(first, "(file)", message).into());
    }
    #[cfg(feature = "security")]
    {
        check::enclave(&dir)?;
        eprintln!("[security] enclave {enclave} of {} ({:?})", security.keystore.display(), security.strategy);
        let files = ros2_client::dds::rustdds::DomainParticipantSecurityConfigFiles::with_ros_default_names(
            &dir,
            String::new(),
        );
        Ok(builder.builtin_security(files))
    }
    #[cfg(not(feature = "security"))]
    {
        let _ = builder;
        Err(InputError::new(&dir, "(security)", "this wncs-node was built without the `security` feature").into())
    }
}
