use clap::Parser;
use lashless::runtime;

fn main() -> std::process::ExitCode {
    let args = plant_proc::Args::parse();
    runtime::init_logging();
    let stop = runtime::install_stop_flag();
    runtime::exit("plant-proc", plant_proc::main_with(args, &stop))
}
