//! The camera process: [`myoflow_camera::CameraStage`] over iceoryx2.

fn main() -> std::process::ExitCode {
    myoflow_runtime::run_stage::<myoflow_camera::CameraStage>()
}
