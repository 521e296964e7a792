//! The modifier process: [`myoflow_modifier::ModifierStage`] over iceoryx2.

fn main() -> std::process::ExitCode {
    myoflow_runtime::run_stage::<myoflow_modifier::ModifierStage>()
}
