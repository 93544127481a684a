//! `strata bench --device-costs`: what the device charges for the ways a shader can give
//! every lane of a subgroup the same words — the raster's problem with each tile-list entry
//! (raster.wgsl `test_list`) — and whether work that a branch skips still costs. The raster's
//! design rests on these numbers (on llvmpipe a storage load whose address is not a constant
//! runs lane by lane; an `if` runs masked even when no lane takes it), so they are measured
//! here rather than remembered. Every kernel folds the same entries in the same order, and
//! each result is checked against the host's fold before its time is printed.

use std::time::Instant;

use strata::gpu::GpuContext;
use strata::{Error, Result};
use wgpu::util::DeviceExt;

const SHADER: &str = include_str!("device_costs.wgsl");
/// Where the kernels that need subgroup operations begin in `SHADER`.
const SUBGROUP_PART: &str = "// -- subgroups --";
const ENTRY_WORDS: u64 = 16;
const TEXELS_PER_ENTRY: u32 = 4;
const TEXTURE_WIDTH: u32 = 1024;
const WORKGROUP: u32 = 64;
const WORKGROUPS: u32 = 256;
/// Entries in the table the kernels read (256 KiB: it stays in a CPU's L2).
const TABLE_ENTRIES: u32 = 4096;
/// Upper bound of `--cost-entries`: each invocation's loop stays far below llvmpipe's
/// 65 535 iterations (the branch kernels make 17 iterations per entry).
pub const MAX_ENTRIES: u32 = 2048;

/// A kernel: entry point, what it measures, whether it needs subgroups.
struct Kernel {
    entry: &'static str,
    what: &'static str,
    subgroups: bool,
}

const KERNELS: [Kernel; 10] = [
    Kernel {
        entry: "baseline",
        what: "loop and fold only (words loaded once)",
        subgroups: false,
    },
    Kernel {
        entry: "lane_loads",
        what: "every lane loads the entry from storage",
        subgroups: false,
    },
    Kernel {
        entry: "workgroup_memory",
        what: "block in workgroup memory, read by all",
        subgroups: false,
    },
    Kernel {
        entry: "texel_fetch",
        what: "every lane fetches the entry's texels",
        subgroups: false,
    },
    Kernel {
        entry: "shuffles",
        what: "one load per lane, shared by shuffles",
        subgroups: true,
    },
    Kernel {
        entry: "texel_shuffles",
        what: "one texel fetch per lane, shared by shuffles",
        subgroups: true,
    },
    Kernel {
        entry: "branch_taken",
        what: "+16 folds under an if all lanes take",
        subgroups: true,
    },
    Kernel {
        entry: "branch_skipped",
        what: "the same if, taken by no lane",
        subgroups: true,
    },
    Kernel {
        entry: "loop_taken",
        what: "+16 folds as a loop of 16 passes",
        subgroups: true,
    },
    Kernel {
        entry: "loop_skipped",
        what: "the same loop, of 0 passes in every lane",
        subgroups: true,
    },
];

fn rotl5(x: u32) -> u32 {
    x.rotate_left(5)
}

/// device_costs.wgsl `fold`.
fn fold(acc: u32, a: [u32; 4], b: [u32; 4], c: [u32; 4], d: [u32; 4]) -> u32 {
    let lane = |i: usize| (a[i] ^ rotl5(b[i])).wrapping_add(c[i] ^ rotl5(d[i]));
    let sum = (0..4).fold(0u32, |s, i| s.wrapping_add(lane(i)));
    rotl5(acc) ^ sum
}

fn xor(v: [u32; 4], k: u32) -> [u32; 4] {
    v.map(|x| x ^ k)
}

/// device_costs.wgsl `entry_index`.
fn entry_index(workgroup: u32, j: u32) -> u32 {
    (workgroup * 7 + j) & (TABLE_ENTRIES - 1)
}

/// What every invocation of `workgroup` must hold after kernel `entry`.
fn host_fold(entry: &str, table: &[[u32; 4]], workgroup: u32, entries: u32) -> u32 {
    let word = |e: u32, w: u32| table[(e * TEXELS_PER_ENTRY + w) as usize];
    let e0 = entry_index(workgroup, 0);
    let [a, b, c, d] = [0, 1, 2, 3].map(|w| word(e0, w));
    let mut acc = 0u32;
    for j in 0..entries {
        acc = match entry {
            "baseline" | "branch_skipped" => fold(acc, xor(a, j), b, c, d),
            // A loop of no passes leaves `inner` = acc, and acc ^ acc = 0.
            "loop_skipped" => 0,
            "branch_taken" | "loop_taken" => {
                let acc = fold(acc, xor(a, j), b, c, d);
                let inner = (0..16).fold(acc, |inner, i| fold(inner, a, xor(b, i), c, d));
                acc ^ inner
            }
            _ => {
                let e = entry_index(workgroup, j);
                fold(acc, word(e, 0), word(e, 1), word(e, 2), word(e, 3))
            }
        };
    }
    acc
}

