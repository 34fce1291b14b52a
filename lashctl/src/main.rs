use clap::Parser;
use lashless_process::runtime;

fn main() -> std::process::ExitCode {
    let cli = lashctl::cli::Cli::parse();
    runtime::init_logging();
    let stop = runtime::install_stop_flag();
    runtime::exit("lashctl", lashctl::run(cli, &stop))
}
