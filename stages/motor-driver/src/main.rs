//! The motor-driver process: [`myoflow_motor_driver::MotorDriverStage`] over iceoryx2. The
//! runtime runs its safe stop (the offset tensions) on every way out of the loop: a stop
//! signal, an error, a panic, a backend that stays broken.

fn main() -> std::process::ExitCode {
    myoflow_runtime::run_stage::<myoflow_motor_driver::MotorDriverStage>()
}
