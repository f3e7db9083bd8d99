//! Prints the built-in default configuration as TOML (the source of
//! `config/default.toml`'s values; comments are added by `scripts/gen-default-config.py`).
fn main() {
    match toml::to_string(&ripley::config::Config::default()) {
        Ok(s) => print!("{s}"),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
