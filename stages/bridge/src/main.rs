//! The bridge process: forwards the services its command line names between this
//! pipeline's iceoryx2 namespace and Zenoh (see the library).

use clap::Parser;

fn main() -> anyhow::Result<()> {
    myoflow_bridge::run(&myoflow_bridge::Args::parse())
}
