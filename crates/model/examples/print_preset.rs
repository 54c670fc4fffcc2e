//! Prints a network preset as JSON (the files `configs/model-*.json` are its output).
//!
//! `cargo run --release -p bipose-model --example print_preset -- paper|cpu|small|tiny`

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let name = std::env::args().nth(1).unwrap_or_else(|| "paper".into());
    let cfg = bipose_model::ModelConfig::preset(&name)?;
    println!("{}", serde_json::to_string_pretty(&cfg)?);
    Ok(())
}