/// One kernel's result: best wall time of its runs.
struct Timing {
    kernel: &'static Kernel,
    best_ms: f64,
}

/// Runs every kernel `repeat` times after one warm-up run (which also compiles it), checks
/// its folds, and prints the table.
pub fn run(adapter: Option<&str>, entries: u32, repeat: u32) -> Result<()> {
    if entries == 0 || entries > MAX_ENTRIES {
        return Err(Error::bad_input(format!(
            "--cost-entries {entries}: must be 1 … {MAX_ENTRIES}"
        )));
    }
    let ctx = GpuContext::new(adapter)?;
    let device = &ctx.device;
    let subgroups = device.features().contains(wgpu::Features::SUBGROUP);
    let source = if subgroups {
        SHADER
    } else {
        SHADER.split(SUBGROUP_PART).next().unwrap_or(SHADER)
    };
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("strata.device_costs"),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });

    let mut rng = strata::sampling::Pcg32::new(7, 11);
    let table: Vec<[u32; 4]> = (0..TABLE_ENTRIES * TEXELS_PER_ENTRY)
        .map(|_| std::array::from_fn(|_| rng.next_u32()))
        .collect();
    let params = [entries, TABLE_ENTRIES, 0, 0];
    let uniform = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("strata.device_costs.params"),
        contents: bytemuck::cast_slice(&params),
        usage: wgpu::BufferUsages::UNIFORM,
    });
    let words = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("strata.device_costs.words"),
        contents: bytemuck::cast_slice(&table),
        usage: wgpu::BufferUsages::STORAGE,
    });
    let texels = TABLE_ENTRIES * TEXELS_PER_ENTRY;
    let texture = device.create_texture_with_data(
        &ctx.queue,
        &wgpu::TextureDescriptor {
            label: Some("strata.device_costs.texels"),
            size: wgpu::Extent3d {
                width: TEXTURE_WIDTH,
                height: texels / TEXTURE_WIDTH,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba32Uint,
            usage: wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        },
        wgpu::util::TextureDataOrder::LayerMajor,
        bytemuck::cast_slice(&table),
    );
    let view = texture.create_view(&Default::default());
    let invocations = u64::from(WORKGROUP * WORKGROUPS);
    let folds_bytes = invocations * 4;
    let folds = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("strata.device_costs.folds"),
        size: folds_bytes,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let staging = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("strata.device_costs.staging"),
        size: folds_bytes,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });

    // One layout for every kernel, with all four bindings, whatever each kernel uses.
    let entry = |binding, ty| wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty,
        count: None,
    };
    let buffer = |ty| wgpu::BindingType::Buffer {
        ty,
        has_dynamic_offset: false,
        min_binding_size: None,
    };
    let storage = |read_only| buffer(wgpu::BufferBindingType::Storage { read_only });
    let group_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("strata.device_costs"),
        entries: &[
            entry(0, buffer(wgpu::BufferBindingType::Uniform)),
            entry(1, storage(true)),
            entry(2, storage(false)),
            entry(
                3,
                wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Uint,
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
            ),
        ],
    });
    let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("strata.device_costs"),
        bind_group_layouts: &[Some(&group_layout)],
        immediate_size: 0,
    });
    let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("strata.device_costs"),
        layout: &group_layout,
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: uniform.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: words.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: folds.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 3,
                resource: wgpu::BindingResource::TextureView(&view),
            },
        ],
    });

    let mut timings = Vec::new();
    for kernel in KERNELS.iter().filter(|k| subgroups || !k.subgroups) {
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(kernel.entry),
            layout: Some(&layout),
            module: &module,
            entry_point: Some(kernel.entry),
            compilation_options: Default::default(),
            cache: None,
        });
        let mut best_ms = f64::INFINITY;
        for run in 0..=repeat {
            let mut encoder = device.create_command_encoder(&Default::default());
            {
                let mut pass = encoder.begin_compute_pass(&Default::default());
                pass.set_pipeline(&pipeline);
                pass.set_bind_group(0, &bind_group, &[]);
                pass.dispatch_workgroups(WORKGROUPS, 1, 1);
            }
            let start = Instant::now();
            ctx.queue.submit([encoder.finish()]);
            device
                .poll(wgpu::PollType::wait_indefinitely())
                .map_err(|e| Error::Device(format!("device-costs kernel {}: {e}", kernel.entry)))?;
            if run > 0 {
                best_ms = best_ms.min(start.elapsed().as_secs_f64() * 1e3);
            }
        }
        check_folds(&ctx, &folds, &staging, kernel.entry, &table, entries)?;
        timings.push(Timing { kernel, best_ms });
    }
    print_table(&ctx, &timings, entries, repeat, subgroups);
    Ok(())
}

