fn main() {
    std::process::exit(zeno::cli::main());
}
