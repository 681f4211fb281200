//! The `detp` command line: parses flags, calls the library, prints results.
//! Exit status: 0 success, 2 bad input (the message names the file and the problem),
//! 1 internal failure.

mod cli;

fn main() {
    // A reader that stops early (`detp info scene.glb | head`) closes stdout; that is not
    // detp's failure: leave quietly with the status of a process ended by SIGPIPE, as
    // Unix tools do, instead of printing a panic.
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let message = info
            .payload()
            .downcast_ref::<String>()
            .map(String::as_str)
            .unwrap_or_default();
        if message.starts_with("failed printing to stdout") {
            std::process::exit(141);
        }
        default_hook(info);
    }));
    std::process::exit(cli::run());
}