/// Reads the folds back and compares every invocation's with the host's.
fn check_folds(
    ctx: &GpuContext,
    folds: &wgpu::Buffer,
    staging: &wgpu::Buffer,
    entry: &str,
    table: &[[u32; 4]],
    entries: u32,
) -> Result<()> {
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    encoder.copy_buffer_to_buffer(folds, 0, staging, 0, folds.size());
    ctx.queue.submit([encoder.finish()]);
    let slice = staging.slice(..);
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    ctx.device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| Error::Device(format!("device-costs readback: {e}")))?;
    rx.recv()
        .map_err(|e| Error::Device(format!("device-costs readback lost: {e}")))?
        .map_err(|e| Error::Device(format!("device-costs readback failed: {e}")))?;
    let mismatch = {
        let view = slice
            .get_mapped_range()
            .map_err(|e| Error::Device(format!("device-costs readback mapping failed: {e}")))?;
        let got: Vec<u32> = bytemuck::pod_collect_to_vec(&view[..]);
        drop(view);
        (0..WORKGROUPS).find_map(|wg| {
            let want = host_fold(entry, table, wg, entries);
            let lanes = &got[(wg * WORKGROUP) as usize..((wg + 1) * WORKGROUP) as usize];
            lanes
                .iter()
                .position(|&v| v != want)
                .map(|lane| (wg, lane, lanes[lane], want))
        })
    };
    staging.unmap();
    match mismatch {
        None => Ok(()),
        Some((wg, lane, got, want)) => Err(Error::Device(format!(
            "device-costs kernel {entry}: workgroup {wg} invocation {lane} folded {got:#010x}, \
             the host {want:#010x}: the kernel ran wrongly on this device, so no time is reported"
        ))),
    }
}

fn print_table(ctx: &GpuContext, timings: &[Timing], entries: u32, repeat: u32, subgroups: bool) {
    println!("machine: {}", crate::bench::machine_description());
    println!(
        "device: {}; {} workgroups of {WORKGROUP}, {entries} entries of {ENTRY_WORDS} words per \
         invocation, best of {repeat} runs after a warm-up; every result checked against the host",
        ctx.info.name, WORKGROUPS
    );
    if !subgroups {
        println!("no subgroup operations on this device: shuffles and branches not measured");
    }
    let words = f64::from(WORKGROUP * WORKGROUPS) * f64::from(entries) * ENTRY_WORDS as f64;
    let base = timings
        .iter()
        .find(|t| t.kernel.entry == "baseline")
        .map_or(0.0, |t| t.best_ms);
    println!(
        "{:<18} {:<42} {:>10} {:>16}",
        "kernel", "what", "time ms", "ps/word over base"
    );
    for t in timings {
        let extra = (t.best_ms - base) * 1e9 / words;
        println!(
            "{:<18} {:<42} {:>10.2} {:>16.1}",
            t.kernel.entry, t.kernel.what, t.best_ms, extra
        );
    }
    let time = |entry: &str| timings.iter().find(|t| t.kernel.entry == entry);
    for (construct, taken, skipped) in [
        ("an if", "branch_taken", "branch_skipped"),
        ("a loop", "loop_taken", "loop_skipped"),
    ] {
        if let (Some(taken), Some(skipped)) = (time(taken), time(skipped)) {
            let share = (skipped.best_ms - base) / (taken.best_ms - base).max(1e-9);
            println!(
                "{construct} no lane enters costs {:.0} % of one every lane runs (a GPU: ≈ 0 %)",
                100.0 * share.clamp(0.0, 9.99)
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_host_fold_depends_on_every_word_and_the_order() {
        let mut rng = strata::sampling::Pcg32::new(1, 2);
        let table: Vec<[u32; 4]> = (0..TABLE_ENTRIES * TEXELS_PER_ENTRY)
            .map(|_| std::array::from_fn(|_| rng.next_u32()))
            .collect();
        let base = host_fold("lane_loads", &table, 3, 40);
        let mut changed = table.clone();
        let e = entry_index(3, 17);
        changed[(e * TEXELS_PER_ENTRY + 2) as usize][1] ^= 1 << 9;
        assert_ne!(host_fold("lane_loads", &changed, 3, 40), base);
        // Two entries swapped give another fold (the kernels must keep the order).
        let mut swapped = table.clone();
        let (x, y) = (entry_index(3, 5) as usize, entry_index(3, 6) as usize);
        for w in 0..TEXELS_PER_ENTRY as usize {
            swapped.swap(x * 4 + w, y * 4 + w);
        }
        assert_ne!(host_fold("lane_loads", &swapped, 3, 40), base);
        // The branch kernels' folds differ, so a skipped branch is told from a taken one.
        assert_ne!(
            host_fold("branch_taken", &table, 3, 40),
            host_fold("branch_skipped", &table, 3, 40)
        );
    }
}
