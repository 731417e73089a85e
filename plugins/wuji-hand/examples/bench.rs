//! Control-loop timing benchmark (what `kite hand bench` will print).
//!
//! ```text
//! cargo run --release -p kite-wuji --example bench                  # FakeHand, 100 Hz and 1 kHz, 2 s each
//! cargo run --release -p kite-wuji --example bench -- 500 5         # FakeHand, 500 Hz for 5 s
//! cargo run --release -p kite-wuji --example bench -- 100 2 --usb [SERIAL]   # real hand
//! ```

use std::time::Duration;

use kite_wuji::backend::control_loop_timing;
use kite_wuji::fake::{FakeConfig, FakeHand};
use kite_wuji::safety::wuji_right_urdf_limits;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usb = args.iter().position(|a| a == "--usb");
    let nums: Vec<f64> = args.iter().take(usb.unwrap_or(args.len())).filter_map(|a| a.parse().ok()).collect();
    let runs: Vec<(f64, f64)> = match nums.as_slice() {
        [] => vec![(100.0, 2.0), (1000.0, 2.0)],
        [rate] => vec![(*rate, 2.0)],
        [rate, secs, ..] => vec![(*rate, *secs)],
    };
    for (rate, secs) in runs {
        let Ok(duration) = Duration::try_from_secs_f64(secs) else {
            eprintln!("error: the duration must be a number of seconds, got {secs}");
            std::process::exit(2);
        };
        let limits = wuji_right_urdf_limits();
        let report = match usb {
            None => {
                println!("device: FakeHand (in-process simulation)");
                control_loop_timing(FakeHand::new(FakeConfig::default()).transport(), &limits, rate, duration)
            }
            Some(i) => {
                #[cfg(feature = "usb")]
                {
                    let filter = kite_wuji::usb::UsbFilter { serial: args.get(i + 1).cloned(), ..Default::default() };
                    println!("device: Wuji hand over USB");
                    match kite_wuji::usb::UsbTransport::open(&filter) {
                        Ok(t) => control_loop_timing(t, &limits, rate, duration),
                        Err(e) => {
                            eprintln!("error: {e}");
                            std::process::exit(1);
                        }
                    }
                }
                #[cfg(not(feature = "usb"))]
                {
                    let _ = i;
                    eprintln!("error: built without the `usb` feature");
                    std::process::exit(1);
                }
            }
        };
        match report {
            Ok(r) => println!("{r}\n"),
            Err(e) => {
                eprintln!("error: {e}");
                std::process::exit(1);
            }
        }
    }
}
