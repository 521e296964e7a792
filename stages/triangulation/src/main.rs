//! The triangulation process: [`myoflow_triangulation::TriangulationStage`] over iceoryx2.

fn main() -> std::process::ExitCode {
    myoflow_runtime::run_stage::<myoflow_triangulation::TriangulationStage>()
}
