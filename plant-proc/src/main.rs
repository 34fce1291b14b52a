use clap::Parser;
use lashless_process::runtime;

/// Counted, so a run can report the allocations of its steady state (zero).
#[global_allocator]
static ALLOCATOR: lashless_process::alloc::CountingAllocator =
    lashless_process::alloc::CountingAllocator;

fn main() -> std::process::ExitCode {
    let args = plant_proc::Args::parse();
    runtime::init_logging();
    let stop = runtime::install_stop_flag();
    let result = plant_proc::main_with(args, &stop);
    if let Ok(summary) = &result {
        println!("plant-proc: {summary}");
    }
    runtime::exit("plant-proc", result)
}
