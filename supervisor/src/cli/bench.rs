//! `mrm bench ...`: one function per benchmark; [`bench_command`] picks it.

use super::BenchCommand;
use super::exit::{CliError, print, println};
use super::subcommands::{default_out, write_file};
use crate::commands;

/// Runs `mrm bench SUBCOMMAND`.
pub(super) fn bench_command(bench: BenchCommand) -> Result<(), CliError> {
    mrm_protocol::wait::install_termination_handler();
    match bench {
        BenchCommand::Soak { config, mode, duration, interval, sample, no_csv, view, out } => {
            if !(duration.is_finite() && duration > 0.0 && interval >= 0.0 && sample > 0.0) {
                return Err(CliError::input("--duration and --sample must be > 0, --interval >= 0"));
            }
            let out = default_out(out, "bench-soak");
            let opts = commands::bench::soak::SoakOptions {
                config,
                mode,
                duration_s: duration,
                interval_s: interval,
                sample_s: sample,
                no_csv,
                view,
                out,
            };
            let md = commands::bench::soak::soak(&opts).map_err(CliError::failed)?;
            print(md);
            Ok(())
        }
        throughput @ BenchCommand::Throughput { .. } => bench_throughput(throughput),
        BenchCommand::Controllers { joints, ticks, repeats } => {
            if let Some(n) = joints.iter().find(|n| **n < 2 || **n > crate::config::MAX_JOINTS) {
                return Err(CliError::input(format!("--joints {n}: between 2 and {} joints", crate::config::MAX_JOINTS)));
            }
            let mut progress = |m: &str| eprintln!("bench: {m}");
            let cells = commands::bench::parallel::controllers(&joints, ticks.max(1), repeats.max(1), &mut progress)
                .map_err(CliError::failed)?;
            print(commands::bench::parallel::controllers_table(&cells));
            Ok(())
        }
        latency @ BenchCommand::Latency { .. } => bench_latency(latency),
    }
}

/// `mrm bench throughput`.
fn bench_throughput(command: BenchCommand) -> Result<(), CliError> {
    let BenchCommand::Throughput { joints, configs, sets, variants, plot, wait, ticks, repeats, json } = command else {
        unreachable!()
    };
    let waits = wait;
    let mut progress = |m: &str| eprintln!("bench: {m}");
    // Each config as the --sets leave it, then once per --variant on top of them.
    let configs: Vec<_> = configs
        .into_iter()
        .flat_map(|path| {
            let base = sets.clone();
            std::iter::once(None).chain(variants.iter().map(Some)).map(move |variant| {
                let mut sets = base.clone();
                sets.extend(variant.cloned());
                commands::bench::ConfigUnderTest { path: path.clone(), sets }
            })
        })
        .collect();
    let joints: Vec<usize> = joints.into_iter().flatten().collect();
    let report =
        commands::bench::throughput(&joints, &configs, &waits, ticks, repeats.max(1), &mut progress).map_err(CliError::failed)?;
    print(commands::bench::throughput_table(&report));
    if let Some(path) = plot {
        let exponents = commands::bench::throughput::size_plot(&report, &path).map_err(CliError::failed)?;
        for (series, p) in exponents {
            println(format_args!("{series}: ~ joints^{p:.2}"));
        }
        println(format_args!("plot: {}", path.display()));
    }
    if let Some(path) = json {
        write_file(&path, &serde_json::to_string_pretty(&report).expect("report"))?;
    }
    Ok(())
}

