use clap::Parser;
use lashless_process::runtime;

fn main() -> std::process::ExitCode {
    let args = controller_proc::Args::parse();
    runtime::init_logging();
    let stop = runtime::install_stop_flag();
    runtime::exit("controller-proc", controller_proc::main_with(args, &stop))
}
