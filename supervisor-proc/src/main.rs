use clap::Parser;
use lashless_process::runtime;

/// Counted, so a run can report the allocations of its steady state (zero).
#[global_allocator]
static ALLOCATOR: lashless_process::alloc::CountingAllocator =
    lashless_process::alloc::CountingAllocator;

fn main() -> std::process::ExitCode {
    let args = supervisor_proc::Args::parse();
    runtime::init_logging();
    let stop = runtime::install_stop_flag();
    runtime::exit("supervisor-proc", supervisor_proc::main_with(args, &stop))
}
