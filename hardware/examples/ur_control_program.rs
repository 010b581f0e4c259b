//! Prints the hvs control program (URScript) for a watchdog frequency (default 10 Hz):
//! `cargo run -p hvs-hardware --example ur_control_program -- [HZ]`.

fn main() {
    let hz = std::env::args()
        .nth(1)
        .map_or(Ok(10.0), |a| a.parse::<f64>())
        .unwrap_or(f64::NAN);
    match hvs_hardware::ur::control_program(hz) {
        Ok(program) => print!("{program}"),
        Err(e) => {
            eprintln!("ur_control_program: {e}");
            std::process::exit(2);
        }
    }
}
