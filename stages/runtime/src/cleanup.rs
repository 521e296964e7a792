//! What a supervisor (or a test) needs to find and remove a pipeline's iceoryx2 resources.

use crate::Error;
use crate::services::{file_prefix, iceoryx_config};
use iceoryx2::node::NodeView;
use iceoryx2::prelude::{CallbackProgression, Node, NodeState, ipc};
use iceoryx2::service::Service as _;
use std::path::{Path, PathBuf};

type Ipc = ipc::Service;

/// A node of a pipeline as iceoryx2 sees it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeInfo {
    /// The node name (`myoflow/<namespace>/<stage>`), empty if its details are unreadable.
    pub name: String,
    /// Owner process id, 0 if unknown.
    pub pid: i32,
    /// False when the process died without cleaning up.
    pub alive: bool,
}

/// Result of [`cleanup_dead_nodes`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CleanupReport {
    /// Dead nodes whose resources were removed.
    pub removed: u64,
    /// Dead nodes whose resources could not be removed (permissions, another cleaner).
    pub failed: u64,
}

fn list_error(namespace: &str, what: &'static str, e: impl core::fmt::Debug) -> Error {
    Error::iox(&format!("<supervisor of {namespace}>"), None, what, e)
}

/// Every node of the pipeline `namespace`, alive or dead.
pub fn list_nodes(namespace: &str) -> Result<Vec<NodeInfo>, Error> {
    let config = iceoryx_config(namespace)?;
    let mut nodes = Vec::new();
    Node::<Ipc>::list(&config, |state| {
        let (view_details, alive) = match &state {
            NodeState::Alive(v) => (v.details().clone(), true),
            NodeState::Dead(v) => (v.details().clone(), false),
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => (None, false),
        };
        let (name, pid) = match view_details {
            Some(d) => (d.name().as_str().to_owned(), d.process_id().value()),
            None => (String::new(), 0),
        };
        nodes.push(NodeInfo { name, pid, alive });
        CallbackProgression::Continue
    })
    .map_err(|e| list_error(namespace, "list nodes", e))?;
    Ok(nodes)
}

/// Removes the shared-memory resources of every node of the pipeline whose process died
/// (killed, crashed) without dropping them.
pub fn cleanup_dead_nodes(namespace: &str) -> Result<CleanupReport, Error> {
    let config = iceoryx_config(namespace)?;
    let mut dead = Vec::new();
    Node::<Ipc>::list(&config, |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    })
    .map_err(|e| list_error(namespace, "list nodes", e))?;
    let mut report = CleanupReport::default();
    for view in dead {
        match view.try_remove_stale_resources() {
            Ok(()) => report.removed += 1,
            Err(_) => report.failed += 1,
        }
    }
    Ok(report)
}

/// What [`release_namespace`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Release {
    /// Nodes of the pipeline still alive (nothing but dead nodes is removed while any is).
    pub alive_nodes: usize,
    /// Dead nodes cleaned up.
    pub dead_nodes: CleanupReport,
    /// iceoryx2's node-counter segment of the pipeline was removed.
    pub removed_node_counter: bool,
}

/// Removes what the pipeline `namespace` leaves once none of its nodes is alive: dead nodes'
/// resources and iceoryx2's persistent node-counter segment (`…global_mgmt` in /dev/shm, which
/// iceoryx2 never removes itself). Every [`crate::Stage`] calls this when dropped, so the last
/// stage of a pipeline to stop leaves nothing behind; a supervisor calls it after its children
/// exited (or were killed).
pub fn release_namespace(namespace: &str) -> Result<Release, Error> {
    let config = iceoryx_config(namespace)?;
    let mut release = Release::default();
    for node in list_nodes(namespace)? {
        if node.alive {
            release.alive_nodes += 1;
        }
    }
    release.dead_nodes = cleanup_dead_nodes(namespace)?;
    if release.alive_nodes == 0 {
        // SAFETY: no node of this pipeline is alive, and only this pipeline uses this config
        // (its file prefix is unique to the namespace). A stage starting right now would
        // recreate the segment; its node counter restarting is harmless since node ids also
        // carry the process id and creation time.
        release.removed_node_counter =
            unsafe { iceoryx2::testing::remove_global_mgmt_segment::<Ipc>(&config) }
                .map_err(|e| list_error(namespace, "remove node-counter segment", e))?;
    }
    Ok(release)
}

/// Names of the services of the pipeline that still exist (one entry per messaging pattern,
/// so a data service and its event service both appear).
pub fn list_services(namespace: &str) -> Result<Vec<String>, Error> {
    let config = iceoryx_config(namespace)?;
    let mut names = Vec::new();
    Ipc::list(&config, |details| {
        names.push(details.static_details.name().as_str().to_owned());
        CallbackProgression::Continue
    })
    .map_err(|e| list_error(namespace, "list services", e))?;
    names.sort();
    Ok(names)
}

/// Every file iceoryx2 created for the pipeline that still exists, in /dev/shm and under
/// iceoryx2's root directory (/tmp/iceoryx2). Empty after a clean stop.
pub fn leftover_files(namespace: &str) -> Result<Vec<PathBuf>, Error> {
    let config = iceoryx_config(namespace)?;
    let prefix = file_prefix(namespace);
    let root = PathBuf::from(config.global.root_path().as_str());
    let mut found = Vec::new();
    collect(Path::new("/dev/shm"), &prefix, &mut found);
    collect(&root, &prefix, &mut found);
    found.sort();
    Ok(found)
}

fn collect(dir: &Path, prefix: &str, found: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if entry.file_name().to_string_lossy().starts_with(prefix) {
            found.push(path.clone());
        }
        if entry.file_type().map(|t| t.is_dir()).unwrap_or(false) {
            collect(&path, prefix, found);
        }
    }
}
