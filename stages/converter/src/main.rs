//! The converter process: [`myoflow_converter::ConverterStage`] over iceoryx2.

fn main() -> std::process::ExitCode {
    myoflow_runtime::run_stage::<myoflow_converter::ConverterStage>()
}
