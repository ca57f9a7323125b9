//! Prints the FMU's `modelDescription.xml` (scripts/build-fmu.sh packs it).
fn main() {
    print!("{}", rollplant_fmu::model_description());
}
