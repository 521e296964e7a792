//! The Zenoh key expressions of the bridged services.

use myoflow_schema::{SCHEMA_VERSION, Service};

/// The key a bridge publishes `service` of pipeline `namespace` on:
/// `myoflow/<namespace>/<service>/v<schema version>`.
pub fn key(namespace: &str, service: Service) -> String {
    format!("myoflow/{namespace}/{}/v{SCHEMA_VERSION}", service.suffix())
}

/// What a receiving bridge subscribes to: `service` of `namespace` in any schema version, so
/// that a peer of another version is seen (and refused) rather than silently never heard.
pub fn any_version(namespace: &str, service: Service) -> String {
    format!("myoflow/{namespace}/{}/*", service.suffix())
}

/// The schema version chunk of a key (`…/v2` -> "2"), as text: a peer's key need not parse.
pub fn version_of(key: &str) -> &str {
    let last = key.rsplit('/').next().unwrap_or("");
    last.strip_prefix('v').unwrap_or(last)
}

/// Whether `key` carries this build's schema version.
pub fn is_ours(key: &str) -> bool {
    version_of(key) == SCHEMA_VERSION.to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_carry_namespace_service_and_version() {
        let k = key("lab", Service::Targets);
        assert_eq!(k, format!("myoflow/lab/targets/v{SCHEMA_VERSION}"));
        assert!(is_ours(&k));
        assert!(!is_ours("myoflow/lab/targets/v999"));
        assert_eq!(version_of("myoflow/lab/targets/v999"), "999");
        assert_eq!(
            any_version("lab", Service::StereoFrame),
            "myoflow/lab/stereo_frame/*"
        );
    }
}