/// `--module COMMAND --module-params TABLE` of `mrm bench latency`: the command's program and
/// file arguments made absolute against the working directory.
fn module_under_test(command: &str, params: Option<&str>) -> Result<commands::bench::latency::ModuleUnderTest, CliError> {
    let bad = |what: &str| CliError::input(format!("--module {command}: {what}"));
    let argv: Vec<String> = match crate::config::set::parse_value(command) {
        toml::Value::Array(items) => items
            .into_iter()
            .map(|v| v.as_str().map(String::from).ok_or_else(|| bad("every entry must be a string")))
            .collect::<Result<_, _>>()?,
        _ => return Err(bad("must be a TOML array of strings, e.g. '[\"python3\", \"pd.py\"]'")),
    };
    if argv.is_empty() {
        return Err(bad("names no program"));
    }
    let cwd = std::env::current_dir().map_err(|e| CliError::failed(format!("working directory: {e}")))?;
    let absolute = |a: &String, program: bool| {
        let p = cwd.join(a);
        if (program && a.contains('/')) || (!program && !a.starts_with('-') && p.is_file()) {
            p.to_string_lossy().into_owned()
        } else {
            a.clone()
        }
    };
    let argv: Vec<String> = argv.iter().enumerate().map(|(k, a)| absolute(a, k == 0)).collect();
    let params = match params.map(crate::config::set::parse_value) {
        None => serde_json::Map::new(),
        Some(toml::Value::Table(t)) => match serde_json::to_value(t) {
            Ok(serde_json::Value::Object(m)) => m,
            _ => return Err(CliError::input("--module-params: not representable as JSON")),
        },
        Some(_) => return Err(CliError::input("--module-params: must be a TOML inline table, e.g. '{ kp = 2.0 }'")),
    };
    Ok(commands::bench::latency::ModuleUnderTest { command: argv, params })
}

/// `mrm bench latency`.
fn bench_latency(command: BenchCommand) -> Result<(), CliError> {
    let BenchCommand::Latency {
        joints,
        rates,
        wait,
        duration,
        ticks,
        repeats,
        timestamp_cost_repeats,
        rt,
        out,
        json,
        no_plots,
        transport,
        listen,
        host,
        zenoh_config,
        certs,
        insecure,
        module,
        module_params,
    } = command
    else {
        unreachable!()
    };
    use commands::bench::latency::{self, LatencyBenchOptions, Rate, RemoteTransport};
    let module = module.map(|m| module_under_test(&m, module_params.as_deref())).transpose()?;
    let remote = match (transport.as_str(), listen, host) {
        ("zenoh", Some(listen), Some(host)) => Some(RemoteTransport { listen, host, zenoh_config, certs, insecure }),
        ("zenoh", _, _) => return Err(CliError::input("--transport zenoh needs --listen ENDPOINT and --host NAME")),
        _ => None,
    };
    let rates = rates.iter().map(|r| Rate::parse(r)).collect::<Result<Vec<Rate>, _>>();
    let rates = rates.map_err(|e| CliError::input(format!("--rates {e}")))?;
    if !(duration.is_finite() && duration > 0.0) || ticks == 0 {
        return Err(CliError::input("--duration and --ticks must be > 0"));
    }
    if let Some(n) = joints.iter().find(|n| **n == 0 || **n > crate::config::MAX_JOINTS) {
        return Err(CliError::input(format!("--joints {n}: between 1 and {} joints", crate::config::MAX_JOINTS)));
    }
    let out = default_out(out, "bench-latency");
    std::fs::create_dir_all(&out).map_err(|e| CliError::failed(format!("{}: {e}", out.display())))?;
    let opts = LatencyBenchOptions {
        joints,
        rates,
        waits: wait,
        duration_s: duration,
        back_to_back_ticks: ticks,
        repeats: repeats.max(1),
        timestamp_cost_repeats,
        rt,
        plots_dir: (!no_plots).then(|| out.clone()),
        remote,
        module,
    };
    let mut progress = |m: &str| eprintln!("bench: {m}");
    let report = latency::latency(&opts, &mut progress).map_err(CliError::failed)?;
    let table = latency::latency_table(&report);
    print(&table);
    let text = serde_json::to_string_pretty(&report).expect("report");
    for path in std::iter::once(out.join("latency_bench.json")).chain(json) {
        write_file(&path, &text)?;
    }
    write_file(&out.join("latency_bench.md"), &table)?;
    eprintln!("bench: report in {}", out.display());
    Ok(())
}
