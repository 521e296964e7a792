//! The fake-hardware process: [`myoflow_fake_hardware::FakeHardwareStage`] over iceoryx2.

fn main() -> std::process::ExitCode {
    myoflow_runtime::run_stage::<myoflow_fake_hardware::FakeHardwareStage>()
}
