use clap::Parser;
use lashless_process::runtime;

fn main() -> std::process::ExitCode {
    let cli = lashctl::cli::Cli::parse();
    runtime::init_logging();
    let stop = if cli.command.watches_stop() {
        runtime::install_stop_flag()
    } else {
        std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false))
    };
    runtime::exit("lashctl", lashctl::run(cli, &stop))
}
